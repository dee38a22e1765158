"""One large LMI block solved on an active subspace: cutting planes that end in a proof.

The coupled Galerkin LMI ``M(x) = Σ_k T_k ⊗ F_k(Y, W) ⪯ 0`` is large (the basis
size times n) while its variables are few (Y and W). An interior-point solver that
factors the full conic KKT system, as Clarabel does, pays for the size of the
cone: ``svec(k)^3`` per iteration, about 3e11 flops for k = 140 (measured: 180 s
dense, 1.4 s with chordal decomposition, see ``docs/numerics.md`` §8). At the
optimum only a few directions of the block are active (the rank of its dual,
2 for the 3-parameter models of the benchmark), so the block is imposed on a
subspace instead:

    U^T M(x) U ⪯ 0,   U (k x r) orthonormal, r ≪ k,

which is a relaxation: its optimum bounds the full one. Each round solves the
relaxation (every other block in full), looks at the largest eigenvalues of the
full block at its solution, and

- if ``λ_max(M(x)) <= FEASIBILITY_TOL * ||M(x)||``, ``x`` is feasible for the full
  program and attains the relaxation's bound, so it is optimal: done;
- otherwise the directions of U on which M(x) is still nearly active (Ritz
  values above ``-KEEP * ||M(x)||``) are kept, the ``ADD`` eigenvectors of the
  largest eigenvalues are added, and the next round runs.

An infeasible relaxation proves the full program infeasible. Only a round that
the solver reports optimal *and* that passes the full check is an answer; when
the rounds run out, :func:`solve_on_subspace` says so and the caller solves the
full program.

The same cutting planes work over *blocks* (:func:`solve_on_points`): a design
imposed on a dense grid of plants (the worst-case reference of a non-affine or
zero-order-hold model: 401 blocks that lie along one smooth curve) has few active
points, and its nearly identical blocks leave Clarabel at AlmostSolved when all
are imposed at once. A spread subset is imposed instead, and the most violated
blocks are added until every block holds.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .names import Status
from .sdp import SDP, SolveOutcome

__all__ = ['solve_on_subspace', 'large_group', 'SUBSPACE_MIN_SIZE', 'FEASIBILITY_TOL',
           'solve_on_points', 'many_blocks', 'POINTS_MIN']

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Blocks larger than this are imposed on an active subspace.
SUBSPACE_MIN_SIZE = 24
#: Largest eigenvalue of the full block, relative to its norm, that counts as ⪯ 0.
FEASIBILITY_TOL = 1e-9
#: Directions kept from one round to the next: Ritz values above -KEEP ||M(x)||
#: (0.1 cycles on the 3-parameter models at degree 3; 0.3 ends in 18-24 rounds).
KEEP = 0.3
#: Eigenvectors of the largest eigenvalues added per round (2 takes fewer rounds
#: but larger subspaces, whose cones cost more: measured slower at degree 4).
ADD = 1
#: Rounds before the subspace method gives the program back.
ROUNDS = 40
#: Consecutive relaxations that the solver does not solve before it gives up.
MISSES = 3
#: Groups of more point blocks than this are imposed on an active subset of them.
POINTS_MIN = 128
#: Blocks of the first subset (spread evenly over the group).
POINTS_START = 16
#: Most violated blocks added per round.
POINTS_ADD = 8


def large_group(sdp: SDP) -> int | None:
    """Return the index of the program's single seeded block larger than the threshold."""
    hits = [i for i, g in enumerate(sdp.groups)
            if g.count == 1 and g.size > SUBSPACE_MIN_SIZE and g.seed is not None]
    return hits[0] if len(hits) == 1 else None


def _top(M: FloatArray, q: int) -> tuple[FloatArray, FloatArray, float]:
    """Return the q largest eigenvalues and vectors of M, and ||M||_2."""
    k = M.shape[0]
    w, V = sla.eigh(M, subset_by_index=[k - q, k - 1], driver='evr')
    low = float(sla.eigh(M, eigvals_only=True, subset_by_index=[0, 0], driver='evr')[0])
    return w[::-1], V[:, ::-1], max(abs(low), abs(float(w[-1])), 1e-300)


def solve_on_subspace(sdp: SDP, solvers: Sequence[Callable[[SDP], SolveOutcome]], index: int,
                      rounds: int = ROUNDS) -> SolveOutcome | None:
    """Solve ``sdp`` with its block ``index`` imposed on an active subspace.

    Parameters
    ----------
    sdp
        The program; ``sdp.groups[index]`` is one large block with a ``seed``.
    solvers
        The backends for each relaxation, in order: the next one runs only when
        the one before does not solve it (Clarabel, then cvxopt, in the chain).
    index
        The large block (see :func:`large_group`).
    rounds
        Rounds at most.

    Returns
    -------
    SolveOutcome or None
        Optimal (proved on the full block) or infeasible (a relaxation is); None
        when the rounds ran out or a relaxation could not be used, so that the
        caller solves the full program. The detail says how many rounds and
        directions it took.
    """
    g = sdp.groups[index]
    assert g.seed is not None
    k = g.size
    U = np.linalg.qr(g.seed)[0]
    total = 0.0
    misses = 0
    answered: dict[str, int] = {}
    for done in range(1, rounds + 1):
        groups = list(sdp.groups)
        groups[index] = g.compressed(U)
        relaxation = replace(sdp, groups=tuple(groups))
        out = _solve_relaxation(relaxation, solvers)
        total += out.solve_time_s
        answered[out.solver] = answered.get(out.solver, 0) + 1
        if out.status is Status.INFEASIBLE:
            return replace(out, solve_time_s=total, detail=(
                f'{out.detail}: infeasible on a subspace of {U.shape[1]} of {k} directions, '
                'so infeasible in full'))
        misses = 0 if out.status is Status.OPTIMAL else misses + 1
        if out.x is None or misses >= MISSES:
            return None
        M = g.value(out.x)[0]
        w, V, norm = _top(0.5 * (M + M.T), min(ADD, k))
        feasible = w[0] <= FEASIBILITY_TOL * norm
        if feasible and out.status is Status.OPTIMAL:
            return replace(out, solve_time_s=total, iterations=out.iterations,
                           z=_lifted(out.z, index, lambda Z, U=U: U @ Z @ U.T),
                           info={**out.info, 'rounds': float(done),
                                 'subspace': float(U.shape[1]),
                                 'max_eig_relative': float(w[0] / norm)},
                           detail=(f'{out.detail} on an active subspace of {U.shape[1]} of {k} '
                                   f'directions, {done} rounds'
                                   f'{_by(answered)}; the full block has '
                                   f'λ_max/||M|| = {w[0] / norm:.1e}'))
        # Keep what is nearly active, add the most violated (or, when the check
        # passed on an inaccurate round, the most nearly active) directions.
        S = U.T @ M @ U
        ws, Vs = np.linalg.eigh(0.5 * (S + S.T))
        new = V[:, w > FEASIBILITY_TOL * norm] if not feasible else V[:, :1]
        U = _extend(U @ Vs[:, ws > -KEEP * norm], new)
        if U.shape[1] >= k or not math.isfinite(total):
            return None
    return None


def _solve_relaxation(relaxation: SDP, solvers: Sequence[Callable[[SDP], SolveOutcome]]
                      ) -> SolveOutcome:
    """Return the first answer (optimal or infeasible) of the solvers, else the last one.

    Its solve time is that of every solver tried.
    """
    spent = 0.0
    for solve in solvers:
        out = solve(relaxation)
        spent += out.solve_time_s
        if out.status in (Status.OPTIMAL, Status.INFEASIBLE):
            break
    return replace(out, solve_time_s=spent)


def _lifted(z: tuple[FloatArray, ...] | None, index: int,
            lift: Callable[[FloatArray], FloatArray]) -> tuple[FloatArray, ...] | None:
    """Return a relaxation's block duals as duals of the full program.

    A multiplier Z̃ of the block on the subspace U gives U Z̃ Uᵀ on the full block
    (⟨U Z̃ Uᵀ, F_i⟩ = ⟨Z̃, Uᵀ F_i U⟩), and the blocks outside an active subset get 0:
    the dual equations and complementary slackness hold as they did for the relaxation.
    """
    if z is None:
        return None
    return z[:index] + (lift(z[index]),) + z[index + 1:]


def _by(answered: dict[str, int]) -> str:
    if len(answered) <= 1:
        return ''
    return ' (answered by ' + ', '.join(f'{k} {v}' for k, v in answered.items()) + ')'


def _extend(U: FloatArray, new: FloatArray) -> FloatArray:
    """Return an orthonormal basis of span(U, new), U orthonormal."""
    new = new - U @ (U.T @ new)
    Q, R = np.linalg.qr(new)
    keep = np.abs(np.diag(R)) > 1e-8
    return np.hstack([U, Q[:, keep]])


def many_blocks(sdp: SDP) -> int | None:
    """Return the index of the program's single group of more than POINTS_MIN blocks."""
    hits = [i for i, g in enumerate(sdp.groups) if g.count > POINTS_MIN]
    return hits[0] if len(hits) == 1 else None


def solve_on_points(sdp: SDP, solvers: Sequence[Callable[[SDP], SolveOutcome]], index: int
                    ) -> SolveOutcome | None:
    """Solve ``sdp`` with the blocks of group ``index`` imposed on an active subset.

    As :func:`solve_on_subspace`, with blocks for directions: optimal only when
    every block of the group has ``λ_max <= FEASIBILITY_TOL * ||block||``; None
    when the rounds ran out.
    """
    g = sdp.groups[index]
    active = np.unique(np.linspace(0, g.count - 1, POINTS_START).round().astype(np.intp))
    total = 0.0
    misses = 0
    for rounds in range(1, ROUNDS + 1):
        groups = list(sdp.groups)
        groups[index] = g.subset(active)
        relaxation = replace(sdp, groups=tuple(groups))
        out = _solve_relaxation(relaxation, solvers)
        total += out.solve_time_s
        if out.status is Status.INFEASIBLE:
            return replace(out, solve_time_s=total, detail=(
                f'{out.detail}: infeasible on {active.size} of {g.count} blocks, so '
                'infeasible on all'))
        misses = 0 if out.status is Status.OPTIMAL else misses + 1
        if out.x is None or misses >= MISSES:
            return None
        M = g.value(out.x)
        M = 0.5 * (M + M.transpose(0, 2, 1))
        lam = np.linalg.eigvalsh(M)
        excess = lam[:, -1] / np.maximum(np.abs(lam).max(axis=1), 1e-300)
        # A block outside the subset holds when it is violated no more than the solver's
        # own accuracy leaves the imposed ones (or FEASIBILITY_TOL): the full program is
        # then solved as accurately as the relaxation.
        violated = np.flatnonzero(excess > max(FEASIBILITY_TOL, float(excess[active].max())))

        def pad(Z: FloatArray, active: IntArray = active) -> FloatArray:
            full = np.zeros((g.count, *Z.shape[1:]))
            full[active] = Z
            return full

        if violated.size == 0 and out.status is Status.OPTIMAL:
            return replace(out, solve_time_s=total, z=_lifted(out.z, index, pad),
                           info={**out.info, 'rounds': float(rounds),
                                 'active_blocks': float(active.size)},
                           detail=(f'{out.detail} on {active.size} of {g.count} blocks, '
                                   f'{rounds} rounds; every block holds (largest '
                                   f'λ_max/||M|| = {excess.max():.1e})'))
        worst = violated[np.argsort(excess[violated])[::-1][:POINTS_ADD]]
        grown = np.union1d(active, worst)
        if grown.size == active.size:
            return None
        active = grown
    return None
