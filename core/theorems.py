"""The programs of Theorems 2 and 3, and how a gain is chosen among their solutions.

- :func:`optimal_gain`: Theorem 3, max tr Y (as published) or min tr P, with an
  optional decay rate. Max tr Y can put its optimum at a singular Y (P unbounded),
  typically under a decay constraint; min tr P, whose optimum is finite whenever
  the LMI is feasible, is then solved instead, and the result says so.
- :func:`decay_gain`: Theorem 2, a gain certified to decay at a given rate. Its LMI
  is homogeneous in (Y, W), so it has many solutions; the least expected-cost bound
  tr P among them is returned (Theorem 3's LMI with the decay constraint and
  objective min tr P has the same feasible set, since scaling (Y, W) by a small
  c > 0 makes the quadratic terms negligible).
- :func:`max_decay_gain`: Theorem 2 as a generalised eigenvalue problem: the largest
  certified rate whose expected-cost bound stays within a multiple of the nominal
  LQR's (without a bound, high gain buys any decay rate).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .blocks import (
    Layout,
    cost_block,
    dense_block,
    discrete_galerkin_block,
    discrete_node_blocks,
    galerkin_block,
    inverse_block,
    node_blocks,
    objective_vector,
    psd_block,
)
from .chain import Attempt, Program, solve_chain
from .errors import SynthesisError
from .factored import FactoredGroup
from .model import UncertainModel
from .names import Formulation, Lmi, Objective, Status
from .problem import Problem
from .scaling import Scaling, nominal_cost, scalings
from .sdp import SDP

__all__ = ['Solved', 'theorem3_program', 'theorem2_program', 'optimal_gain', 'decay_gain',
           'max_decay_gain', 'DEGENERATE_Y', 'BISECTION_RTOL']

#: Below this ratio of the extreme eigenvalues of Y_z (where the nominal LQR has
#: Y_z = I) a max-tr-Y optimum has pushed a direction of Y to zero: the objective,
#: not the plant, shapes P there, and min tr P is solved instead.
DEGENERATE_Y = 1e-6
#: Relative width at which a bisection on the decay rate stops.
BISECTION_RTOL = 1e-7
#: Largest decay rate a bisection tries before it gives up growing.
_ALPHA_MAX = 1e6


@dataclass(frozen=True)
class Solved:
    """How a gain was chosen: the attempt that answered and what it solved.

    Attributes
    ----------
    attempt
        The final solve (with the whole log of the chain).
    objective
        The objective actually optimised (it may differ from the one asked for).
    lmi
        The LMI the certificate satisfies.
    alpha
        The decay rate imposed.
    notes
        Why the objective or the LMI differs from the request, for the user.
    """

    attempt: Attempt
    objective: Objective
    lmi: Lmi
    alpha: float
    notes: tuple[str, ...] = ()


def _lmi_blocks(model: UncertainModel, problem: Problem, sc: Scaling, V: Layout, alpha: float,
                with_z: bool) -> FactoredGroup:
    if model.discrete:
        # E[xᵀPx] shrinks by exp(-alpha T) a step (blocks module docstring).
        rho2 = math.exp(-alpha * model.sample_time)
        if problem.formulation is Formulation.SPLIT:
            A, B = model.structure.matrices(problem.points.g)  # type: ignore[union-attr]
            return discrete_node_blocks(V, sc.A(A), sc.B(B), rho2, with_z=with_z)
        return discrete_galerkin_block(V, problem.gal, sc, rho2,  # type: ignore[arg-type]
                                       with_z=with_z)
    if problem.formulation is Formulation.SPLIT:
        A, B = model.structure.matrices(problem.points.g)  # type: ignore[union-attr]
        return node_blocks(V, sc.A(A), sc.B(B), alpha, with_z=with_z)
    return galerkin_block(V, problem.gal, sc, alpha, with_z=with_z)  # type: ignore[arg-type]


def theorem3_program(model: UncertainModel, problem: Problem, sc: Scaling,
                     objective: Objective, alpha: float) -> Program:
    """Return Theorem 3 (with decay rate ``alpha``) in the coordinates ``sc``."""
    n, m = model.n, model.m
    nY = n * (n + 1) // 2
    dense = problem.formulation is Formulation.DENSE
    # A discrete model never comes here dense: check_design refuses it (its one owner).
    assert not (dense and model.discrete), 'dense is the continuous-time LMI'
    sizes = {'y': nY, 'w': m * n}
    if not dense:
        sizes['z'] = nY
    if objective is Objective.TRACE_P:
        sizes['x'] = nY
    V = Layout(**sizes)
    if dense:
        groups = [dense_block(V, problem.gal, sc, alpha)]  # type: ignore[arg-type]
    else:
        groups = [_lmi_blocks(model, problem, sc, V, alpha, with_z=True),
                  cost_block(V, n, m, sc.Cz, with_z=True)]
    groups.append(psd_block(V, 'y', n, 0.0, 'Y >= 0'))
    if objective is Objective.TRACE_P:
        groups.append(inverse_block(V, n))
    return Program(SDP(objective_vector(V, n, sc, objective), tuple(groups)), V)


def theorem2_program(model: UncertainModel, problem: Problem, sc: Scaling, alpha: float
                     ) -> Program:
    """Return Theorem 2 as published: a feasibility problem in Y ⪰ I and W.

    Sym(A Y + B W) + alpha Y ⪯ 0 at every block (or the coupled Galerkin LMI);
    the LMI is homogeneous, so Y ⪰ I only fixes the scale.
    """
    n, m = model.n, model.m
    V = Layout(y=n * (n + 1) // 2, w=m * n)
    lmi = _lmi_blocks(model, problem, sc, V, alpha, with_z=False)
    return Program(SDP(np.zeros(V.n), (lmi, psd_block(V, 'y', n, 1.0, 'Y >= I'))), V)


def _solve(model: UncertainModel, problem: Problem, objective: Objective, alpha: float,
           solver: str, feasibility: bool = False, time_limit: float = math.inf) -> Attempt:
    if feasibility:
        def build(sc: Scaling) -> Program:
            return theorem2_program(model, problem, sc, alpha)
    else:
        def build(sc: Scaling) -> Program:
            return theorem3_program(model, problem, sc, objective, alpha)
    return solve_chain(build, scalings(model, objective, alpha), solver, time_limit)


def optimal_gain(model: UncertainModel, problem: Problem, objective: Objective, alpha: float,
                 solver: str, time_limit: float = math.inf) -> Solved:
    """Theorem 3: the optimal gain (see the module docstring); within ``time_limit`` seconds."""
    deadline = time.perf_counter() + time_limit
    first = _solve(model, problem, objective, alpha, solver, time_limit=time_limit)
    degenerate = objective is Objective.TRACE_Y and (
        first.singular_y(DEGENERATE_Y) or
        (alpha > 0 and first.status not in (Status.OPTIMAL, Status.INFEASIBLE)))
    if not degenerate:
        return Solved(first, objective, Lmi.COST, alpha)
    by_p = _solve(model, problem, Objective.TRACE_P, alpha, solver,
                  time_limit=deadline - time.perf_counter()).after(first)
    if by_p.ok:
        return Solved(by_p, Objective.TRACE_P, Lmi.COST, alpha, (
            'maximising tr Y has its optimum at a singular Y (P unbounded) here; the gain '
            'minimises tr P instead (objective trace_p)',))
    if alpha > 0:
        # Is there any finite certificate? Theorem 2's homogeneous LMI decides.
        feasible = _solve(model, problem, Objective.TRACE_P, alpha, solver, feasibility=True,
                          time_limit=deadline - time.perf_counter()).after(by_p)
        if feasible.status is Status.INFEASIBLE:
            return Solved(feasible, objective, Lmi.COST, alpha)
        return Solved(_relog(first, feasible), objective, Lmi.COST, alpha)
    return Solved(_relog(first, by_p), objective, Lmi.COST, alpha)


def _relog(keep: Attempt, last: Attempt) -> Attempt:
    """Return ``keep`` with the log and time of the whole chain that ended in ``last``."""
    return Attempt(keep.outcome, keep.scaling, keep.program, last.log, last.time_s)


def decay_gain(model: UncertainModel, problem: Problem, alpha: float, solver: str) -> Solved:
    """Theorem 2: the least-cost gain certified to decay at ``alpha`` (module docstring)."""
    least = _solve(model, problem, Objective.TRACE_P, alpha, solver)
    if least.ok:
        return Solved(least, Objective.TRACE_P, Lmi.COST, alpha)
    # Should that solve not converge, Theorem 2's own LMI gives a feasible gain, or
    # an infeasibility certificate.
    feasible = _solve(model, problem, Objective.TRACE_P, alpha, solver,
                      feasibility=True).after(least)
    if feasible.ok:
        return Solved(feasible, Objective.TRACE_P, Lmi.DECAY, alpha, (
            "the least-cost selection did not converge; this is a feasible gain of "
            "Theorem 2's LMI, not the least-cost one",))
    if feasible.status is Status.INFEASIBLE:
        return Solved(feasible, Objective.TRACE_P, Lmi.DECAY, alpha)
    return Solved(_relog(least, feasible), Objective.TRACE_P, Lmi.COST, alpha)


def max_decay_gain(model: UncertainModel, problem: Problem, solver: str, cost_bound: float
                   ) -> Solved:
    """Theorem 2 as a GEVP: the largest alpha with an optimal solve and tr P within the bound.

    The bound is ``cost_bound`` times the nominal LQR's tr P.
    """
    limit = cost_bound * float(np.trace(nominal_cost(model)))
    first = _solve(model, problem, Objective.TRACE_P, 0.0, solver)
    if not (first.ok and first.trace_p() <= limit):
        return Solved(first, Objective.TRACE_P, Lmi.COST, 0.0)
    total, solves = first.time_s, 1

    def feasible(a: float) -> tuple[bool, Attempt | None]:
        nonlocal total, solves
        try:
            att = _solve(model, problem, Objective.TRACE_P, a, solver)
        except SynthesisError:  # no nominal solution at this decay rate
            return False, None
        total += att.time_s
        solves += 1
        return att.ok and att.trace_p() <= limit, att

    lo, hi, best = 0.0, 1.0, first
    while hi <= _ALPHA_MAX:
        good, att = feasible(hi)
        if not good:
            break
        lo, best = hi, att
        hi *= 2.0
    while hi - lo > BISECTION_RTOL * max(hi, 1e-12):
        mid = 0.5 * (lo + hi)
        good, att = feasible(mid)
        if good:
            lo, best = mid, att
        else:
            hi = mid
    assert best is not None
    line = f'bisection on alpha ({solves} solves); {best.log[-1]}'
    return Solved(Attempt(best.outcome, best.scaling, best.program, (line,), total),
                  Objective.TRACE_P, Lmi.COST, lo)

