"""Coupled and non-affine designs: against an independent dense formulation, memory-bounded
paths against the direct ones, the non-affine certificate, the solver gateway."""

import importlib
import json
import math

import numpy as np
import pytest
from certify import dual_upper_bound, feasible_lower_bound, feasible_radius
from dense_reference import coupled_matrices, theorem3_dense
from models import coupled_model

from pc_robust_ros.core import synthesize
from pc_robust_ros.core.errors import DesignError
from pc_robust_ros.core.names import Method, Objective, Status, Truncation
from pc_robust_ros.core.problem import pose
from pc_robust_ros.core.scaling import scalings
from pc_robust_ros.core.solvers import cvxpy_solvers, solve_sdp
from pc_robust_ros.core.subspace import solve_on_subspace
from pc_robust_ros.core.theorems import theorem3_program

# The modules (core's namespace exports functions of the same names).
galerkin_mod = importlib.import_module('pc_robust_ros.core.galerkin')
pc_mod = importlib.import_module('pc_robust_ros.core.pc')
region_mod = importlib.import_module('pc_robust_ros.core.region')
verify_mod = importlib.import_module('pc_robust_ros.core.verify')

FAST = dict(worst_case_reference=False, verify=False)


@pytest.mark.parametrize('nonaffine', [False, True], ids=['affine', 'nonaffine'])
@pytest.mark.parametrize('order', [1, 2])
def test_trace_y_matches_an_independent_dense_formulation(nonaffine, order):
    """Certified, trusting no solver status (test/certify.py): the reference's multiplier
    bounds tr Y* from above, the package's (Y, W), verified feasible in the reference's
    own LMI, from below; the bracket is narrower than 1e-6."""
    A, B = coupled_matrices(nonaffine, 3)
    Q, R = np.eye(4), np.eye(1)
    ref = theorem3_dense(A, B, Q, R, 3, order, points=order + (40 if nonaffine else 2),
                         abstol=1e-8, reltol=1e-8, feastol=1e-8)
    r = synthesize(coupled_model(nonaffine, 3), 'pc', order=order, **FAST)
    # Clarabel on an active subspace, or cvxopt on the full block when the subspace
    # does not end within SHORT_ROUNDS (core/solvers.py): the value is what is tested.
    assert r.ok and r.formulation == 'coupled' and r.solver in ('clarabel', 'cvxopt')
    a, b, N = ref['Abar'][None], ref['Bbar'][None], ref['terms']
    upper = dual_upper_bound([ref['form']], [ref['Z']], 4, 1, feasible_radius(a, b, Q, R, N))
    lower, shrink = feasible_lower_bound(a, b, Q, R, r.Y, r.W, N)
    assert shrink >= 1 - 1e-6  # feasible in the reference's coordinates to 1e-6 too
    # The optimum lies in [lower, upper]; the package's own point may exceed it by its
    # solver's feasibility tolerance, so its value is held to the bracket's tolerance.
    assert lower <= upper and abs(r.trace_y - upper) <= 1e-6 * abs(upper)
    assert upper - lower <= 1e-6 * abs(upper), (lower, upper, ref['status'])
    assert np.allclose(r.K, ref['K'], rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize('nonaffine', [False, True], ids=['affine', 'nonaffine'])
def test_the_active_subspace_answer_is_the_full_programs(nonaffine):
    """The subspace method at degree 3 (a block of 80) against cvxopt on the full block."""
    m = coupled_model(nonaffine, 3)
    problem = pose(m, Method.PC, order=3, truncation=Truncation.TOTAL)
    sc = scalings(m, Objective.TRACE_Y)[0]
    sdp = theorem3_program(m, problem, sc, Objective.TRACE_Y, 0.0).sdp
    index = [g.label for g in sdp.groups].index('galerkin')
    sub = solve_on_subspace(sdp, [lambda p: solve_sdp(p, 'clarabel')], index)
    full = solve_sdp(sdp, 'cvxopt')
    assert sub is not None and sub.status is Status.OPTIMAL and sub.solver == 'clarabel'
    assert full.status is Status.OPTIMAL
    assert sub.info['subspace'] < sdp.groups[index].size
    assert sub.info['max_eig_relative'] <= 1e-9
    assert sdp.max_eig(sub.x) <= 1e-8
    assert sub.objective == pytest.approx(full.objective, rel=1e-6)


def test_galerkin_per_term_rule_matches_the_full_tensor_rule():
    m = coupled_model(True, 4)
    for truncation in ('total', 'tensor'):
        pc = pc_mod.generate_expansion(2, m.densities, truncation)
        gal = galerkin_mod.galerkin(m, pc)
        nodes, w = pc.quadrature([42, 4, 4, 4])
        for T, term in zip(gal.T, m.structure.terms, strict=True):
            G = pc.galerkin(term.evaluate(nodes, m.names), nodes, w)
            assert np.abs(G - T).max() < 1e-13


@pytest.mark.slow  # over 5 s
def test_chunked_paths_give_the_same_values(monkeypatch):
    """Hull tests, verification, the sampled certificate and projection with tiny chunks."""
    m = coupled_model(True, 3)
    affine = coupled_model(False, 3)
    r = synthesize(m, 'pc', order=2, **FAST)

    def figures():
        mc = synthesize(affine, 'mc', samples=300, **FAST)  # a hull region, 200000 tests
        cert = verify_mod.sampled_certificate(m, r.P, r.K, 0.0)
        gal = galerkin_mod.galerkin(m, pc_mod.generate_expansion(2, m.densities, 'total'))
        return (mc.certified_region, mc.certified_mass, verify_mod.verify_gain(m, r.K),
                cert, gal.T)

    direct = figures()
    monkeypatch.setattr(region_mod, 'HULL_TEST_ENTRIES', 1000)
    monkeypatch.setattr(verify_mod, 'CHUNK_ENTRIES', 300)
    monkeypatch.setattr(pc_mod, 'PROJECTION_CHUNK', 7)
    chunked = figures()
    assert direct[0].kind == 'hull' and 0 < direct[1] < 1
    assert chunked[:4] == direct[:4]
    for T, T2 in zip(direct[4], chunked[4], strict=True):
        assert np.abs(T - T2).max() < 1e-14


def test_hull_test_against_the_direct_product():
    rng = np.random.default_rng(5)
    pts, test = rng.normal(size=(300, 3)), rng.normal(size=(5000, 3))
    from scipy.spatial import ConvexHull
    h = ConvexHull(pts)
    direct = np.all(test @ h.equations[:, :-1].T + h.equations[:, -1] <= 1e-9 * 4, axis=1)
    assert np.array_equal(region_mod._inside_hull(test, pts), direct)


def test_non_affine_certified_mass_is_measured_on_a_seeded_sample():
    m = coupled_model(True, 3)
    r = synthesize(m, 'pc', order=2, worst_case_reference=False)
    cr = r.certified_region
    assert cr.kind == 'sample' and cr.samples == verify_mod.CERTIFICATE_SAMPLES
    # Independently: the same seeded draws, the decay inequality at each plant.
    rng = np.random.default_rng(verify_mod.CERTIFICATE_SEED)
    delta = np.column_stack([rng.uniform(-1, 1, cr.samples) for _ in range(3)])
    A, B = coupled_matrices(True, 3)
    holds = stable = 0
    for x in delta:
        Acl = A(x) + B @ r.K
        M = Acl.T @ r.P + r.P @ Acl
        holds += np.linalg.eigvals(np.linalg.solve(r.P, M)).real.max() <= 1e-9
        stable += np.linalg.eigvals(Acl).real.max() < 0
    assert r.certified_mass == holds / cr.samples
    assert cr.robustly_stable_fraction == stable / cr.samples
    if holds == cr.samples:
        # Clopper-Pearson with every trial a success: (1 - confidence)^(1/n).
        assert cr.mass_lower_bound == pytest.approx(
            (1 - cr.confidence) ** (1 / cr.samples), rel=1e-9)


def test_clopper_pearson_against_the_binomial_tail():
    from scipy.stats import binom
    lo = verify_mod.clopper_pearson_lower(950, 1000, 0.99)
    # At the bound, seeing 950 or more successes has probability 1 - confidence.
    assert binom.sf(949, 1000, lo) == pytest.approx(0.01, rel=1e-6)
    assert verify_mod.clopper_pearson_lower(0, 1000, 0.99) == 0.0


def test_the_worst_case_reference_can_be_skipped(f16):
    assert synthesize(f16, 'pc', order=2).worst_case_gap is not None
    assert synthesize(f16, 'pc', order=2, worst_case_reference=False).worst_case_gap is None


@pytest.mark.parametrize('name', cvxpy_solvers())
def test_every_installed_gateway_solver_agrees_with_the_default(f16, name):
    if name == 'MOSEK':
        pytest.importorskip('mosek')
    coupled = coupled_model(True, 3)
    for model, order in ((f16, 5), (coupled, 2)):
        default = synthesize(model, 'pc', order=order, **FAST)
        via = synthesize(model, 'pc', order=order, solver=f'cvxpy:{name}', **FAST)
        assert via.ok and via.solver == f'cvxpy:{name}', via.reason
        assert via.trace_y == pytest.approx(default.trace_y, rel=1e-6)


def test_a_gateway_solver_that_is_not_installed_is_named():
    with pytest.raises(DesignError, match=r"solver 'cvxpy:NOSUCH': cvxpy has no SDP solver "
                                          r"'NOSUCH' installed here; installed: "):
        synthesize(coupled_model(True, 3), 'pc', order=1, solver='cvxpy:NOSUCH')
    with pytest.raises(DesignError, match=r'solver must be auto, clarabel, cvxopt or '
                                          r"cvxpy:NAME, got 'gurobi'"):
        synthesize(coupled_model(True, 3), 'pc', order=1, solver='gurobi')


def test_many_non_affine_parameters_stay_within_memory():
    """Five parameters with a non-polynomial term in each: the rule per term is 1-D."""
    A = [['0', '1', '0', '0'], ['-exp(0.3*d1)', '-0.2', '0.1*cos(d4)', '0'],
         ['0', '0', '0', '1'], ['0.1*exp(0.1*d5)', '0', '-(1 + 0.2*d3)**2', '-0.3 + 0.1*d2']]
    from models import flat_model
    m = flat_model(A, [[0.0], [1.0], [0.0], [0.5]], np.eye(4), [[1.0]],
                   names=tuple(f'd{i}' for i in range(1, 6)), densities=['uniform(-1, 1)'] * 5)
    import resource
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    r = synthesize(m, 'pc', order=2)
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert r.ok and r.certified_region.kind == 'sample'
    assert grown_mb < 500
    assert math.isfinite(r.verification.expected_cost)


def test_model_json_with_an_unbounded_parameter(tmp_path):
    import subprocess
    import sys
    from pathlib import Path
    src = (Path(__file__).resolve().parents[1] / 'config' / 'f16.yaml').read_text()
    f = tmp_path / 'normal.yaml'
    f.write_text(src.replace("'uniform(-1, 1)'", "'normal(0, 0.3)'"))
    r = subprocess.run([str(Path(sys.prefix) / 'bin' / 'pc-robust'), 'model', '--params',
                        str(f), '--json'], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out['parameters'][0]['support'] == [None, None]


def test_what_does_not_fit_the_budget_is_said_and_the_design_returns(monkeypatch):
    """An 8-parameter MC design: its 8-D hull is beyond the budget, the gain is not."""
    from models import flat_model
    # The checks' time budget (at least REST_MIN_S) ran out under a load of 8 and skipped
    # the reference; this test is about the hull's memory budget, not that one.
    monkeypatch.setattr('pc_robust_ros.core.budget.REST_MIN_S', 600.0)
    A = [['0', '1', '0', '0'],
         ['-(1 + 0.3*d1)', '-0.2 - 0.05*d2', '0.1*(1 + 0.3*d4)', '0.05*d5'],
         ['0', '0', '0', '1'],
         ['0.1*(1 + 0.2*d6)', '0.05*d7', '-(1 + 0.2*d3)', '-0.3 + 0.05*d8']]
    m = flat_model(A, [[0.0], [1.0], [0.0], [0.5]], np.eye(4), [[1.0]],
                   names=tuple(f'd{i}' for i in range(1, 9)), densities=['uniform(-1, 1)'] * 8)
    r = synthesize(m, 'mc', samples=400, verify=False)  # > HULL_POINTS[8]
    assert r.ok and r.blocks.hull_vertices == 400
    assert r.blocks.reduction == ('hull of 400 points in 8 dimensions not computed: its '
                                     'facets would exceed the memory and time budget; all '
                                     'points kept')
    assert r.certified_mass is None
    assert r.certified_region.mass_method == ('not computed: the hull of 400 points in 8 '
                                                 'dimensions is beyond the memory and time '
                                                 'budget')
    assert r.worst_case_gap is not None and r.verification.worst_case_reference == 'computed'


def test_a_basis_or_lmi_beyond_the_budget_is_refused_by_size():
    from pc_robust_ros.core import SynthesisError
    m = coupled_model(True, 5)
    with pytest.raises(SynthesisError, match=r'^a total basis of order 14 in 5 parameters has '
                                             r'11628 terms; its Galerkin matrices would need '
                                             r'about 6.0 GiB, beyond the 2 GiB budget: lower '
                                             r'the order$'):
        synthesize(m, 'pc', order=14)
    with pytest.raises(SynthesisError, match=r'^the LMI \(one block of 1848 \(462 terms\), 34 '
                                             r'variables\) would need about 2.6 GiB'):
        synthesize(m, 'pc', order=6)


def test_a_skipped_or_impossible_reference_says_why():
    r = synthesize(coupled_model(False, 3), 'pc', order=1, worst_case_reference=False)
    assert r.verification.worst_case_reference == 'skipped (worst_case_reference is false)'
    normal = coupled_model(False, 3)
    p = dict(normal.source)
    p['model.uncertainty.densities'] = ['normal(0, 0.3)'] * 3
    from pc_robust_ros.params import model_from_parameters
    r = synthesize(model_from_parameters(p), 'pc', order=1)
    assert r.worst_case_gap is None and r.verification.worst_case_reference is None
