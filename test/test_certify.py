"""The largest box a given gain is certified on: rechecked by eigenvalues and by cvxpy.

The boxes come from :func:`certify`; the checks use the reported P at the box's
vertices (eigenvalues), and an independent cvxpy formulation of the cost LMI in
the model's own coordinates for the claim that the box is the largest.
"""

import json

import cvxpy as cp
import numpy as np
import pytest
import scipy.linalg as sla
import scipy.stats as st
from models import f16_with

from pc_robust_ros.core import Certification, certify, pc_lqr
from pc_robust_ros.core.errors import ArgumentError, DesignError


@pytest.fixture(scope='module')
def pc5(f16):
    return pc_lqr(f16, order=5, verify=False, worst_case_reference=False).K


def _lyap_max_eig(model, K, P, delta, alpha=0.0, cost=False):
    Acl = model.closed_loop(K, np.atleast_2d(delta))
    M = Acl.transpose(0, 2, 1) @ P + P @ Acl + alpha * P
    if cost:
        M = M + model.Q + K.T @ model.R @ K
    return float(np.linalg.eigvalsh(M).max() / np.linalg.norm(P, 2))


def _least_trace_p(model, K, lo, hi):
    """min tr P s.t. A_cl^T P + P A_cl + Q + K^T R K ⪯ 0 at Δ = lo, hi (cvxpy, Clarabel)."""
    n = model.n
    P = cp.Variable((n, n), symmetric=True)
    QK = model.Q + K.T @ model.R @ K
    cons = []
    for A in model.closed_loop(K, np.array([[lo], [hi]])):
        M = A.T @ P + P @ A + QK
        cons.append(0.5 * (M + M.T) << 0)
    prob = cp.Problem(cp.Minimize(cp.trace(P)), cons)
    prob.solve(solver='CLARABEL')
    return prob.value if prob.status == 'optimal' else np.inf


def test_the_cost_box_is_certified_and_the_largest(f16, pc5):
    c = certify(f16, pc5, cost_bound=1500.0)
    box = c.cost
    (lo, hi), = box.bounds
    assert box.certificate == 'vertices' and box.mass == pytest.approx((hi - lo) / 2, abs=1e-14)
    assert _lyap_max_eig(f16, pc5, box.P, [[lo], [hi]], cost=True) <= 1e-7
    assert np.trace(box.P) <= 1500.0 * (1 + 1e-7)
    # Independently (cvxpy, model coordinates): the box needs at most the bound, and a box
    # of 1 % more excluded mass less (to within the bisection's 1 %) needs more.
    assert _least_trace_p(f16, pc5, lo, hi) <= 1500.0 * (1 + 1e-6)
    grown = 1 - (1 - box.mass) * (1 - 0.02)
    assert lo == -1.0  # the optimum keeps the lower face at the end of the support
    assert _least_trace_p(f16, pc5, lo, lo + 2 * grown) > 1500.0


def test_a_robust_gain_is_certified_on_the_whole_support(f16, pc5):
    c = certify(f16, pc5, decay_rate=0.04)
    assert c.stability.bounds == [[-1.0, 1.0]] and c.stability.mass == 1.0
    corners = [[-1.0], [1.0]]
    assert _lyap_max_eig(f16, pc5, c.stability.P, corners, alpha=0.04) <= 1e-7
    assert c.status == 'optimal'


def test_a_fast_decay_is_certified_on_a_smaller_box(f16, pc5):
    c = certify(f16, pc5, decay_rate=0.25)
    box = c.stability
    assert 0 < box.mass < 1
    (lo, hi), = box.bounds
    assert _lyap_max_eig(f16, pc5, box.P, [[lo], [hi]], alpha=0.25) <= 1e-7
    # Not on a box larger by 2 % of the excluded mass: the same P fails there.
    assert _lyap_max_eig(f16, pc5, box.P, [[lo - 0.01 * (1 - box.mass)],
                                           [hi + 0.01 * (1 - box.mass)]], alpha=0.25) > 0


def test_an_unbounded_density_gets_a_mass_below_one(f16):
    normal = f16_with(f16, 'normal(0, 0.5)')
    K = pc_lqr(normal, order=5, verify=False, worst_case_reference=False).K
    c = certify(normal, K)
    (lo, hi), = c.cost.bounds
    mass = st.norm(0, 0.5).cdf(hi) - st.norm(0, 0.5).cdf(lo)
    assert c.cost.mass == pytest.approx(mass, abs=1e-14) and 0.99 < mass < 1
    # The default bound: twice the mean plant's cost, tr P of its Lyapunov equation.
    Acl = normal.closed_loop(K, normal.mean_point()[None])[0]
    P0 = sla.solve_continuous_lyapunov(Acl.T, -(normal.Q + K.T @ normal.R @ K))
    assert c.cost_bound == pytest.approx(2 * np.trace(P0), rel=1e-6)
    assert c.stability.mass > c.cost.mass


def test_a_held_gain_is_certified_on_a_sample(f16, pc5):
    c = certify(f16, pc5, sample_time=0.1)
    assert c.sample_time == 0.1 and c.stability.certificate == 'sample'
    assert 0.99 < c.stability.mass_lower_bound <= c.stability.mass <= 1
    assert 'Clopper-Pearson' in c.stability.mass_method


def test_the_certification_round_trips_through_json(f16, pc5):
    c = certify(f16, pc5, cost_bound=1500.0, x0=np.ones(5))
    d = json.loads(json.dumps(c.to_dict()))
    assert Certification.from_dict(d).to_dict() == c.to_dict()
    assert c.cost.requirement == 'cost <= x0^T P x0 <= 1500'


def test_bad_input_is_refused_by_name(f16, pc5):
    with pytest.raises(ArgumentError, match=r'^K must be 2x5, got 5x2'):
        certify(f16, pc5.T)
    with pytest.raises(DesignError, match=r'^cost_bound must be a number > 0, got -1'):
        certify(f16, pc5, cost_bound=-1)
    with pytest.raises(ArgumentError, match=r'^x0 must be 5x1, got 3'):
        certify(f16, pc5, x0=[1, 2, 3])
