"""The solver backends of :class:`~pc_robust_ros.core.sdp.SDP` programs.

Clarabel (the default) and cvxopt (an independent interior-point solver, the
stated fallback) read the same program; ``cvxpy:NAME`` poses it in cvxpy for
any SDP solver that cvxpy has installed (SCS, MOSEK for a licensed user, ...).
From ``STRUCTURED_MIN_VARIABLES`` decision variables cvxopt solves on the blocks'
factors (:mod:`~pc_robust_ros.core.conelp`) and ``auto`` starts with it.
A backend never raises for a solver failure: the
:class:`~pc_robust_ros.core.sdp.SolveOutcome` says what happened, and only
``Status.OPTIMAL`` (Clarabel ``Solved``, cvxopt ``optimal``) counts.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any

import numpy as np
import scipy.sparse as sp

from .conelp import checked_on_whole_lmi, cvxopt_status, solve_structured
from .errors import DesignError
from .names import Status
from .sdp import LMI_BYTES, SDP, SolveOutcome, smat
from .subspace import (
    ROUNDS,
    large_group,
    many_blocks,
    solve_on_points,
    solve_on_subspace,
)

__all__ = ['SOLVERS', 'CVXPY_PREFIX', 'solve_sdp', 'check_solver', 'cvxpy_solvers',
           'CHORDAL_MIN_SIZE', 'CVXPY_OPTIONS', 'STRUCTURED_MIN_VARIABLES', 'SHORT_BLOCK',
           'SHORT_ROUNDS', 'structured']

#: The backends, by name.
SOLVERS = ('clarabel', 'cvxopt')
#: ``cvxpy:NAME`` poses the program in cvxpy and solves it with cvxpy's solver NAME.
CVXPY_PREFIX = 'cvxpy:'
#: Blocks larger than this make Clarabel decompose the PSD cones (chordal sparsity).
CHORDAL_MIN_SIZE = 24
#: Programs with at least this many decision variables are solved by cvxopt with the
#: factored Schur complement (:mod:`~pc_robust_ros.core.conelp`) where the solver is
#: auto or cvxopt. Measured crossover (``docs/numerics.md`` §11): at 54 variables (6
#: states) it was faster than Clarabel on every coupled and split program of the
#: benchmark family, at 35 (5 states) faster on the coupled ones but 2-4x slower on
#: the split ones; the F-16 programs (40) stay with Clarabel, which solves the held
#: F-16 in one active-subspace round.
STRUCTURED_MIN_VARIABLES = 41
#: Blocks of at most SHORT_BLOCK rows (in programs below that crossover) get
#: SHORT_ROUNDS active-subspace rounds in the chain, then dense cvxopt on the whole
#: block. Measured (auto before, subspace rounds against dense cvxopt whole; design
#: seconds): blocks of 30-60 (n = 5, p = 2, orders 2-3 and held; the 4-state,
#: 3-parameter model at order 2) 0.22-0.48 s against 0.13-0.31 s, where the rounds
#: built subspaces of 16-21 directions in 17-26 rounds; blocks of 80-224 (that model at
#: orders 3-4 and 5 parameters; n = 5, p = 3, order 3) 0.16-0.47 s against 0.32-1.7 s.
#: The held F-16 (blocks 60 and 110) ends in 1-2 rounds, unaffected.
SHORT_BLOCK = 64
SHORT_ROUNDS = 3


def structured(sdp: SDP) -> bool:
    """Return True when ``sdp`` is solved with the factored Schur complement (auto, cvxopt)."""
    return sdp.nvar >= STRUCTURED_MIN_VARIABLES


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


def _solve_clarabel(sdp: SDP, time_limit: float, relaxation: bool = False) -> SolveOutcome:
    import clarabel

    if time_limit <= 0:
        return SolveOutcome(Status.INACCURATE, None, 'clarabel', 'clarabel: no time left', 0, 0.0)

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
    settings.chordal_decomposition_enable = (
        not relaxation and max(g.size for g in sdp.groups) > CHORDAL_MIN_SIZE)
    if relaxation:
        # The relaxations of the active-subspace method have small dense cones. Clarabel's
        # dynamic regularisation of the KKT pivots leaves their F-16 instances at
        # AlmostSolved (11 of 11 from one degree-3 run); without it, and with steps of at
        # most 0.95 of the way to the boundary, all 11 end Solved (docs/numerics.md §8).
        settings.dynamic_regularization_enable = False
        settings.max_step_fraction = 0.95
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
                        objective=float(sol.obj_val) * cscale,
                        z=_clarabel_duals(sdp, sol.z, cscale) if x is not None else None)


def _clarabel_duals(sdp: SDP, z: Any, cscale: float) -> tuple[np.ndarray, ...] | None:
    """Return the blocks' dual matrices from Clarabel's z (svec per cone, after the equalities)."""
    z = np.asarray(z, dtype=float)
    off = 0 if sdp.E is None else int(np.atleast_2d(sdp.E).shape[0])
    out = []
    for g in sdp.groups:
        t = g.size * (g.size + 1) // 2
        out.append(cscale * smat(z[off:off + g.count * t].reshape(g.count, t), g.size))
        off += g.count * t
    return tuple(out) if off == z.size and np.all(np.isfinite(z)) else None


def _solve_cvxopt(sdp: SDP, time_limit: float) -> SolveOutcome:
    if structured(sdp):
        return solve_structured(sdp, time_limit)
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
    status, x = cvxopt_status(r)
    obj = float(r.get('primal objective') or math.nan) * cscale
    info = {'relative_gap': float(r.get('relative gap') or math.nan)}
    status, detail = checked_on_whole_lmi(status, x, sdp.groups, info, f'cvxopt: {raw}')
    return SolveOutcome(status, x, 'cvxopt', detail, int(r.get('iterations', 0)),
                        elapsed, objective=obj, info=info,
                        z=_cvxopt_duals(sdp, r.get('zs'), cscale) if x is not None else None)


def _cvxopt_duals(sdp: SDP, zs: Any, cscale: float) -> tuple[np.ndarray, ...] | None:
    """Return the blocks' dual matrices from cvxopt's zs (one matrix per block, in order)."""
    if zs is None or len(zs) != sum(g.count for g in sdp.groups):
        return None
    out, i = [], 0
    for g in sdp.groups:
        # cvxopt keeps the lower triangle of each 's' component.
        Z = np.stack([np.tril(np.array(zs[i + j], dtype=float)) for j in range(g.count)])
        out.append(cscale * (Z + np.tril(Z, -1).transpose(0, 2, 1)))
        i += g.count
    return tuple(out)


def solve_sdp(sdp: SDP, solver: str = 'clarabel', time_limit: float = 600.0,
              polish: bool = False) -> SolveOutcome:
    """Solve an SDP with one backend.

    Parameters
    ----------
    sdp
        The program.
    solver
        ``'clarabel'``, ``'cvxopt'`` (on the factors from ``STRUCTURED_MIN_VARIABLES``
        variables) or ``'cvxpy:NAME'`` (the program posed in cvxpy and solved by its
        solver NAME; only cvxpy's ``optimal`` counts).
    time_limit
        Seconds before the solver stops (Clarabel, and cvxopt on the factors, which
        checks at each factorization; the active-subset and subspace rounds share it).
    polish
        With Clarabel, let cvxopt answer a relaxation of the active-subspace
        method that Clarabel solves only inaccurately (:mod:`~pc_robust_ros.core.subspace`),
        and go first on the relaxations of an active subset of many point blocks.

    Returns
    -------
    SolveOutcome
        Never raises for a solver failure; the status says what happened.
    """
    dense = solver.startswith(CVXPY_PREFIX) or solver == 'clarabel' or (
        solver == 'cvxopt' and not structured(sdp))
    if dense and sdp.dense_bytes() > LMI_BYTES:
        return SolveOutcome(Status.FAILED, None, solver, (
            f'{solver} not tried: its dense coefficients would need about '
            f'{sdp.dense_bytes() / 2**30:.1f} GiB, beyond the {LMI_BYTES / 2**30:.0f} GiB '
            'budget (solver auto or cvxopt solves it on its factors)'), 0, 0.0)
    if solver.startswith(CVXPY_PREFIX):
        return _solve_cvxpy(sdp, solver[len(CVXPY_PREFIX):], time_limit)
    deadline = time.perf_counter() + time_limit

    def left() -> float:
        return deadline - time.perf_counter()

    backend = _BACKENDS.get(solver)
    if backend is None:
        raise DesignError(f'solver must be one of {", ".join(SOLVERS)} or cvxpy:NAME, '
                         f'got {solver!r}')
    if solver == 'cvxopt' and structured(sdp) and many_blocks(sdp) is not None:
        # Many point blocks: cvxopt loops over its cones in Python, so impose an active
        # subset of them as Clarabel does (every block is checked at the answer).
        out = solve_on_points(sdp, [lambda p: solve_structured(p, left())], many_blocks(sdp))
        if out is not None:
            # The duals are those of the subset's program, not of every block.
            return replace(out, z=None)
        full = backend(sdp, left())
        return replace(full, detail=f'{full.detail} (the active-subset rounds did not end)')
    if solver == 'clarabel' and large_group(sdp) is None and many_blocks(sdp) is not None:
        # Many point blocks: on an active subset first, all of them when that does not end.
        # Nearly identical blocks (a zero-order-hold grid) leave Clarabel's relaxations at
        # AlmostSolved, round after round; cvxopt answers them (the F-16 grid reference at
        # T = 0.4 s: 1 round, 0.11 s, where Clarabel's rounds and then the full program
        # took 9 s; docs/numerics.md §11), so with polish cvxopt goes first.
        relax = [lambda p: backend(p, left())]
        if polish:
            relax.insert(0, lambda p: _solve_cvxopt(p, left()))
        out = solve_on_points(sdp, relax, many_blocks(sdp))
        if out is not None:
            return replace(out, z=None)
        full = backend(sdp, left())
        return replace(full, detail=f'{full.detail} (the active-subset rounds did not end)')
    index = large_group(sdp) if solver == 'clarabel' else None
    if index is None:
        return backend(sdp, time_limit)
    # A large block: on an active subspace first (whose blocks are dense and small),
    # the full program with chordal decomposition when that does not end.
    relax = [lambda p: _solve_clarabel(p, left(), relaxation=True)]
    if polish:
        relax.append(lambda p: _solve_cvxopt(p, left()))
    # In the chain (polish), a small block whose subspace does not end within
    # SHORT_ROUNDS goes to dense cvxopt whole: a genuinely coupled one (a multi-parameter
    # total-degree basis) takes 17-26 rounds to subspaces of half its size.
    short = polish and not structured(sdp) and sdp.groups[index].size <= SHORT_BLOCK
    out = solve_on_subspace(sdp, relax, index, rounds=SHORT_ROUNDS if short else ROUNDS)
    if out is not None:
        return replace(out, z=None)  # the duals of the relaxation, not of the full block
    if short:
        full = _solve_cvxopt(sdp, left())
        return replace(full, detail=(f'{full.detail} (on the full block: the active subspace '
                                     f'did not end in {SHORT_ROUNDS} rounds)'))
    full = backend(sdp, left())
    return replace(full, detail=f'{full.detail} (the active-subspace rounds did not end)')


def _solve_cvxpy(sdp: SDP, name: str, time_limit: float) -> SolveOutcome:
    """Pose the program in cvxpy and solve it with cvxpy's solver ``name``."""
    import cvxpy as cp

    cscale = float(np.abs(sdp.c).max()) or 1.0
    x = cp.Variable(sdp.nvar)
    cons = []
    for g in sdp.groups:
        k = g.size
        for j in range(g.count):
            # F0 + sum_i x_i F_i, as one affine matrix expression (row-major entries).
            Fm = g.F[j].reshape(sdp.nvar, k * k).T
            M = cp.reshape(Fm @ x, (k, k), order='C') + g.F0[j]
            cons.append(0.5 * (M + M.T) << 0)
    if sdp.E is not None:
        cons.append(np.atleast_2d(sdp.E) @ x == np.atleast_1d(sdp.e))
    prob = cp.Problem(cp.Minimize((sdp.c / cscale) @ x), cons)
    t0 = time.perf_counter()
    try:
        # cvxpy's solve in its three public steps, to see the solver's own answer: SCS
        # takes SIGINT itself and answers 'interrupted', which cvxpy turns into a
        # SolverError; the Ctrl-C was then lost and the design went on.
        options = dict(CVXPY_OPTIONS.get(name, {}))
        data, chain, inverse = prob.get_problem_data(solver=name, solver_opts=options)
        raw = chain.solve_via_data(prob, data, warm_start=False, verbose=False,
                                   solver_opts=options)
        info = raw.get('info') if isinstance(raw, dict) else None
        if isinstance(info, dict) and (info.get('status') == 'interrupted' or -5 in (
                info.get('status_val'), info.get('statusVal'))):
            raise KeyboardInterrupt
        prob.unpack_results(raw, chain, inverse)
    except (cp.error.SolverError, ValueError, ArithmeticError) as exc:
        return SolveOutcome(Status.FAILED, None, f'cvxpy:{name}',
                            f'cvxpy:{name} raised {str(exc).splitlines()[0]}', 0,
                            time.perf_counter() - t0)
    elapsed = time.perf_counter() - t0
    raw = str(prob.status)
    status = {cp.OPTIMAL: Status.OPTIMAL, cp.INFEASIBLE: Status.INFEASIBLE,
              cp.UNBOUNDED: Status.UNBOUNDED}.get(raw, Status.INACCURATE if 'inaccurate' in raw
                                                  else Status.FAILED)
    xv = None if x.value is None or status in (Status.INFEASIBLE, Status.UNBOUNDED) else \
        np.asarray(x.value, dtype=float).ravel()
    stats = prob.solver_stats
    return SolveOutcome(status, xv, f'cvxpy:{name}', f'cvxpy:{name}: {raw}',
                        int(getattr(stats, 'num_iters', 0) or 0),
                        float(getattr(stats, 'solve_time', None) or elapsed),
                        objective=float(prob.value) * cscale if xv is not None else math.nan)


#: Accuracy options of the cvxpy solvers, so that an ``optimal`` status means what
#: Clarabel's ``Solved`` means (gap and feasibility at about 1e-8).
CVXPY_OPTIONS: dict[str, dict[str, float | int]] = {
    'CLARABEL': {},
    # Iterative refinement: without it cvxpy's CVXOPT stops at 'unknown' on the F-16.
    'CVXOPT': {'abstol': 1e-8, 'reltol': 1e-8, 'feastol': 1e-8, 'refinement': 3,
               'max_iters': 200},
    'SCS': {'eps_abs': 1e-9, 'eps_rel': 1e-9, 'max_iters': 200_000},
    'MOSEK': {},
}


def cvxpy_solvers() -> list[str]:
    """Return the SDP-capable solvers that cvxpy has installed here."""
    import cvxpy as cp

    sdp_capable = {'CLARABEL', 'CVXOPT', 'SCS', 'MOSEK', 'COPT', 'SDPA'}
    return [name for name in cp.installed_solvers() if name in sdp_capable]


def check_solver(solver: str) -> str:
    """Return ``solver`` if it names a backend, or raise DesignError naming the field.

    ``auto``, ``clarabel``, ``cvxopt``, or ``cvxpy:NAME`` for an SDP solver that
    cvxpy has installed (``cvxpy:CLARABEL``, ``cvxpy:SCS``, ``cvxpy:MOSEK``, ...).
    """
    if not isinstance(solver, str):
        raise DesignError(f'solver must be a string, got {solver!r}')
    if solver in ('auto', *SOLVERS):
        return solver
    if solver.startswith(CVXPY_PREFIX):
        name = solver[len(CVXPY_PREFIX):]
        installed = cvxpy_solvers()
        if name not in installed:
            raise DesignError(f'solver {solver!r}: cvxpy has no SDP solver {name!r} installed '
                             f'here; installed: {", ".join(installed) or "none"}')
        return solver
    raise DesignError(f'solver must be auto, clarabel, cvxopt or cvxpy:NAME, got {solver!r}')


_BACKENDS = {'clarabel': _solve_clarabel, 'cvxopt': _solve_cvxopt}
