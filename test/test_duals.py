"""The dual multipliers that the backends return with an optimal solve.

Checked against the KKT conditions of the program as posed, with no solver in the
check: stationarity ``c_i + Σ_j tr(Z_j F_ji) = 0``, ``Z_j ⪰ 0`` and complementary
slackness ``tr(Z_j F_j(x)) = 0``; and the envelope theorem against a finite
difference of two solves.
"""

import numpy as np
import pytest

from pc_robust_ros.core.names import Method, Objective
from pc_robust_ros.core.problem import pose
from pc_robust_ros.core.scaling import scalings
from pc_robust_ros.core.solvers import solve_sdp
from pc_robust_ros.core.theorems import theorem3_program


def _program(model, objective, problem=None):
    problem = problem or pose(model, Method.WORST_CASE)
    sc = scalings(model, objective, 0.0)[0]
    return theorem3_program(model, problem, sc, objective, 0.0)


@pytest.mark.parametrize('solver', ['clarabel', 'cvxopt'])
@pytest.mark.parametrize('objective', [Objective.TRACE_Y, Objective.TRACE_P])
def test_duals_satisfy_the_kkt_conditions(f16, solver, objective):
    sdp = _program(f16, objective).sdp
    out = solve_sdp(sdp, solver)
    assert out.status == 'optimal' and out.z is not None
    assert [Z.shape for Z in out.z] == [(g.count, g.size, g.size) for g in sdp.groups]
    residual = sdp.c.copy()
    for g, Z in zip(sdp.groups, out.z, strict=True):
        residual += np.einsum('jvab,jba->v', g.F, Z)
        assert np.linalg.eigvalsh(Z).min() >= -1e-8 * np.abs(Z).max()
        slack = np.einsum('jab,jba->j', Z, g.value(out.x))
        assert np.abs(slack).max() <= 1e-6 * np.abs(sdp.c).sum()
    assert np.abs(residual).max() <= 1e-7 * np.abs(sdp.c).max()


def _interval_program(model, lo, hi):
    from dataclasses import replace

    from pc_robust_ros.core.region import PointSet

    problem = pose(model, Method.WORST_CASE)
    delta = np.array([[lo], [hi]])
    pts = PointSet(model.structure.coefficients(delta, model.names), delta, 'vertices')
    return _program(model, Objective.TRACE_Y, replace(problem, points=pts, all_points=pts))


def test_duals_give_the_derivative_of_the_optimum(f16):
    """Envelope theorem: moving the upper vertex moves c^T x* by tr(Z_u ∂F_u/∂u)."""
    lo, hi, h = -0.9, 0.8, 1e-3
    prog = _interval_program(f16, lo, hi)
    out = solve_sdp(prog.sdp, 'clarabel')
    # The block is affine in the vertex: its derivative is the difference at hi + 1.
    dF = _interval_program(f16, lo, hi + 1.0).sdp.groups[0].value(out.x)[1] - \
        prog.sdp.groups[0].value(out.x)[1]
    predicted = float(np.trace(out.z[0][1] @ dF))
    up = solve_sdp(_interval_program(f16, lo, hi + h).sdp, 'clarabel').objective
    down = solve_sdp(_interval_program(f16, lo, hi - h).sdp, 'clarabel').objective
    assert predicted > 0  # a larger interval costs: -tr Y grows
    assert predicted == pytest.approx((up - down) / (2 * h), rel=1e-3)
