"""Solving a posed LMI: a chain of solver attempts in several coordinates.

An attempt that ends ``optimal`` (or ``infeasible``, a certificate too) ends the
chain; anything else is logged and the next attempt runs:

1. Clarabel in the best coordinates;
2. cvxopt, an independent interior-point solver that copes better with the
   degenerate optima of many nearly redundant blocks (unreduced sample sets),
   in each set of coordinates;
3. both again in coordinates re-centred on the first approximate solution,
   for problems whose solution lies far from the nominal one (large decay rates).

A program of at least ``STRUCTURED_MIN_VARIABLES`` decision variables skips
Clarabel: cvxopt with the factored Schur complement
(:mod:`~pc_robust_ros.core.conelp`) solves it faster, and its conic data would not be
formed densely (``docs/numerics.md`` §11).

With one solver named, only that solver is used, in every set of coordinates.
The :class:`Attempt` that comes back says which attempt answered and what was
tried before it; an answer that is not optimal is never reported as a gain.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .blocks import Layout
from .names import Status
from .scaling import Scaling, recentred
from .sdp import SDP, SolveOutcome, sym_from_coords
from .solvers import SOLVERS, check_solver, solve_sdp, structured

__all__ = ['Program', 'Attempt', 'solve_chain', 'SOLVER_CHOICES']

FloatArray = NDArray[np.float64]

#: The values of the ``solver`` setting.
SOLVER_CHOICES = ('auto', *SOLVERS)


@dataclass(frozen=True)
class Program:
    """An SDP and the layout of its decision vector."""

    sdp: SDP
    layout: Layout


@dataclass(frozen=True)
class Attempt:
    """The attempt that ended a chain, and what the chain tried.

    Attributes
    ----------
    outcome
        What the solver returned.
    scaling
        The coordinates the program was posed in.
    program
        The program solved.
    log
        One line per attempt of the chain, this one last.
    time_s
        Time inside the solvers over the whole chain.
    """

    outcome: SolveOutcome
    scaling: Scaling
    program: Program
    log: tuple[str, ...]
    time_s: float

    @property
    def ok(self) -> bool:
        """Return True for an optimal solve."""
        return self.outcome.ok

    @property
    def status(self) -> Status:
        """Return the outcome's status."""
        return self.outcome.status

    def variable(self, name: str) -> FloatArray:
        """Return the solution's coordinates of one variable (requires a solution)."""
        assert self.outcome.x is not None
        return self.outcome.x[self.program.layout.slices[name]]

    @property
    def Yz(self) -> FloatArray:
        """Return Y in the attempt's coordinates."""
        return sym_from_coords(self.variable('y'), self.scaling.L.shape[0])

    @property
    def Wz(self) -> FloatArray:
        """Return W in the attempt's coordinates."""
        m = self.scaling.Rhi.shape[0]
        return self.variable('w').reshape(m, -1)

    def trace_p(self) -> float:
        """Return tr P = tr Y^-1 in the model's coordinates."""
        sc = self.scaling
        return float(np.trace(sc.Li.T @ np.linalg.inv(self.Yz) @ sc.Li))

    def singular_y(self, ratio: float) -> bool:
        """Return True when the optimal Y_z has eigenvalues spanning more than ``1/ratio``."""
        if not self.ok or self.outcome.x is None:
            return False
        w = np.linalg.eigvalsh(self.Yz)
        return bool(w[0] <= ratio * max(w[-1], 1e-300))

    def after(self, earlier: Attempt) -> Attempt:
        """Return this attempt with the log and solver time of ``earlier`` in front."""
        return Attempt(self.outcome, self.scaling, self.program, earlier.log + self.log,
                       earlier.time_s + self.time_s)

    def solver_label(self) -> str:
        """Return the solver that answered, stating any fallback."""
        names = [e.split(' ')[0] for e in self.log]
        if len(names) <= 1:
            return names[0] if names else ''
        tried = ', '.join(e.split(' [')[0] for e in self.log[:-1])
        return f'{names[-1]} (fallback after {tried})'


def solve_chain(build: Callable[[Scaling], Program], scalings: list[Scaling],
                solver: str = 'auto', time_limit: float = math.inf) -> Attempt:
    """Solve ``build(scaling)`` in a chain of attempts (see the module docstring).

    Parameters
    ----------
    build
        The program in given coordinates.
    scalings
        The coordinates to try, best first.
    solver
        ``'auto'`` (the chain) or one backend name (``'cvxpy:NAME'`` included).
    time_limit
        Seconds for the whole chain: each attempt gets what is left (at most 600 s),
        and none starts once it is spent.

    Returns
    -------
    Attempt
        The first optimal or infeasible attempt; otherwise the first attempt, with
        the whole log.
    """
    check_solver(solver)
    log: list[str] = []
    total = 0.0
    first: tuple[SolveOutcome, Scaling, Program] | None = None
    seed: tuple[Scaling, FloatArray] | None = None
    programs: dict[str, Program] = {}

    def program_in(sc: Scaling) -> Program:
        if sc.name not in programs:
            programs[sc.name] = build(sc)
        return programs[sc.name]

    def attempts() -> Iterator[tuple[str, Scaling]]:
        if solver == 'auto':
            if not structured(program_in(scalings[0]).sdp):
                yield 'clarabel', scalings[0]
            for sc in scalings:
                yield 'cvxopt', sc
        else:
            for sc in scalings:
                yield solver, sc
        rec = recentred(*seed) if seed is not None else None
        if rec is not None:
            names = (solver,) if solver != 'auto' else (
                ('cvxopt',) if structured(program_in(rec).sdp) else ('clarabel', 'cvxopt'))
            for name in names:
                yield name, rec

    deadline = time.perf_counter() + time_limit
    for name, sc in attempts():
        left = deadline - time.perf_counter()
        if left <= 0:
            log.append(f'{name} ({sc.name} scaling): not tried [the time limit of '
                       f'{time_limit:.3g} s is spent]')
            break
        program = program_in(sc)
        out = solve_sdp(program.sdp, name, time_limit=min(600.0, left), polish=solver == 'auto')
        total += out.solve_time_s
        log.append(f'{out.solver} ({sc.name} scaling): {out.status} [{out.detail}]')
        if out.status in (Status.OPTIMAL, Status.INFEASIBLE):
            return Attempt(out, sc, program, tuple(log), total)
        if first is None:
            first = (out, sc, program)
        if seed is None and out.x is not None and (name == 'clarabel' or structured(program.sdp)):
            n = sc.L.shape[0]
            seed = (sc, sym_from_coords(out.x[program.layout.slices['y']], n))
    if first is None:
        sc = scalings[0]
        first = (SolveOutcome(Status.INACCURATE, None, solver, 'not solved: no time left', 0,
                              0.0), sc, program_in(sc))
    return Attempt(*first, tuple(log), total)
