"""Discrete-time design: zero-order hold, discrete Theorems 1-3, verification, limits.

The reference values come from ``test/data/discrete_reference.json``, computed by
``test/discrete_reference.py``: a dense cvxpy formulation of discrete Theorem 3 with
its own Gauss quadrature and coordinates, which shares no code with the package.
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal as ss

from pc_robust_ros.core import (
    ModelError,
    UncertainModel,
    ems_decay_factor,
    mc_dlqr,
    pc_dlqr,
    pc_lqr,
    synthesize,
    worst_case_dlqr,
)
from pc_robust_ros.core.errors import DesignError
from pc_robust_ros.core.galerkin import galerkin
from pc_robust_ros.core.pc import generate_expansion
from pc_robust_ros.core.verify import expected_cost
from pc_robust_ros.core.zoh import zoh

REFERENCE = Path(__file__).parent / 'data' / 'discrete_reference.json'
FAST = dict(worst_case_reference=False, verify=False)


def _reference(name):
    return json.loads(REFERENCE.read_text())[name]


def _order(name, order):
    (case,) = [c for c in _reference(name)['cases'] if c['order'] == order]
    return case


def _affine_model():
    spec = _reference('random3')['matrices']
    return UncertainModel.from_arrays([np.array(spec['A0']), np.array(spec['A1'])],
                                      [np.array(spec['B0'])], np.array(spec['Q']),
                                      np.array(spec['R']), ['uniform(-1, 1)'])


def test_zero_order_hold_matches_scipy_cont2discrete(f16):
    held = f16.held(0.1)
    deltas = np.array([[-1.0], [-0.3], [0.0], [0.7], [1.0]])
    Ad, Bd = held.matrices(deltas)
    A, B = f16.matrices(deltas)
    for k in range(len(deltas)):
        ref = ss.cont2discrete((A[k], B[k], np.eye(5), np.zeros((5, 2))), 0.1, method='zoh')
        assert np.abs(Ad[k] - ref[0]).max() <= 1e-13 * np.abs(ref[0]).max()
        assert np.abs(Bd[k] - ref[1]).max() <= 1e-13 * np.abs(ref[1]).max()
    # The model's own split of the held plant gives the same matrices.
    s = held.structure
    A2, B2 = s.matrices(s.coefficients(deltas, held.names))
    assert np.abs(A2 - Ad).max() <= 1e-14 and np.abs(B2 - Bd).max() <= 1e-14
    assert not held.affine and held.discrete and not f16.discrete


def test_zoh_of_a_scalar_plant_is_closed_form():
    Ad, Bd = zoh(np.array([[-2.0]]), np.array([[3.0]]), 0.25)
    assert Ad[0, 0] == pytest.approx(math.exp(-0.5), rel=1e-15)
    assert Bd[0, 0] == pytest.approx(3.0 * (1 - math.exp(-0.5)) / 2.0, rel=1e-14)


def test_held_galerkin_matrices_have_converged(f16):
    held = f16.held(0.1)
    pc = generate_expansion(4, held.densities)
    gal = galerkin(held, pc)
    # Against a 200-point Gauss rule for every entry: the rule stopped where they agree.
    nodes, weights = pc.quadrature(200)
    Phi = pc.evaluate(nodes)
    g = held.structure.coefficients(nodes, held.names)
    refs = [Phi.T @ ((weights * g[:, k])[:, None] * Phi) for k in range(len(gal.T))]
    # The rule's test: changes within 1e-13 of the largest entry of all the matrices (the
    # entries g = [A_d(Δ) - A_d(0)]_ij are rounded to ~1e-16 absolutely).
    scale = max(np.abs(r).max() for r in refs)
    assert max(np.abs(T - r).max() for T, r in zip(gal.T, refs, strict=True)) <= 1e-13 * scale


@pytest.mark.parametrize('order', [1, 2, 3])
def test_f16_discrete_theorem3_matches_an_independent_dense_formulation(f16, order):
    ref = _order('f16_T0.1', order)
    r = pc_dlqr(f16, 0.1, order=order, **FAST)
    assert r.ok and r.sample_time == 0.1
    assert r.trace_y == pytest.approx(ref['trace_y'], rel=1e-6)
    # The optimum is flat in W: an error ε in tr Y moves K by O(√ε) (the reference's two
    # solvers, both within 1e-7 in tr Y, differ by up to 4e-5 of K). So K is compared
    # at √1e-7 ≈ 3e-4 (1e-3), and by what it does: the closed loops' spectral radii
    # (which inherit that flatness: 1.5e-6 apart at order 3).
    K = np.array(ref['K'])
    assert np.abs(r.K - K).max() <= 1e-3 * np.abs(K).max()
    grid = np.linspace(-1, 1, 201)[:, None]
    held = f16.held(0.1)
    radius = [np.abs(np.linalg.eigvals(held.closed_loop(k, grid))).max() for k in (r.K, K)]
    assert radius[0] == pytest.approx(radius[1], rel=1e-5)


@pytest.mark.parametrize('order', [1, 2, 3])
def test_affine_discrete_theorem3_matches_an_independent_dense_formulation(order):
    ref = _order('random3', order)
    model = _affine_model()
    discrete = UncertainModel(model.parameters, model.A, model.B, model.Q, model.R,
                              model.states, model.inputs, sample_time=1.0)
    r = synthesize(discrete, 'pc', order=order, **FAST)
    assert r.ok and r.formulation == 'split'
    assert r.trace_y == pytest.approx(ref['trace_y'], rel=1e-6)
    K = np.array(ref['K'])
    assert np.abs(r.K - K).max() <= 5e-5 * np.abs(K).max()
    # The exact split equals the coupled Galerkin LMI.
    c = synthesize(discrete, 'pc', order=order, formulation='coupled', **FAST)
    assert c.ok and c.trace_y == pytest.approx(r.trace_y, rel=1e-6)


def test_discrete_theorem1_matches_an_independent_bisection(f16):
    ref = _reference('theorem1_f16_T0.1_order2')
    a = ems_decay_factor(f16, np.array(ref['K']), 0.1, order=ref['order'])
    assert a.ok and a.sample_time == 0.1
    assert a.rho == pytest.approx(ref['rho'], abs=1e-6)
    assert a.rho >= ref['spectral_radius_lower_bound'] - 1e-12


def test_discrete_design_approaches_the_continuous_one_as_t_goes_to_zero(f16):
    c = pc_lqr(f16, order=2, **FAST)
    errs = []
    for T in (0.04, 0.02, 0.01):
        d = pc_dlqr(f16, T, order=2, **FAST)
        assert d.ok
        errs.append((abs(d.trace_y / T - c.trace_y) / c.trace_y,
                     np.abs(d.K - c.K).max() / np.abs(c.K).max()))
    # First-order convergence: each halving of T about halves both errors.
    for (y0, k0), (y1, k1) in zip(errs, errs[1:], strict=False):
        assert 0.4 < y1 / y0 < 0.6 and 0.4 < k1 / k0 < 0.6
    assert errs[-1][0] < 0.011 and errs[-1][1] < 0.027  # at T = 0.01 s


def test_discrete_verification_uses_spectral_radius_and_stein_cost(f16):
    r = pc_dlqr(f16, 0.4, order=3, worst_case_reference=False)
    v = r.verification
    assert r.ok and v.max_real_eig is None and v.robustly_stable
    held = f16.held(0.4)
    grid = np.linspace(-1, 1, 2001)[:, None]
    rad = np.abs(np.linalg.eigvals(held.closed_loop(r.K, grid))).max()
    assert v.max_spectral_radius == pytest.approx(rad, rel=1e-12)
    # E[tr P_Δ] against scipy's Stein solver with 64 Gauss-Legendre nodes.
    x, w = np.polynomial.legendre.leggauss(64)
    Acl = held.closed_loop(r.K, x[:, None])
    QK = f16.Q + r.K.T @ f16.R @ r.K
    ref = sum(wk / 2 * np.trace(sla.solve_discrete_lyapunov(a.T, QK))
              for wk, a in zip(w, Acl, strict=True))
    assert v.expected_cost == pytest.approx(ref, rel=1e-9)
    cost, _ = expected_cost(held, r.K)
    assert cost == pytest.approx(ref, rel=1e-9)
    # What the certificate covers for a held plant: a sampled fraction, with a bound.
    cr = r.certified_region
    assert cr.kind == 'sample' and r.certified_mass == 1.0
    assert 'A_cl^T P A_cl ⪯ exp(-alpha T) P' in cr.description


def test_continuous_gain_breaks_at_slow_sampling_where_the_discrete_one_holds(f16):
    c = pc_lqr(f16, order=5, **FAST)
    held = f16.held(0.4)
    grid = np.linspace(-1, 1, 201)[:, None]
    assert np.abs(np.linalg.eigvals(held.closed_loop(c.K, grid))).max() > 1.5
    d = pc_dlqr(f16, 0.4, order=5, worst_case_reference=False)
    assert d.ok and d.verification.max_spectral_radius < 0.96


def test_monte_carlo_and_worst_case_counterparts(f16):
    m = mc_dlqr(f16, 0.4, samples=50, **FAST)
    assert m.ok and m.method == 'mc' and m.sample_time == 0.4
    w = worst_case_dlqr(f16, 0.4, **FAST)
    assert w.ok and w.method == 'worst_case'
    assert 'worst case on a grid' in w.reason
    model = _affine_model()
    discrete = UncertainModel(model.parameters, model.A, model.B, model.Q, model.R,
                              model.states, model.inputs, sample_time=1.0)
    v = synthesize(discrete, 'worst_case', **FAST)
    assert v.ok and v.blocks.points == 2  # the two vertices of [-1, 1]


def test_sample_time_errors_name_the_field(f16):
    discrete = UncertainModel(f16.parameters, f16.A, f16.B, f16.Q, f16.R, f16.states,
                              f16.inputs, sample_time=0.1)
    with pytest.raises(ModelError, match=r'^the model is discrete-time with sample time 0\.1 '
                                         r's; it cannot be designed at sample time 0\.2 s'):
        synthesize(discrete, 'pc', sample_time=0.2)
    with pytest.raises(DesignError, match=r'^sample_time must be a number of seconds >= 0, '
                                          r'got -1$'):
        synthesize(f16, 'pc', sample_time=-1)
    with pytest.raises(DesignError, match=r'^sample_time must be a number of seconds > 0, '
                                          r'got 0$'):
        pc_dlqr(f16, 0)
    with pytest.raises(DesignError, match=r"^formulation 'dense' is the continuous-time LMI"):
        synthesize(f16, 'pc', sample_time=0.1, formulation='dense')
    with pytest.raises(ModelError, match=r'^model.sample_time must be a number of seconds '
                                         r'>= 0, got -0.5$'):
        UncertainModel(f16.parameters, f16.A, f16.B, f16.Q, f16.R, f16.states, f16.inputs,
                       sample_time=-0.5)


def test_a_discrete_model_file_and_its_report(tmp_path):
    from pc_robust_ros.params import load_model, parameters_of

    p = tmp_path / 'd.yaml'
    p.write_text("""/**:
  ros__parameters:
    model:
      states: [x1, x2, x3]
      inputs: [u]
      sample_time: 0.1
      uncertainty:
        names: [d]
        densities: ['uniform(-1, 1)']
      A: ['1.0', '0.1', '0', '0', '1.0', '0.1', '0.05*d', '0', '0.95']
      B: [0.0, 0.0, 0.1]
      Q: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
      R: [1.0]
""")
    model = load_model(p)
    assert model.discrete and model.sample_time == 0.1 and not model.hold
    assert parameters_of(model)['model.sample_time'] == 0.1
    r = synthesize(model, 'pc', order=3)
    d = r.to_dict()
    assert d['sample_time'] == 0.1 and d['rho'] == pytest.approx(math.exp(-0.05 * r.alpha))
    assert r.formulation == 'split' and r.blocks.hull_vertices == 2
    assert r.certified_region.kind == 'interval'


def test_the_breakdown_figure(f16, tmp_path):
    from pc_robust_ros.report.sample_time import breakdown, plot_breakdown

    b = breakdown(f16, periods=(0.3, 0.4), order=5)
    # The README's figures: the continuous gain passes 1 between 0.30 and 0.35 s and is
    # 1.73 at 0.4 s; the discrete design stays below 1.
    assert b.continuous[0] == pytest.approx(0.9904, abs=1e-4)
    assert b.continuous[1] == pytest.approx(1.7271, abs=1e-4)
    assert np.all(b.discrete < 0.97) and b.breaks_between() == (0.3, 0.4)
    out = plot_breakdown(b, tmp_path / 'b.png')
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_analyze_on_the_command_line_with_a_sample_time(tmp_path):
    import subprocess
    import sys

    exe = Path(sys.prefix) / 'bin' / 'pc-robust'
    gain = tmp_path / 'k.json'
    r = subprocess.run([str(exe), 'synthesize', '--sample-time', '0.4', '--order', '3',
                        '--no-worst-case-reference', '--json'], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    gain.write_text(r.stdout)
    assert json.loads(r.stdout)['sample_time'] == 0.4
    a = subprocess.run([str(exe), 'analyze', '--gain', str(gain), '--sample-time', '0.4',
                        '--order', '3'], capture_output=True, text=True)
    assert a.returncode == 0, a.stderr
    assert 'sample time   0.4 s' in a.stdout and 'rho           0.955' in a.stdout
    c = subprocess.run([str(exe), 'analyze', '--gain', str(gain), '--order', '3'],
                       capture_output=True, text=True)
    # The same gain as a continuous controller: Theorem 1 in continuous time.
    assert c.returncode == 0 and 'rho' not in c.stdout


def test_the_lower_bound_design_of_the_anchor(f16):
    """Both steps against independent cvxpy formulations, and what its K certifies."""
    import cvxpy as cp

    from pc_robust_ros.core.lower_bound import galerkin_riccati

    # Step 1 as the anchor poses it: max tr P over a full P with the Riccati LMI. Its
    # optimum is the stabilising DARE solution (the maximal solution of the inequality),
    # which the package computes by scipy's DARE solver. Checked on the well-scaled
    # random model (the F-16's P̄ spans too many decades for a plain SDP: both CVXOPT
    # and Clarabel fail there).
    model = _affine_model()
    discrete = UncertainModel(model.parameters, model.A, model.B, model.Q, model.R,
                              model.states, model.inputs, sample_time=1.0)
    for order in (1, 2):
        gal = galerkin(discrete, generate_expansion(order, discrete.densities))
        Pbar, residual = galerkin_riccati(gal.Abar, gal.Bbar, gal.Qbar, gal.Rbar)
        assert abs(residual) < 1e-12
        Ab, Bb = gal.Abar, gal.Bbar
        P = cp.Variable(Pbar.shape, symmetric=True)
        M = cp.bmat([[Ab.T @ P @ Ab + gal.Qbar - P, Ab.T @ P @ Bb],
                     [Bb.T @ P @ Ab, gal.Rbar + Bb.T @ P @ Bb]])
        prob = cp.Problem(cp.Maximize(cp.trace(P)), [0.5 * (M + M.T) >> 0])
        prob.solve(solver='CLARABEL')
        # No solver status is trusted: every feasible P has P ⪯ P_K, the cost matrix of any
        # stabilising K ([I; K]ᵀ M(P) [I; K] ⪰ 0, iterated), so the gain of cvxpy's P bounds
        # max tr P from above, exactly (a Lyapunov solve); Pbar, which satisfies the DARE,
        # attains it within 1e-7.
        Pc = np.asarray(P.value)
        Kc = -np.linalg.solve(gal.Rbar + Bb.T @ Pc @ Bb, Bb.T @ Pc @ Ab)
        Acl = Ab + Bb @ Kc
        assert max(abs(np.linalg.eigvals(Acl))) < 1
        upper = np.trace(sla.solve_discrete_lyapunov(Acl.T, gal.Qbar + Kc.T @ gal.Rbar @ Kc))
        assert np.trace(Pbar) <= upper * (1 + 1e-12)
        assert upper - np.trace(Pbar) <= 1e-7 * np.trace(Pbar), (upper, prob.status)
    held = f16.held(0.1)
    gal = galerkin(held, generate_expansion(1, held.densities))
    Pbar, _ = galerkin_riccati(gal.Abar, gal.Bbar, gal.Qbar, gal.Rbar)
    Ab, Bb = gal.Abar, gal.Bbar
    # Step 2: the fit of I ⊗ K to -Z, posed in cvxpy (sum of squares, H^(1/2) weighted).
    r = synthesize(f16, 'pc_lower_bound', order=1, sample_time=0.1, verify=False)
    H = gal.Rbar + Bb.T @ Pbar @ Bb
    Z = np.linalg.solve(H, Bb.T @ Pbar @ Ab)
    K = cp.Variable((f16.m, f16.n))
    Hh = np.linalg.cholesky(H).T
    fit = cp.Problem(cp.Minimize(cp.sum_squares(Hh @ (cp.kron(np.eye(gal.terms), K) + Z))))
    fit.solve(solver='CLARABEL')
    assert np.abs(r.K - K.value).max() <= 1e-6 * np.abs(K.value).max()
    # At T = 0.4 s and order 5 its K happens to be EMS-stabilising, and stable on the grid.
    lb = synthesize(f16, 'pc_lower_bound', order=5, sample_time=0.4)
    v = lb.verification
    assert lb.ok and v.ems_stabilising and v.robustly_stable
    assert lb.rho == pytest.approx(v.theorem1_rho) and lb.rho < 1
    assert v.lower_bound_trace_p > 0 and lb.trace_y is None
    with pytest.raises(DesignError, match=r'^method pc_lower_bound is a discrete-time design'):
        synthesize(f16, 'pc_lower_bound')


def test_discrete_theorem2_and_min_trace_p(f16):
    by_y = pc_dlqr(f16, 0.4, order=3, **FAST)
    by_p = pc_dlqr(f16, 0.4, order=3, objective='trace_p', **FAST)
    assert by_p.ok and by_p.verification.objective == 'trace_p'
    assert by_p.verification.trace_p < by_y.verification.trace_p
    # Theorem 2: E[xᵀPx] shrinks by exp(-alpha T) a step at least, alpha = 0.1 /s.
    d = pc_dlqr(f16, 0.4, order=3, theorem=2, decay_rate=0.1, **FAST)
    assert d.ok and d.alpha >= 0.1 * (1 - 1e-6)
    assert d.rho <= math.exp(-0.5 * 0.1 * 0.4) * (1 + 1e-9)
    held = f16.held(0.4)
    gal = galerkin(held, generate_expansion(3, held.densities))
    Acl = gal.Abar + gal.Bbar @ np.kron(np.eye(gal.terms), d.K)
    Pb = np.kron(np.eye(gal.terms), d.P)
    # The certificate itself, on the Galerkin system: Ā_clᵀ P̄ Ā_cl ⪯ ρ² P̄.
    Ph = np.linalg.inv(np.linalg.cholesky(Pb))
    lam = np.linalg.eigvalsh(Ph @ Acl.T @ Pb @ Acl @ Ph.T).max()
    assert lam <= d.rho ** 2 * (1 + 1e-9)
