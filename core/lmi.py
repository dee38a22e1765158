"""Semidefinite programs in LMI form, and the solvers that take them.

A program is

    minimise c^T x  subject to  F_j(x) = F_j0 + sum_i x_i F_ji ⪯ 0  for every block j,
                                E x = e  (optional),

held as groups of equally-sized blocks so that the conic data can be built
with array operations, not Python loops over blocks. Two backends read the
same program: Clarabel (default) and cvxopt (an independent second solver).
Solver outcomes are data: :class:`SolveOutcome` carries a status from
``optimal, infeasible, unbounded, inaccurate, failed`` and the solver's words.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

__all__ = ['BlockGroup', 'SDP', 'SolveOutcome', 'solve_sdp', 'sym_basis', 'svec_indices']

FloatArray = NDArray[np.float64]

STATUSES = ('optimal', 'infeasible', 'unbounded', 'inaccurate', 'failed')
#: Blocks larger than this make Clarabel decompose the PSD cones (chordal sparsity).
CHORDAL_MIN_SIZE = 24


@lru_cache(maxsize=64)
def svec_indices(k: int) -> tuple[NDArray[np.intp], NDArray[np.intp], FloatArray]:
    """Return row, column and scale of the svec of a ``k x k`` symmetric matrix.

    The order is Clarabel's: the upper triangle, column by column, with the
    off-diagonal entries scaled by sqrt(2) so that svec(A).svec(B) = tr(AB).
    """
    cols, rows = np.tril_indices(k)  # (r, c) with c <= r, by rows -> (c, r): upper, by columns
    scale = np.where(rows == cols, 1.0, math.sqrt(2.0))
    return rows, cols, scale


@lru_cache(maxsize=64)
def sym_basis(n: int) -> FloatArray:
    """Return the basis ``E_ab`` (a <= b) of symmetric ``n x n`` matrices.

    The shape is ``(n(n+1)/2, n, n)``.

    Coordinates in this basis are the matrix entries themselves: ``Y = sum y_ab E_ab``.
    """
    rows, cols, _ = svec_indices(n)
    E = np.zeros((rows.size, n, n))
    idx = np.arange(rows.size)
    E[idx, rows, cols] = 1.0
    E[idx, cols, rows] = 1.0
    return E


def sym_from_coords(y: FloatArray, n: int) -> FloatArray:
    """Return the symmetric matrix with coordinates ``y`` in :func:`sym_basis`."""
    rows, cols, _ = svec_indices(n)
    M = np.zeros((n, n))
    M[rows, cols] = y
    M[cols, rows] = y
    return M


@dataclass(frozen=True)
class BlockGroup:
    """``J`` blocks of size ``k``: ``F0`` is ``(J, k, k)`` and ``F`` is ``(J, nvar, k, k)``."""

    F0: FloatArray
    F: FloatArray
    label: str = ''

    @property
    def count(self) -> int:
        """Return the number of blocks."""
        return int(self.F.shape[0])

    @property
    def size(self) -> int:
        """Return the size ``k`` of each block."""
        return int(self.F.shape[-1])

    def value(self, x: FloatArray) -> FloatArray:
        """Return ``F_j(x)`` for every block, shape ``(J, k, k)``."""
        return self.F0 + np.einsum('jvab,v->jab', self.F, x)

    def max_eig(self, x: FloatArray) -> float:
        """Return the largest eigenvalue of any block at ``x`` (<= 0 when feasible)."""
        V = self.value(x)
        return float(np.linalg.eigvalsh(0.5 * (V + V.transpose(0, 2, 1))).max())


@dataclass(frozen=True)
class SDP:
    """A semidefinite program in LMI form (see the module docstring)."""

    c: FloatArray
    groups: tuple[BlockGroup, ...]
    E: FloatArray | None = None
    e: FloatArray | None = None

    @property
    def nvar(self) -> int:
        """Return the number of scalar decision variables."""
        return int(self.c.size)

    def max_eig(self, x: FloatArray) -> float:
        """Return the largest eigenvalue over all blocks at ``x``."""
        return max(g.max_eig(x) for g in self.groups)

    def conic_data(self) -> tuple[sp.csc_matrix, FloatArray]:
        """Return ``A`` and ``b`` of ``A x + s = b``, ``s`` in the PSD cones (after equalities)."""
        rows_A, rows_b = [], []
        if self.E is not None:
            rows_A.append(np.atleast_2d(self.E))
            rows_b.append(np.atleast_1d(self.e))
        for g in self.groups:
            r, cidx, scale = svec_indices(g.size)
            # s_j = svec(-F_j(x)) = svec(-F_j0) - sum_i x_i svec(F_ji)
            A = (g.F[:, :, r, cidx] * scale).transpose(0, 2, 1).reshape(-1, self.nvar)
            b = (-g.F0[:, r, cidx] * scale).reshape(-1)
            rows_A.append(A)
            rows_b.append(b)
        A = np.vstack(rows_A)
        b = np.concatenate(rows_b)
        # Coefficients at rounding level relative to the data are noise (e.g. from
        # products of matrices with exact zeros); drop them so that no row is
        # nearly but not exactly empty.
        tiny = 1e-14 * max(float(np.abs(A).max()), 1e-300)
        A[np.abs(A) < tiny] = 0.0
        b[np.abs(b) < 1e-14 * max(float(np.abs(b).max()), 1.0)] = 0.0
        return sp.csc_matrix(A), b


@dataclass(frozen=True)
class SolveOutcome:
    """What a solver returned for an :class:`SDP`."""

    status: str
    x: FloatArray | None
    solver: str
    detail: str
    iterations: int
    solve_time_s: float
    objective: float = math.nan
    info: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Return True for an optimal solve."""
        return self.status == 'optimal'


_CLARABEL_STATUS = {
    'Solved': 'optimal',
    'PrimalInfeasible': 'infeasible',
    'DualInfeasible': 'unbounded',
    'AlmostSolved': 'inaccurate',
    'AlmostPrimalInfeasible': 'inaccurate',
    'AlmostDualInfeasible': 'inaccurate',
    'MaxIterations': 'inaccurate',
    'MaxTime': 'inaccurate',
    'NumericalError': 'failed',
    'InsufficientProgress': 'failed',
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
    st = clarabel.DefaultSettings()
    st.verbose = False
    st.time_limit = time_limit
    # Chordal decomposition splits the large, sparse coupled and dense Galerkin
    # blocks into cliques: orders of magnitude faster there. On the small blocks of
    # the split forms it gains nothing and costs accuracy (1e-7 instead of 1e-8 in
    # tr Y, measured on the F-16), so it is used for large blocks only.
    st.chordal_decomposition_enable = max(g.size for g in sdp.groups) > CHORDAL_MIN_SIZE
    P = sp.csc_matrix((sdp.nvar, sdp.nvar))
    t0 = time.perf_counter()
    try:
        solver = clarabel.DefaultSolver(P, sdp.c / cscale, A, b, cones, st)
        sol = solver.solve()
    except BaseException as exc:  # noqa: BLE001 - a solver panic is a failed solve
        if isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise
        return SolveOutcome('failed', None, 'clarabel', f'clarabel raised {exc}', 0,
                            time.perf_counter() - t0)
    elapsed = time.perf_counter() - t0
    raw = str(sol.status)
    status = _CLARABEL_STATUS.get(raw, 'failed')
    # The last iterate is kept even when the solve failed: it can seed better
    # coordinates for another attempt. The status decides whether it is an answer.
    x = np.array(sol.x, dtype=float)
    if status in ('infeasible', 'unbounded') or not np.all(np.isfinite(x)):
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
        return SolveOutcome('failed', None, 'cvxopt', f'cvxopt raised {exc}', 0,
                            time.perf_counter() - t0)
    elapsed = time.perf_counter() - t0
    raw = r['status']
    status = {'optimal': 'optimal', 'primal infeasible': 'infeasible',
              'dual infeasible': 'unbounded'}.get(raw, 'inaccurate')
    x = np.array(r['x'], dtype=float).ravel() if r.get('x') is not None else None
    if status in ('infeasible', 'unbounded') or (x is not None and not np.all(np.isfinite(x))):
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
    if solver == 'clarabel':
        return _solve_clarabel(sdp, time_limit)
    if solver == 'cvxopt':
        return _solve_cvxopt(sdp, time_limit)
    raise ValueError(f"solver must be 'clarabel' or 'cvxopt', got {solver!r}")
