"""Coverage-driven design: the best gain certified on a box of given probability.

Every figure is checked against an independent computation: the box's mass with
scipy.stats, its certificate by eigenvalues at its vertices, the best interval by a
brute-force scan of vertex designs, coverage 1 against the worst-case design.
"""

import math

import numpy as np
import pytest
import scipy.stats as st
from models import f16_with, flat_model, two_parameter_f16

from pc_robust_ros.core import SynthesisError, pc_lqr, worst_case_lqr
from pc_robust_ros.core.design import design
from pc_robust_ros.core.errors import DesignError
from pc_robust_ros.core.lqr import coverage_dlqr, coverage_lqr


@pytest.fixture(scope='module')
def normal_f16(f16):
    return f16_with(f16, 'normal(0, 0.5)')


@pytest.fixture(scope='module')
def normal_999(normal_f16):
    return coverage_lqr(normal_f16, 0.999)


@pytest.fixture(scope='module')
def uniform_99(f16):
    return coverage_lqr(f16, 0.99)


def _cost_lmi_max_eig(model, K, P, delta):
    """Return the largest eigenvalue of A_cl^T P + P A_cl + Q + K^T R K over the points."""
    Acl = model.closed_loop(K, np.atleast_2d(delta))
    M = Acl.transpose(0, 2, 1) @ P + P @ Acl + model.Q + K.T @ model.R @ K
    return float(np.linalg.eigvalsh(M).max() / np.linalg.norm(P, 2))


def test_the_box_mass_is_exact(normal_999, uniform_99):
    (lo, hi), = normal_999.certified_region.bounds
    mass = st.norm(0, 0.5).cdf(hi) - st.norm(0, 0.5).cdf(lo)
    assert mass >= 0.999
    assert normal_999.certified_mass == pytest.approx(mass, abs=1e-14)
    (lo, hi), = uniform_99.certified_region.bounds
    mass = st.uniform(-1, 2).cdf(hi) - st.uniform(-1, 2).cdf(lo)
    assert mass >= 0.99 and uniform_99.certified_mass == pytest.approx(mass, abs=1e-14)
    assert normal_999.coverage.certificate == 'vertices'
    assert normal_999.coverage.mass_method.startswith('exact')


def test_the_box_certificate_holds_at_its_vertices(normal_f16, normal_999):
    r = normal_999
    (lo, hi), = r.certified_region.bounds
    assert _cost_lmi_max_eig(normal_f16, r.K, r.P, [[lo], [hi]]) <= 1e-7
    # ... so on the whole interval (affine in Δ), and not much beyond it: it is tight.
    inside = np.linspace(lo, hi, 201)[:, None]
    assert _cost_lmi_max_eig(normal_f16, r.K, r.P, inside) <= 1e-7
    beyond = [[lo - 0.05 * (hi - lo)], [hi + 0.05 * (hi - lo)]]
    assert _cost_lmi_max_eig(normal_f16, r.K, r.P, beyond) > 1e-5


def test_the_best_interval_against_a_brute_force_scan(normal_f16, normal_999):
    """Vertex designs (worst_case_lqr on uniform(l, u)) on 41 splits of the excluded mass."""
    F = st.norm(0, 0.5)
    c = 0.999

    def vertex_design(s):
        lo, hi = F.ppf(s * (1 - c)), F.ppf(1 - (1 - s) * (1 - c))
        m = f16_with(normal_f16, f'uniform({float(lo)!r}, {float(hi)!r})')
        return worst_case_lqr(m, verify=False, worst_case_reference=False).trace_y

    grid = np.linspace(0.02, 0.98, 41)
    scan = np.array([vertex_design(s) for s in grid])
    k = int(np.argmax(scan))
    # The scan's best, refined by the parabola through its neighbours.
    a, b, cc = np.polyfit(grid[k - 1:k + 2], scan[k - 1:k + 2], 2)
    s_best, best = -b / (2 * a), cc - b * b / (4 * a)
    r = normal_999
    (lo, hi), = r.certified_region.bounds
    s_found = F.cdf(lo) / (1 - c)
    assert r.trace_y >= scan.max()
    assert r.trace_y == pytest.approx(best, rel=1e-6)
    assert s_found == pytest.approx(s_best, abs=0.01)
    # Not the central interval: shape matters, since A(Δ) is not symmetric in Δ.
    assert abs(s_found - 0.5) > 0.2


def test_the_faces_cost_the_same_at_an_inner_optimum(normal_999):
    """KKT: moving tail mass from one free face to the other gains nothing at the optimum."""
    lower, upper = normal_999.coverage.face_costs
    assert not lower.at_support_end and not upper.at_support_end
    # To the precision the search stops at: less than 1e-7 of tr Y left to gain, i.e. a
    # slope dJ/ds <= 0.08 for the curvature of this model, 1% of the face costs.
    assert lower.d_objective_d_tail == pytest.approx(upper.d_objective_d_tail, rel=1e-2)
    assert lower.tail_mass + upper.tail_mass == pytest.approx(0.001, rel=1e-6)


def test_normal_f16_beats_every_pc_order_and_the_central_box(normal_f16, normal_999):
    """Done when: a certified mass >= 0.999, above every PC order certifying that much."""
    r = normal_999
    assert r.status == 'optimal' and r.certified_mass >= 0.999
    covering = []
    for order in range(1, 13):
        pc = pc_lqr(normal_f16, order=order, verify=False, worst_case_reference=False)
        if pc.certified_mass >= 0.999:
            covering.append(order)
            assert r.trace_y > pc.trace_y, order
    assert covering == list(range(5, 13))
    central = r.coverage.central_box
    assert central.mass >= 0.999 and central.bounds[0][0] == -central.bounds[0][1]
    assert r.trace_y > central.trace_y + 1.0
    assert r.coverage.pc.order == 5
    assert r.coverage.pc.trace_y == pytest.approx(678.645, abs=1e-3)


def test_uniform_f16_lies_between_pc_order_5_and_the_worst_case(f16, uniform_99):
    r = uniform_99
    wc = worst_case_lqr(f16).trace_y
    pc5 = pc_lqr(f16, order=5)
    assert pc5.certified_mass < 0.99
    assert wc < r.trace_y < pc5.trace_y
    assert r.trace_y > r.coverage.central_box.trace_y
    # The optimum puts the whole excluded mass at the upper face.
    assert r.certified_region.bounds == ((-1.0, pytest.approx(0.98, abs=1e-9)),)
    lower, upper = r.coverage.face_costs
    assert lower.at_support_end and upper.d_objective_d_tail > lower.d_objective_d_tail
    assert r.coverage.worst_case.trace_y == pytest.approx(wc, rel=1e-9)


def test_coverage_one_of_a_bounded_model_is_the_worst_case(f16):
    r = coverage_lqr(f16, 1.0)
    wc = worst_case_lqr(f16)
    assert r.certified_region.bounds == ((-1.0, 1.0),) and r.certified_mass == 1.0
    assert r.trace_y == pytest.approx(wc.trace_y, rel=1e-8)
    np.testing.assert_allclose(r.K, wc.K, rtol=1e-3, atol=1e-6)


def test_coverage_near_one_tends_to_the_worst_case(f16):
    wc = worst_case_lqr(f16, worst_case_reference=False).trace_y
    near = [coverage_lqr(f16, c, compare=False).trace_y for c in (0.9, 0.999, 0.99999)]
    assert near[0] > near[1] > near[2] > wc
    assert near[2] == pytest.approx(wc, rel=1e-5)


def test_a_polynomial_model_is_proved_on_its_box():
    """A(Δ) with Δ and Δ²: the cover of g(box) proves the LMI on every Δ of the box."""
    A = [['0', '1'], ['-1 - 0.5*d - 0.3*d**2', '-0.5 + 0.2*d']]
    m = flat_model(A, [[0.0], [1.0]], np.eye(2), [[1.0]], densities=('normal(0, 0.5)',))
    r = coverage_lqr(m, 0.99)
    assert r.status == 'optimal' and r.coverage.certificate == 'hull'
    (lo, hi), = r.certified_region.bounds
    assert st.norm(0, 0.5).cdf(hi) - st.norm(0, 0.5).cdf(lo) >= 0.99
    grid = np.linspace(lo, hi, 4001)[:, None]
    assert _cost_lmi_max_eig(m, r.K, r.P, grid) <= 1e-7
    assert r.trace_y > r.coverage.central_box.trace_y


def test_a_held_model_is_certified_on_a_sample(f16):
    r = coverage_dlqr(f16, 0.1, 0.99, compare=False)
    assert r.status == 'optimal' and r.sample_time == 0.1
    cov = r.coverage
    assert cov.certificate == 'sample' and cov.met
    assert r.certified_region.kind == 'sample'
    assert cov.mass_lower_bound >= 0.99 and r.certified_region.confidence == 0.99
    assert r.verification.max_spectral_radius < 1
    # The sample checks the LMI the box carries, the cost bound included: recheck it.
    assert 'A_cl^T P A_cl - exp(-alpha T) P + Q + K^T R K' in r.certified_region.description
    from pc_robust_ros.core.verify import CERTIFICATE_SEED, cost_lmi_max
    rng = np.random.default_rng(CERTIFICATE_SEED)
    held = f16.held(0.1)
    delta = held.parameters[0].density.sample(rng, r.certified_region.samples)[:, None]
    alpha = r.verification.decay_rate_requested  # imposed; r.alpha is what P proves
    lam = cost_lmi_max(held, r.P, r.K, alpha, held.closed_loop(r.K, delta))
    assert np.mean(lam <= 1e-9) == pytest.approx(r.certified_mass, abs=1e-12)


def test_two_parameters_shape_the_box(f16):
    m = two_parameter_f16(f16)
    r = coverage_lqr(m, 0.99)
    assert r.status == 'optimal' and r.coverage.search.startswith('SLSQP')
    bounds = r.certified_region.bounds
    mass = math.prod(st.uniform(-1, 2).cdf(u) - st.uniform(-1, 2).cdf(lo) for lo, u in bounds)
    assert mass >= 0.99 and r.certified_mass == pytest.approx(mass, abs=1e-12)
    corners = np.array([[a, b] for a in bounds[0] for b in bounds[1]])
    assert _cost_lmi_max_eig(m, r.K, r.P, corners) <= 1e-7
    assert r.trace_y > r.coverage.central_box.trace_y + 0.5
    assert r.trace_y > r.coverage.pc.trace_y > r.coverage.worst_case.trace_y


def test_without_duals_the_gradient_is_taken_by_solves(normal_f16, normal_999):
    r = coverage_lqr(normal_f16, 0.999, solver='cvxpy:CLARABEL', compare=False)
    assert r.coverage.finite_difference_solves > 0
    assert r.trace_y == pytest.approx(normal_999.trace_y, rel=1e-6)


@pytest.mark.parametrize('bad', [0, -0.1, 1.5, math.nan, 'high', True])
def test_a_bad_coverage_is_refused_by_name(f16, bad):
    with pytest.raises(DesignError, match=r'^coverage must be a probability in \(0, 1\], got'):
        coverage_lqr(f16, bad)


def test_bad_combinations_are_refused_by_name(f16, normal_f16):
    with pytest.raises(DesignError, match=r'^confidence must be a probability in \(0, 1\)'):
        coverage_lqr(f16, 0.99, confidence=1.0)
    with pytest.raises(SynthesisError, match=r'^coverage 1 asks for the whole support, but d '
                                             r'has unbounded support'):
        coverage_lqr(normal_f16, 1.0)
    with pytest.raises(DesignError, match=r'^coverage 0.99 designs for a probability in place '
                                          r'of method mc'):
        design(f16, 'mc', coverage=0.99)
    with pytest.raises(DesignError, match=r'^coverage designs the optimal gain of Theorem 3'):
        design(f16, coverage=0.99, theorem=2, decay_rate=0.1)
    with pytest.raises(DesignError, match=r'^coverage must be 0 \(off\) or a probability'):
        design(f16, coverage=2.0)
    assert design(f16, coverage=0.0, order=3).order == 3
