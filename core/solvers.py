"""The solver backends of :class:`~pc_robust_ros.core.sdp.SDP` programs.

Clarabel (the default) and cvxopt (an independent interior-point solver, the
stated fallback) read the same program. A backend never raises for a solver
failure: the :class:`~pc_robust_ros.core.sdp.SolveOutcome` says what happened,
and only ``Status.OPTIMAL`` (Clarabel ``Solved``, cvxopt ``optimal``) counts.
"""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.sparse as sp

from .names import Status
from .sdp import SDP, SolveOutcome

__all__ = ['SOLVERS', 'solve_sdp', 'CHORDAL_MIN_SIZE']

#: The backends, by name.
SOLVERS = ('clarabel', 'cvxopt')
#: Blocks larger than this make Clarabel decompose the PSD cones (chordal sparsity).
CHORDAL_MIN_SIZE = 24


_CLARABEL_STATUS = {
    'Solved': Status.OPTIMAL,
    'PrimalInfeasible': Status.INFEASIBLE,
    'DualInfeasible': Status.UNBOUNDED,
    'AlmostSolved': Status.INACCURATE,
    'AlmostPrimalInfeasible': Status.INACCURATE,
    'AlmostDualInfeasible': Status.INACCURATE,
    'MaxIterations': Status.INACCURATE,
    'MaxTime': Status.INACCURATE,
    'NumericalError': Status.FAILED,
    'InsufficientProgress': Status.FAILED,
}


def _solve_clarabel(sdp: SDP, time_limit: float) -> SolveOutcome:
    import clarabel

    A, b = sdp.conic_data()
    cones = []
    if sdp.E is not None:
        cones.append(clarabel.ZeroConeT(int(np.atleast_2d(sdp.E).shape[0])))
    for g in sdp.groups:
        cones.extend(clarabel.PSDTriangleConeT(g.size) for _ in range(g.count))
    # Balance the objective against the (unit-scaled) constraints: the duals then
    # have the magnitude of the slacks, which Clarabel's equilibration alone does
    # not achieve when the objective weights span many decades.
    cscale = float(np.abs(sdp.c).max()) or 1.0
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.time_limit = time_limit
    # Chordal decomposition splits the large, sparse coupled and dense Galerkin
    # blocks into cliques: orders of magnitude faster there. On the small blocks of
    # the split forms it gains nothing and costs accuracy (1e-7 instead of 1e-8 in
    # tr Y, measured on the F-16), so it is used for large blocks only.
    settings.chordal_decomposition_enable = max(g.size for g in sdp.groups) > CHORDAL_MIN_SIZE
    P = sp.csc_matrix((sdp.nvar, sdp.nvar))
    t0 = time.perf_counter()
    try:
        solver = clarabel.DefaultSolver(P, sdp.c / cscale, A, b, cones, settings)
        sol = solver.solve()
    except BaseException as exc:  # noqa: BLE001 - a solver panic is a failed solve
        if isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise
        return SolveOutcome(Status.FAILED, None, 'clarabel', f'clarabel raised {exc}', 0,
                            time.perf_counter() - t0)
    elapsed = time.perf_counter() - t0
    raw = str(sol.status)
    status = _CLARABEL_STATUS.get(raw, Status.FAILED)
    # The last iterate is kept even when the solve failed: it can seed better
    # coordinates for another attempt. The status decides whether it is an answer.
    x = np.array(sol.x, dtype=float)
    if status in (Status.INFEASIBLE, Status.UNBOUNDED) or not np.all(np.isfinite(x)):
        x = None
    return SolveOutcome(status, x, 'clarabel', f'clarabel: {raw}', int(sol.iterations),
                        float(getattr(sol, 'solve_time', elapsed)) or elapsed,
                        objective=float(sol.obj_val) * cscale)


def _solve_cvxopt(sdp: SDP, time_limit: float) -> SolveOutcome:
    import cvxopt
    from cvxopt import solvers

    cscale = float(np.abs(sdp.c).max()) or 1.0
    Gs, hs = [], []
    for g in sdp.groups:
        k = g.size
        for j in range(g.count):
            # cvxopt: sum_i x_i G_i + S = h, S ⪰ 0  <=>  F0 + sum x_i F_i ⪯ 0 with G = F, h = -F0.
            G = g.F[j].transpose(0, 2, 1).reshape(sdp.nvar, k * k).T  # column-major vec
            Gs.append(cvxopt.matrix(np.ascontiguousarray(G)))
            hs.append(cvxopt.matrix(np.ascontiguousarray(-g.F0[j])))
    kwargs = {}
    if sdp.E is not None:
        kwargs = {'A': cvxopt.matrix(np.atleast_2d(sdp.E)),
                  'b': cvxopt.matrix(np.atleast_1d(sdp.e))}
    # The same tolerances as Clarabel's 'Solved': gap (absolute and relative) and
    # feasibility at 1e-8.
    opts = {'show_progress': False, 'abstol': 1e-8, 'reltol': 1e-8, 'feastol': 1e-8,
            'maxiters': 200}
    t0 = time.perf_counter()
    try:
        r = solvers.sdp(cvxopt.matrix(sdp.c / cscale), Gs=Gs, hs=hs, options=opts, **kwargs)
    except (ValueError, ArithmeticError) as exc:
        return SolveOutcome(Status.FAILED, None, 'cvxopt', f'cvxopt raised {exc}', 0,
                            time.perf_counter() - t0)
    elapsed = time.perf_counter() - t0
    raw = r['status']
    status = {'optimal': Status.OPTIMAL, 'primal infeasible': Status.INFEASIBLE,
              'dual infeasible': Status.UNBOUNDED}.get(raw, Status.INACCURATE)
    x = np.array(r['x'], dtype=float).ravel() if r.get('x') is not None else None
    if status in (Status.INFEASIBLE, Status.UNBOUNDED) or (
            x is not None and not np.all(np.isfinite(x))):
        x = None
    obj = float(r.get('primal objective') or math.nan) * cscale
    return SolveOutcome(status, x, 'cvxopt', f'cvxopt: {raw}', int(r.get('iterations', 0)),
                        elapsed, objective=obj,
                        info={'relative_gap': float(r.get('relative gap') or math.nan)})


def solve_sdp(sdp: SDP, solver: str = 'clarabel', time_limit: float = 600.0) -> SolveOutcome:
    """Solve an SDP with one backend.

    Parameters
    ----------
    sdp
        The program.
    solver
        ``'clarabel'`` or ``'cvxopt'``.
    time_limit
        Seconds before the solver stops (Clarabel only).

    Returns
    -------
    SolveOutcome
        Never raises for a solver failure; the status says what happened.
    """
    backend = _BACKENDS.get(solver)
    if backend is None:
        raise ValueError(f'solver must be one of {", ".join(SOLVERS)}, got {solver!r}')
    return backend(sdp, time_limit)


_BACKENDS = {'clarabel': _solve_clarabel, 'cvxopt': _solve_cvxopt}
