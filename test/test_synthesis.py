"""Theorems 1-3 and the Monte-Carlo benchmark on the F-16 and on closed-form cases."""

import json

import numpy as np
import pytest
import scipy.linalg as sla
from models import flat_model, random_model
from truth import f16_pc, references

from pc_robust_ros.core import SynthesisError, analyze, synthesize
from pc_robust_ros.core.errors import ArgumentError, DesignError
from pc_robust_ros.core.result import RESULT_KEYS

# F-16, Theorem 3, max tr Y, Δ ~ U[-1, 1]: test/data/references.yaml (an independent
# cvxpy + CVXOPT solve of the LMI at the Gauss nodes).
ORDERS = sorted(references()['f16']['theorem3_pc']['orders'])


@pytest.mark.parametrize('order', ORDERS)
def test_f16_theorem3_reference(f16, order):
    r = synthesize(f16, 'pc', order=order)
    tr, pn = f16_pc(order)
    assert r.status == 'optimal' and r.solver == 'clarabel'
    assert r.trace_y == pytest.approx(tr, rel=1e-6)
    assert r.p_norm == pytest.approx(pn, rel=1e-3)
    np.testing.assert_allclose(r.Y @ r.P, np.eye(5), atol=1e-9)
    np.testing.assert_allclose(r.K, r.W @ r.P, rtol=1e-12)


def test_clarabel_is_optimal_at_every_order_and_sample_size(f16):
    for order in range(1, 21):
        r = synthesize(f16, 'pc', order=order, worst_case_reference=False, verify=False)
        assert (r.status, r.solver) == ('optimal', 'clarabel'), (order, r.reason)
    for S in (5, 50, 200, 500, 1000, 2000):
        r = synthesize(f16, 'mc', samples=S, seed=S, worst_case_reference=False, verify=False)
        assert (r.status, r.solver) == ('optimal', 'clarabel'), (S, r.reason)


def test_order_zero_is_the_nominal_lqr(f16):
    A0, B0 = f16.nominal()
    P = sla.solve_continuous_are(A0, B0, f16.Q, f16.R)
    r = synthesize(f16, 'pc', order=0)
    assert r.trace_y == pytest.approx(np.trace(np.linalg.inv(P)), rel=1e-7)
    assert r.trace_y == pytest.approx(references()['f16']['nominal_lqr']['trace_y'], rel=1e-6)
    # tr Y barely weighs the small eigenvalues of Y (docs/numerics.md §3), so P = Y^-1 and
    # K = W P are known less precisely than tr Y.
    assert np.linalg.norm(r.P - P) <= 1e-4 * np.linalg.norm(P)
    K = -np.linalg.solve(f16.R, B0.T @ P)
    assert np.linalg.norm(r.K - K) <= 1e-3 * np.linalg.norm(K)


@pytest.mark.parametrize(('q', 'rr'), [(1.0, 1.0), (4.0, 0.25), (100.0, 1e-2)])
def test_scalar_lqr_closed_form(q, rr):
    # A = 0, B = 1: S = sqrt(q r), K = -sqrt(q / r). The parameter enters nothing.
    model = flat_model([['0*d']], [[1.0]], [[q]], [[rr]])
    r = synthesize(model, 'pc', order=3)
    assert r.P[0, 0] == pytest.approx(np.sqrt(q * rr), rel=1e-6)
    # At the optimum the constraint is tangent to the objective's level set, so W,
    # and K = W P, are fixed only to about the square root of the solver tolerance.
    assert r.K[0, 0] == pytest.approx(-np.sqrt(q / rr), rel=1e-3)


def test_split_coupled_and_dense_agree(rng):
    model = random_model(rng)
    for order in (1, 2, 3):
        ref = synthesize(model, 'pc', order=order, formulation='split')
        for form in ('coupled', 'dense'):
            r = synthesize(model, 'pc', order=order, formulation=form)
            assert r.status == 'optimal' and r.formulation == form
            assert r.trace_y == pytest.approx(ref.trace_y, rel=1e-7), (order, form)


def test_a_second_solver_agrees(rng):
    model = random_model(rng)
    for order in (1, 4):
        a = synthesize(model, 'pc', order=order, solver='clarabel')
        b = synthesize(model, 'pc', order=order, solver='cvxopt')
        assert a.solver == 'clarabel' and b.solver == 'cvxopt'
        assert a.trace_y == pytest.approx(b.trace_y, rel=1e-7)
        np.testing.assert_allclose(a.K, b.K, rtol=1e-4, atol=1e-5)


@pytest.mark.filterwarnings('ignore:Solution may be inaccurate')
def test_monte_carlo_lmi_against_an_independent_cvxpy_formulation(rng):
    """The paper's mc:optimal, written directly with cvxpy (-Q^-1, -R^-1 blocks).

    No solver status is trusted (test/certify.py): the multipliers of cvxpy's
    Clarabel and CVXOPT each give a weak-duality upper bound on tr Y* (the tighter
    counts), and the package's (Y, W), verified feasible in this independent form
    by eigenvalues, a lower one. They must agree to 1e-7. (With cvxpy 1.9.4 and
    Clarabel 0.11.1, Clarabel says optimal_inaccurate and its bound is 1.1e-7 above
    the package's tr Y; CVXOPT's is 3.4e-8 above.)
    """
    cp = pytest.importorskip('cvxpy')
    from certify import dual_upper_bound, feasible_lower_bound, feasible_radius, inverse_schur_lmi

    from pc_robust_ros.core.problem import sample_parameters

    model = random_model(rng)
    ours = synthesize(model, 'mc', samples=30, seed=4, reduce=False)
    A, B = model.matrices(sample_parameters(model, 30, 4))
    n, m = model.n, model.m
    Y = cp.Variable((n, n), symmetric=True)
    W = cp.Variable((m, n))
    Qi, Ri = np.linalg.inv(model.Q), np.linalg.inv(model.R)
    cons = [cp.bmat([[a @ Y + Y @ a.T + b @ W + W.T @ b.T, Y, W.T],
                     [Y, -Qi, np.zeros((n, m))],
                     [W, np.zeros((m, n)), -Ri]]) << 0 for a, b in zip(A, B, strict=True)]
    prob = cp.Problem(cp.Maximize(cp.trace(Y)), cons)
    bounds = {}
    for solver in ('CLARABEL', 'CVXOPT'):
        try:
            prob.solve(solver=solver)
        except cp.error.SolverError:
            continue
        if all(c.dual_value is not None for c in cons):
            forms = [lambda Y, W, a=a, b=b: inverse_schur_lmi(a, b, model.Q, model.R, Y, W)
                     for a, b in zip(A, B, strict=True)]
            bounds[f'{solver} {prob.status}'] = dual_upper_bound(
                forms, [c.dual_value for c in cons], n, m,
                feasible_radius(A, B, model.Q, model.R))
    assert bounds, 'neither solver returned multipliers'
    upper = min(bounds.values())
    lower, shrink = feasible_lower_bound(A, B, model.Q, model.R, ours.Y, ours.W)
    assert shrink >= 1 - 1e-8
    # The optimum lies in [lower, upper]; the package's own point may exceed it by its
    # solver's feasibility tolerance, so its value is held to the bracket's tolerance.
    assert lower <= upper and abs(ours.trace_y - upper) <= 1e-7 * abs(upper)
    assert upper - lower <= 1e-7 * abs(upper), (lower, bounds)


def test_order_20_gain_is_robustly_stable(f16):
    r = synthesize(f16, 'pc', order=20)
    v = r.verification
    assert v.robustly_stable and v.verification_set.startswith('grid of 2001 points')
    assert v.max_real_eig == pytest.approx(
        references()['f16']['order20_max_real_eig']['value'], abs=2e-4)
    assert np.isfinite(v.expected_cost) and v.expected_cost > 0
    assert v.lmi_residual <= 1e-7


def test_monte_carlo_trend_and_reproducibility(f16):
    means = []
    for S in (5, 10, 50, 200):
        vals = [synthesize(f16, 'mc', samples=S, seed=seed, worst_case_reference=False,
                           verify=False).trace_y for seed in range(8)]
        means.append(np.mean(vals))
    assert all(np.diff(means) < 0), means
    a = synthesize(f16, 'mc', samples=200, seed=7)
    b = synthesize(f16, 'mc', samples=200, seed=7)
    assert np.array_equal(a.K, b.K) and a.trace_y == b.trace_y


def test_result_is_json_with_the_documented_keys(f16):
    r = synthesize(f16, 'mc', samples=50, seed=1)
    d = json.loads(json.dumps(r.to_dict(), allow_nan=False))
    assert tuple(d) == RESULT_KEYS
    assert d['method'] == 'mc' and d['samples'] == 50 and d['seed'] == 1 and d['order'] is None
    assert np.asarray(d['K']).shape == (2, 5)
    assert d['blocks']['count'] == 2 and d['blocks']['points'] == 50


# -- Theorems 1 and 2 ---------------------------------------------------------------

def test_theorem1_certifies_the_order_20_gain(f16):
    K = synthesize(f16, 'pc', order=20).K
    a = analyze(f16, K, 'pc', order=20)
    assert a.status == 'optimal' and a.alpha > 0
    # alpha cannot beat the slowest closed-loop mode at a block: alpha <= -2 max Re λ.
    assert a.alpha <= a.verification.alpha_upper_bound * (1 + 1e-9)
    for d in (-1.0, 0.0, 1.0):  # the certificate holds on the hull of the nodes
        A, B = f16.matrices(np.array([[d * 0.99375]]))
        Acl = A[0] + B[0] @ K
        M = Acl.T @ a.P + a.P @ Acl + a.alpha * a.P
        assert np.linalg.eigvalsh(M).max() <= 1e-6 * np.linalg.norm(a.P)


def test_theorem2_meets_the_decay_rate(f16):
    r = synthesize(f16, 'pc', order=5, theorem=2, decay_rate=0.5)
    assert r.status == 'optimal' and r.alpha >= 0.5 * (1 - 1e-6)
    # E[x^T P x] decaying at alpha needs every closed-loop mode at Re <= -alpha / 2.
    assert r.verification.max_real_eig <= -0.25 + 1e-6


@pytest.mark.slow  # over 5 s
def test_theorem2_maximises_the_decay_rate(f16):
    r = synthesize(f16, 'pc', order=5, theorem=2, maximize_decay=True, cost_bound=10.0)
    assert r.status == 'optimal' and r.alpha > 0.3
    A0, B0 = f16.nominal()
    nominal = np.trace(sla.solve_continuous_are(A0, B0, f16.Q, f16.R))
    assert np.trace(r.P) <= 10.0 * nominal * (1 + 1e-6)


def test_trace_p_objective_lowers_the_cost_bound(f16):
    ty = synthesize(f16, 'pc', order=5)
    tp = synthesize(f16, 'pc', order=5, objective='trace_p')
    assert tp.status == 'optimal'
    assert np.trace(tp.P) < np.trace(ty.P)
    assert tp.trace_y < ty.trace_y


def test_decay_constraint_of_theorem3(f16):
    r = synthesize(f16, 'pc', order=5, decay_rate=0.1)
    assert r.status == 'optimal' and r.alpha >= 0.1 * (1 - 1e-6)
    assert r.trace_y < synthesize(f16, 'pc', order=5).trace_y


# -- bad input -----------------------------------------------------------------------

def test_unstabilizable_pair_is_a_clear_error():
    # x1 is unstable (+1) and no input reaches it.
    model = flat_model([['1 + 0.1*d', '0'], ['0', '-1']], [[0.0], [1.0]], np.eye(2), [[1.0]])
    with pytest.raises(SynthesisError, match='not stabilizable.*λ = 1'):
        synthesize(model, 'pc', order=2)


def test_infeasible_decay_rate_is_reported():
    # x1 decays at 1 whatever the input: E[V] cannot decay faster than 2.
    model = flat_model([['-1 + 0.1*d', '0'], ['0', '1']], [[0.0], [1.0]], np.eye(2), [[1.0]])
    for theorem in (2, 3):
        r = synthesize(model, 'pc', order=2, theorem=theorem, decay_rate=3.0)
        assert r.status == 'infeasible' and r.K is None
        assert 'no gain certifies decay rate 3' in r.reason
    assert synthesize(model, 'pc', order=2, theorem=2, decay_rate=1.5).status == 'optimal'


def test_gaussian_at_high_order_warns_about_unbounded_nodes(f16):
    p = dict(f16.source)
    p['model.uncertainty.densities'] = ['normal(0, 1)']
    from pc_robust_ros.params import model_from_parameters

    model = model_from_parameters(p)
    r = synthesize(model, 'pc', order=20)
    assert 'unbounded support' in r.reason and 'Gauss nodes reach' in r.reason
    assert 'truncated_normal' in r.reason
    assert r.status in ('optimal', 'infeasible', 'inaccurate', 'failed')


def test_wrong_shaped_gain_is_rejected(f16):
    with pytest.raises(ArgumentError, match='K must be 2x5, got 5x2'):
        analyze(f16, np.zeros((5, 2)))


@pytest.mark.parametrize(('kwargs', 'fragment', 'error'), [
    ({'method': 'bayes'}, 'method must be one of', DesignError),
    ({'theorem': 4}, 'theorem must be 2 or 3', DesignError),
    ({'objective': 'trace_k'}, 'objective must be one of', DesignError),
    ({'decay_rate': -1.0}, 'decay_rate must be >= 0', DesignError),
    ({'theorem': 2}, 'theorem 2 needs decay_rate > 0', DesignError),
    ({'order': -1}, 'order must be an integer >= 0', DesignError),
    ({'method': 'mc', 'samples': 0}, 'samples must be an integer >= 1', DesignError),
    ({'formulation': 'sparse'}, 'formulation must be one of', DesignError),
    ({'method': 'mc', 'formulation': 'dense'}, "formulation 'dense' applies to method pc only",
     DesignError),
])
def test_bad_arguments_name_the_field(f16, kwargs, fragment, error):
    kw = {'method': 'pc', **kwargs}
    with pytest.raises(error, match=fragment):
        synthesize(f16, kw.pop('method'), **kw)
