"""The scalable path: factored blocks, cvxopt with their Schur complement, the checks' budget.

Designs of 6-8 states (beyond the 41 variables from which cvxopt solves on the
blocks' factors), each certified against an independent dense formulation by
duality (``test/certify.py``, ``test/discrete_reference.py``), trusting no solver
status; the factored algebra against dense coefficients; the memory refusal and the
time limits, exactly.
"""

import contextlib
import io
import itertools
import re

import cvxpy as cp
import numpy as np
import pytest
import scipy.linalg as sla
from certify import dual_upper_bound, feasible_lower_bound, feasible_radius, inverse_schur_lmi
from dense_reference import theorem3_dense
from discrete_reference import (
    _z_coordinates,
    certify_theorem3,
    dense_discrete_theorem3,
    zoh_galerkin,
)
from models import coupled_model

from pc_robust_ros.core import SynthesisError, UncertainModel, synthesize
from pc_robust_ros.core import budget as budget_mod
from pc_robust_ros.core import synthesis as synthesis_mod
from pc_robust_ros.core.chain import solve_chain
from pc_robust_ros.core.conelp import relative_excess, solve_structured
from pc_robust_ros.core.factored import (
    Embedding,
    FactoredGroup,
    Term,
    full_index,
    schur_complement,
    sym_index,
)
from pc_robust_ros.core.names import Method, Objective, Status
from pc_robust_ros.core.problem import pose
from pc_robust_ros.core.scaling import scalings
from pc_robust_ros.core.solvers import (
    SHORT_BLOCK,
    SHORT_ROUNDS,
    STRUCTURED_MIN_VARIABLES,
    solve_sdp,
    structured,
)
from pc_robust_ros.core.subspace import FEASIBILITY_TOL
from pc_robust_ros.core.theorems import theorem3_program
from pc_robust_ros.core.verify import verify_gain

FAST = dict(worst_case_reference=False, verify=False)
STRUCTURED_DETAIL = 'cvxopt (factored Schur complement): optimal'


def robot(n, p, seed=0):
    """A0 shifted to spectral abscissa -0.3, p affine parameters with ||A_i|| = 0.15."""
    rng = np.random.default_rng(seed)
    m = max(1, n // 3)
    A0 = rng.normal(size=(n, n)) / np.sqrt(n)
    A0 -= (np.linalg.eigvals(A0).real.max() + 0.3) * np.eye(n)
    As = [0.15 * a / np.linalg.norm(a, 2) for a in rng.normal(size=(p, n, n))]
    return A0, As, rng.normal(size=(n, m)) / np.sqrt(n)


def robot_model(n, p, seed=0):
    A0, As, B = robot(n, p, seed)
    return UncertainModel.from_arrays([A0, *As], [B], np.eye(n), np.eye(B.shape[1]),
                                      ['uniform(-1, 1)'] * p)


def _dense(g, x):
    """F_j(x) from the group's dense coefficients (not its factored evaluation)."""
    return g.F0 + np.einsum('jiab,i->jab', g.F, x)


def test_factored_blocks_equal_their_dense_coefficients():
    """Two embeddings, a 1 x 1 variable, J = 3 blocks: value, adjoint, the scaled forms and
    the Schur complement of several groups against the dense coefficients' algebra."""
    rng = np.random.default_rng(3)
    n, m, N, J = 3, 2, 4, 3
    ny = n * (n + 1) // 2
    iy, iw, iz = sym_index(0, n), full_index(ny, m, n), sym_index(ny + m * n, n)
    it = full_index(2 * ny + m * n, 1, 1)
    nvar, a = 2 * ny + m * n + 1, N * n
    K = 2 * a
    F0 = rng.normal(size=(J, K, K))
    g1 = FactoredGroup(F0 + F0.transpose(0, 2, 1), nvar, (
        Embedding(np.arange(a), N, (Term(iy, rng.normal(size=(J, K, N * n))),
                                    Term(iw, rng.normal(size=(J, K, N * m))),
                                    Term(iz, rng.normal(size=(K, N * n))))),
        Embedding(np.arange(a, K), N, (Term(iy, rng.normal(size=(J, K, N * n))),)),
        Embedding(np.arange(K), K, (Term(it, -0.5 * np.eye(K)),))))
    g2 = FactoredGroup(np.zeros((1, n, n)), nvar,
                       (Embedding(np.arange(n), 1, (Term(iy, -0.5 * np.eye(n)),)),))
    x = rng.normal(size=nvar)
    U = rng.normal(size=(J, K, K))
    U = U + U.transpose(0, 2, 1)
    F = g1.F
    assert np.abs(g1.value(x) - _dense(g1, x)).max() <= 1e-13
    assert np.abs(g1.adjoint(U) - np.einsum('jiab,jab->i', F, U)).max() <= 1e-12
    H, scaled = 0.0, []
    for g in (g1, g2):
        Q = rng.normal(size=(g.count, g.size, g.size))
        sg = g.scaled(Q)
        scaled.append(sg)
        Bs = np.matmul(np.matmul(Q[:, None], g.F), Q.transpose(0, 2, 1)[:, None])
        V = rng.normal(size=(g.count, g.size, g.size))
        assert np.abs(sg.value(x) - np.einsum('jiab,i->jab', Bs, x)).max() <= 1e-12
        assert np.abs(sg.adjoint(V) - np.einsum('jiab,jab->i', Bs, 0.5 * (V + V.transpose(
            0, 2, 1)))).max() <= 1e-11
        H = H + np.einsum('jiab,jkab->ik', Bs, Bs)
    assert np.abs(schur_complement(scaled) - H).max() <= 1e-13 * np.abs(H).max()
    U1 = np.linalg.qr(rng.normal(size=(K, 5)))[0]
    one = g1.subset(np.array([1]))
    assert np.abs(one.compressed(U1).F[0] - np.einsum('ka,ikl,lb->iab', U1, F[1], U1)).max() \
        <= 1e-12
    dense = FactoredGroup.from_dense(g1.subset(np.array([0, 2])), nvar)
    assert np.abs(dense.F - F[[0, 2]]).max() <= 1e-14


def _assert_bracketed(r, A0, As, B, tol):
    """The dense LMI of a two-parameter, order-2 design (independent, test/dense_reference.py)
    bounds tr Y* from above by its multiplier and from below by the package's (Y, W),
    verified feasible there; the package's tr Y is within 1e-6 of a bracket narrower
    than 1e-6. ``tol``: the reference's CVXOPT tolerances."""
    n, m = B.shape

    def A(x):
        return A0 + sum(xi * Ai for xi, Ai in zip(x, As, strict=True))
    Q, R = np.eye(n), np.eye(m)
    ref = theorem3_dense(A, B, Q, R, 2, 2, points=4, abstol=tol, reltol=tol, feastol=tol)
    a, b, N = ref['Abar'][None], ref['Bbar'][None], ref['terms']
    upper = dual_upper_bound([ref['form']], [ref['Z']], n, m, feasible_radius(a, b, Q, R, N))
    lower, shrink = feasible_lower_bound(a, b, Q, R, r.Y, r.W, N)
    assert shrink >= 1 - 1e-6
    assert lower <= upper and abs(r.trace_y - upper) <= 1e-6 * abs(upper)
    assert upper - lower <= 1e-6 * abs(upper), (lower, upper, ref['status'])


def test_coupled_design_of_8_states_is_certified_by_the_dense_lmi():
    """Two parameters, total degree 2 (6 terms, a coupled block of 48, 88 variables):
    cvxopt on the factors; the dense LMI's multiplier bounds tr Y* from above, the
    package's (Y, W), verified in that LMI, from below; the bracket is within 1e-6."""
    A0, As, B = robot(8, 2, seed=11)
    model = robot_model(8, 2, seed=11)
    r = synthesize(model, 'pc', order=2, **FAST)
    assert r.ok and r.formulation == 'coupled' and r.n_variables >= STRUCTURED_MIN_VARIABLES
    assert r.solver == 'cvxopt' and STRUCTURED_DETAIL in r.verification.solver_log[-1]

    _assert_bracketed(r, A0, As, B, 1e-9)


def test_a_small_coupled_block_goes_to_cvxopt_whole_after_a_few_subspace_rounds():
    """Five states, two parameters, total degree 2 (a coupled block of 30, 35 variables):
    below the structured crossover, the active subspace does not end within SHORT_ROUNDS
    and dense cvxopt answers on the whole block, checked there; the dense LMI's multiplier
    and the package's (Y, W) bracket tr Y* within 1e-6."""
    A0, As, B = robot(5, 2, seed=0)
    model = robot_model(5, 2, seed=0)
    r = synthesize(model, 'pc', order=2, **FAST)
    assert r.ok and r.formulation == 'coupled' and r.n_variables < STRUCTURED_MIN_VARIABLES
    assert r.blocks.sizes == (5 * 6,) and r.blocks.sizes[0] <= SHORT_BLOCK
    assert r.solver == 'cvxopt' and r.verification.solver_log[-1].endswith(
        f'[cvxopt: optimal (on the full block: the active subspace did not end in '
        f'{SHORT_ROUNDS} rounds)]')

    # (the reference's own CVXOPT run fails at 1e-9 on this model, and ends at 1e-8)
    _assert_bracketed(r, A0, As, B, 1e-8)
    # The dense path checks the whole LMI at its answer, as the factored one does.
    problem = pose(model, Method.PC, order=2)
    sdp = theorem3_program(model, problem, scalings(model, Objective.TRACE_Y)[0],
                           Objective.TRACE_Y, 0.0).sdp
    assert not structured(sdp)
    out = solve_sdp(sdp, 'cvxopt')
    assert out.ok and out.info['max_eig_relative'] <= FEASIBILITY_TOL


def test_an_affine_total_degree_design_names_the_tensor_basis_and_that_holds():
    """The coupled choice of an affine model says that the tensor basis splits: it does,
    into the 2^p corners of the tensor Gauss nodes' box, with a smaller tr Y (a more
    conservative design, docs/numerics.md §11); a non-affine model's choice does not."""
    model = robot_model(5, 2, seed=0)
    r = synthesize(model, 'pc', order=2, **FAST)
    assert r.formulation == 'coupled' and r.blocks.choice.endswith(
        "coupled LMI; truncation 'tensor' would split it at the tensor Gauss nodes "
        '(faster, more conservative)')
    t = synthesize(model, 'pc', order=2, truncation='tensor', **FAST)
    assert t.ok and t.formulation == 'split' and t.blocks.count == 4
    nodes = np.sqrt(3 / 5)  # the 3-point Gauss-Legendre nodes are 0 and ±sqrt(3/5)
    assert np.allclose(np.abs(t.certified_region.bounds), nodes, rtol=1e-12)
    assert t.trace_y < r.trace_y
    curved = synthesize(coupled_model(True, 3), 'pc', order=2, **FAST)
    assert curved.formulation == 'coupled' and curved.blocks.choice.endswith(': coupled LMI')


def _corner_excess(model, r):
    """λ_max(A_clᵀP + PA_cl) / ||P|| at each corner of the support box, computed here."""
    corners = np.array(list(itertools.product(*[p.density.support
                                                 for p in model.parameters])))
    A, B = model.matrices(corners)
    Acl = A + B @ r.K
    M = Acl.transpose(0, 2, 1) @ r.P + r.P @ Acl
    return np.linalg.eigvalsh(M).max(axis=1) / np.linalg.norm(r.P, 2)


def test_a_coupled_affine_design_certifies_the_box_its_vertices_prove():
    """The certificate of an affine model is affine in Δ: where it holds at the 2^p
    vertices of the support, it holds on the whole box (mass 1, exact); checked here at
    the vertices and, as convexity says, at 2000 seeded points inside."""
    model = robot_model(5, 2, seed=0)
    r = synthesize(model, 'pc', order=2, **FAST)
    assert r.formulation == 'coupled' and r.certified_mass == 1.0
    region = r.certified_region
    assert (region.kind, region.mass_method, region.bounds) == (
        'box', 'exact', ((-1.0, 1.0), (-1.0, 1.0)))
    assert region.description == ('the whole support box: A_cl^T P + P A_cl + alpha P ⪯ 0 '
                                  'holds at its 4 vertices, and is affine in Δ')
    assert np.all(_corner_excess(model, r) <= 1e-9)
    inside = np.random.default_rng(3).uniform(-1, 1, size=(2000, 2))
    A, B = model.matrices(inside)
    Acl = A + B @ r.K
    assert np.linalg.eigvalsh(Acl.transpose(0, 2, 1) @ r.P + r.P @ Acl).max() <= 0


def test_where_a_vertex_fails_the_region_is_measured_on_a_sample():
    """A wider model (||A_i|| = 0.6): a vertex of the support violates the certificate, so
    the region is the seeded sample's, as for a non-affine model."""
    rng = np.random.default_rng(0)
    A0 = rng.normal(size=(4, 4)) / 2
    A0 -= (np.linalg.eigvals(A0).real.max() + 0.3) * np.eye(4)
    As = [0.6 * a / np.linalg.norm(a, 2) for a in rng.normal(size=(2, 4, 4))]
    model = UncertainModel.from_arrays([A0, *As], [rng.normal(size=(4, 1))], np.eye(4),
                                       np.eye(1), ['uniform(-1, 1)'] * 2)
    r = synthesize(model, 'pc', order=2, **FAST)
    assert r.ok and r.formulation == 'coupled'
    assert _corner_excess(model, r).max() > 1e-6
    assert r.certified_region.kind == 'sample' and r.certified_region.samples == 20000
    assert 0.9 < r.certified_mass < 1.0


def test_the_answer_holds_on_the_whole_lmi():
    """The full-block check at the returned point, on dense coefficients of every block."""
    model = robot_model(8, 2, seed=11)
    problem = pose(model, Method.PC, order=2)
    sdp = theorem3_program(model, problem, scalings(model, Objective.TRACE_Y)[0],
                           Objective.TRACE_Y, 0.0).sdp
    assert structured(sdp)
    out = solve_sdp(sdp, 'cvxopt')
    assert out.ok and out.info['max_eig_relative'] <= FEASIBILITY_TOL
    assert relative_excess([_dense(g, out.x) for g in sdp.groups]) <= FEASIBILITY_TOL
    # The blocks' duals: c + Σ tr(Z_j F_j) = 0 and complementary slackness.
    resid = sdp.c + sum(np.einsum('jab,jiab->i', Z, g.F) for Z, g in
                        zip(out.z, sdp.groups, strict=True))
    assert np.abs(resid).max() <= 1e-6 * np.abs(sdp.c).max()
    gap = sum(float(np.sum(Z * _dense(g, out.x))) for Z, g in zip(out.z, sdp.groups,
                                                                   strict=True))
    assert abs(gap) <= 1e-6 * abs(out.objective)


@pytest.mark.filterwarnings('ignore:Solution may be inaccurate')
def test_monte_carlo_design_of_8_states_is_certified_at_its_plants():
    """MC S = 200 (the hull vertices, blocks of 8, on the factors): bracketed by an
    independent cvxpy + Clarabel solve of the paper's Schur form at the same plants."""
    A0, As, B = robot(8, 2, seed=5)
    r = synthesize(robot_model(8, 2, seed=5), 'mc', samples=200, seed=1, **FAST)
    assert r.ok and r.solver == 'cvxopt' and r.blocks.count >= 8
    a = np.stack([A0 + sum(gk * Ak for gk, Ak in zip(g, As, strict=True)) for g in r.points])
    b = np.broadcast_to(B, (a.shape[0], *B.shape))
    Q, R = np.eye(8), np.eye(2)
    Y, W = cp.Variable((8, 8), symmetric=True), cp.Variable((2, 8))
    cons = []
    for aj in a:
        M = aj @ Y + B @ W
        blk = cp.bmat([[M + M.T, Y, W.T], [Y, -np.eye(8), np.zeros((8, 2))],
                       [W, np.zeros((2, 8)), -np.eye(2)]])
        cons.append(0.5 * (blk + blk.T) << 0)
    # The bracket below certifies, whatever the solver says of itself: Clarabel's status
    # is not read.
    cp.Problem(cp.Maximize(cp.trace(Y)), cons).solve(solver='CLARABEL')
    forms = [lambda Yv, Wv, aj=aj: inverse_schur_lmi(aj, B, Q, R, Yv, Wv) for aj in a]
    upper = dual_upper_bound(forms, [np.asarray(c.dual_value) for c in cons], 8, 2,
                             feasible_radius(a, b, Q, R))
    lower, shrink = feasible_lower_bound(a, b, Q, R, r.Y, r.W)
    assert shrink >= 1 - 1e-6
    assert lower <= upper and abs(r.trace_y - upper) <= 1e-6 * abs(upper)
    assert upper - lower <= 1e-6 * abs(upper), (lower, upper)


def test_held_design_of_6_states_is_certified_by_the_dense_discrete_lmi():
    """Zero-order hold at T = 0.1 s, one parameter, order 2: the held plant's coupled
    block of 36 on the factors (54 variables), bracketed by discrete_reference.py."""
    A0, As, B = robot(6, 1, seed=2)
    model = robot_model(6, 1, seed=2)
    r = synthesize(model, 'pc', order=2, sample_time=0.1, **FAST)
    assert r.ok and r.formulation == 'coupled' and r.solver == 'cvxopt'
    assert STRUCTURED_DETAIL in r.verification.solver_log[-1]
    Abar, Bbar = zoh_galerkin(A0, As[0], B, 0.1, 2, 24)
    Q, R = np.eye(6), np.eye(2)
    P0 = sla.solve_discrete_are(Abar[:6, :6], Bbar[:6, :2], Q, R)
    ref = dense_discrete_theorem3(Abar, Bbar, Q, R, 3, P0=P0)
    assert ref['status'] == 'optimal'
    # The package's (Y, W) in the reference's coordinates z = L⁻¹ x, v = R^½ u.
    zc = _z_coordinates(Abar, Bbar, Q, R, 3, P0)
    Yz = zc['Linv'] @ r.Y @ zc['Linv'].T
    Wz = np.linalg.inv(zc['Rih']) @ r.W @ zc['Linv'].T
    cert = certify_theorem3(Abar, Bbar, Q, R, 3, P0, Yz, Wz, ref['Z'])
    assert cert['lower'] <= cert['upper'] and cert['rel_width'] <= 1e-6, cert
    assert abs(r.trace_y - cert['upper']) <= 1e-6 * abs(cert['upper'])


def test_a_model_too_large_for_the_memory_budget_is_refused_by_its_size():
    with pytest.raises(SynthesisError, match=r'^the LMI \(one block of 3300 \(165 terms\), 750 '
                                             r'variables\) would need about 2\.3 GiB, beyond '
                                             r'the 2 GiB budget: lower the order or the '
                                             r'samples$'):
        synthesize(robot_model(20, 3), 'pc', order=8)


def test_a_spent_time_limit_stops_the_solve_and_the_chain():
    model = robot_model(8, 2, seed=11)
    problem = pose(model, Method.PC, order=2)
    sdp = theorem3_program(model, problem, scalings(model, Objective.TRACE_Y)[0],
                           Objective.TRACE_Y, 0.0).sdp
    out = solve_structured(sdp, time_limit=0.0)
    assert (out.status, out.x, out.detail) == (
        Status.INACCURATE, None, 'cvxopt (factored Schur complement): no time left')
    att = solve_chain(lambda sc: theorem3_program(model, problem, sc, Objective.TRACE_Y, 0.0),
                      scalings(model, Objective.TRACE_Y), time_limit=0.0)
    assert att.status is Status.INACCURATE and att.log == (
        'cvxopt (geometric scaling): not tried [the time limit of 0 s is spent]',)


def test_checks_beyond_the_time_budget_are_named(monkeypatch, f16):
    """With no time left after the design, every check is named as stopped, in the
    verification dict and on the command line's table."""
    class Spent(budget_mod.Budget):
        def __post_init__(self):
            self.limit_s = 0.0
    monkeypatch.setattr(synthesis_mod, 'Budget', Spent)
    r = synthesize(f16, 'pc', order=3)
    assert r.ok and r.K is not None
    skipped = r.verification.skipped
    assert set(skipped) == {'verification', 'worst_case_reference'}
    assert re.fullmatch(r'the verification stopped after 0 of 2001: the checks after a design '
                        r'may take as long as the design \(\S+ s, at least 5 s\), and 0 s '
                        r'were spent', skipped['verification'])
    assert skipped['worst_case_reference'] == 'no time was left of the time budget of the checks'
    assert r.verification.worst_case_reference == f'skipped: {skipped["worst_case_reference"]}'
    assert r.verification.max_real_eig is None and r.worst_case_gap is None
    from pc_robust_ros.cli.design import print_result
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        print_result(r, f16, 'f16')
    lines = [ln for ln in out.getvalue().splitlines() if ln.startswith('  skipped')]
    assert lines == [f'  skipped       verification: {skipped["verification"]}',
                     '  skipped       worst case reference: no time was left of the time budget '
                     'of the checks']


def test_the_scenario_support_count_shares_the_budget(monkeypatch, f16):
    """An MC design's support count re-solves the design once per active vertex; with no
    time left it stops before the first and the report says so, a-priori bound kept."""
    class Spent(budget_mod.Budget):
        def __post_init__(self):
            self.limit_s = 0.0
    monkeypatch.setattr(synthesis_mod, 'Budget', Spent)
    r = synthesize(f16, 'mc', samples=50, verify=False, worst_case_reference=False)
    assert r.ok and r.K is not None
    why = r.verification.skipped['scenario_support']
    assert re.fullmatch(r'the scenario support count \(0 re-solves done\) stopped: the checks '
                        r'after a design may take as long as the design \(\S+ s, at least 5 '
                        r's\), and 0 s were spent', why)
    assert r.scenario.support_constraints is None
    assert r.scenario.a_posteriori == f'not computed: stopped: {why}'
    assert r.scenario.a_priori_epsilon > 0


def test_the_expected_cost_alone_is_left_out_when_time_runs_out(f16):
    """verify_gain keeps the stability check and names the expected cost it stopped."""
    class AfterStability(budget_mod.Budget):
        def check(self, part, done=0, total=0):
            if part == 'the expected cost':
                self.limit_s = -1.0
            super().check(part, done, total)
    r = synthesize(f16, 'pc', order=3, **FAST)
    v = verify_gain(f16, r.K, budget=AfterStability(0.0))
    assert v['robustly_stable'] and v['expected_cost'] is None
    assert v['skipped']['expected_cost'].startswith('the expected cost stopped after 0 of 64: ')
    assert v['expected_cost_method'] == f'skipped: {v["skipped"]["expected_cost"]}'


@pytest.mark.slow  # over 5 s
def test_theorem1_on_the_factors_agrees_with_the_dense_lmi_through_cvxpy():
    """Theorem 1 (a bisection with the equality tr P = n) of a 9-state gain on the factors
    (46 variables), against the same bisection posed densely in cvxpy (CVXOPT); the
    certificate P proves its rate on the Galerkin closed loop."""
    from pc_robust_ros.core import ems_decay_rate
    from pc_robust_ros.core.galerkin import galerkin_closed_loop
    from pc_robust_ros.core.verify import decay_rates
    model = robot_model(9, 2, seed=4)
    K = synthesize(model, 'pc', order=1, **FAST).K
    a = ems_decay_rate(model, K, order=1)
    assert a.ok and a.solver == 'cvxopt' and a.n_variables >= STRUCTURED_MIN_VARIABLES
    dense = ems_decay_rate(model, K, order=1, solver='cvxpy:CVXOPT')
    assert dense.ok and a.alpha == pytest.approx(dense.alpha, rel=1e-6)
    gal = pose(model, Method.PC, order=1).gal
    certified = decay_rates(np.kron(np.eye(gal.terms), a.P), galerkin_closed_loop(gal, K)[None])
    assert certified[0] >= a.alpha * (1 - 1e-6)
