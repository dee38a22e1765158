"""The solves of the paper's figure, and the one row of the solve log each produces.

The sweep solves Theorem 3 (max tr Y) for PC orders ``1..20`` (deterministic,
one solve each), for Monte-Carlo sample sizes ``S`` with ``repeats``
independent draws each (seed ``1000 S + repeat``) and, for bounded support, once
for the worst-case (vertex) design, the limit both converge to. A solve depends
on its :class:`SolveSpec` alone, so its row does not depend on where it ran.
"""

from __future__ import annotations

import json
import math
import os
import socket
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from pc_robust_ros.core.errors import ArgumentError, PcRobustError
from pc_robust_ros.core.model import UncertainModel
from pc_robust_ros.core.names import Method, Objective, Status
from pc_robust_ros.core.synthesis import synthesize

__all__ = ['CSV_COLUMNS', 'MAX_REPEATS', 'SolveSpec', 'mc_seed', 'sweep_specs', 'solve_one',
           'normalise', 'row_key']


#: The seed convention ``1000 S + repeat`` gives distinct seeds for at most this many repeats.
MAX_REPEATS = 1000


#: Columns of the solve log, one row per solve.
CSV_COLUMNS = (
    'method',            # pc, mc or worst_case
    'order',             # PC order (pc only)
    'samples',           # Monte-Carlo sample size S (mc only)
    'repeat',            # Monte-Carlo repeat index (mc only)
    'seed',              # numpy default_rng seed, 1000 S + repeat (mc only)
    'reduce',            # true: only the hull vertices of the points were imposed (exact)
    'model_hash',        # UncertainModel.hash of the model solved
    'lmi_size',          # rows of the LMI as the paper writes it: (N+1)(2n+m) or S(2n+m)
    'n_variables',       # scalar decision variables of the program actually solved
    'points',            # Gauss nodes / samples / vertices before hull reduction
    'hull_vertices',     # points imposed after the reduction (empty without it)
    'status',            # optimal, infeasible, inaccurate, failed, error, ...
    'trace_y',           # tr Y*
    'p_norm',            # ||P*||_2, the figure the seed paper plots
    'trace_p',           # tr P*
    'certified_mass',    # probability of the set where the certificate holds exactly
    'certified_bounds',  # that set's bounding box in Δ, JSON [[lo, hi], ...]
    'worst_case_gap',    # (tr Y* - tr Y*_worst case) / tr Y*_worst case
    'scenario_epsilon',  # a-priori violation bound, Campi & Garatti 2008 (mc only)
    'max_real_eig',      # max Re eig(A(Δ) + B(Δ)K) on the verification set
    'robustly_stable',   # true when that is < 0 everywhere on the set
    'solver',            # the solver that answered, with any fallback
    'solve_time_s',      # time inside the solver(s)
    'wall_time_s',       # wall time of the whole synthesize call in the worker
    'worker',            # host:pid that ran the solve
    'reason',            # why, when the status is not optimal; notes otherwise
)


_INT = ('order', 'samples', 'repeat', 'seed', 'lmi_size', 'n_variables', 'points',
        'hull_vertices')


_FLOAT = ('trace_y', 'p_norm', 'trace_p', 'certified_mass', 'worst_case_gap',
          'scenario_epsilon', 'max_real_eig', 'solve_time_s', 'wall_time_s')


_BOOL = ('reduce', 'robustly_stable')


def mc_seed(samples: int, repeat: int) -> int:
    """Return the seed of Monte-Carlo repeat ``repeat`` at size ``samples``: 1000 S + repeat."""
    return 1000 * int(samples) + int(repeat)


@dataclass(frozen=True)
class SolveSpec:
    """One solve of the sweep.

    Attributes
    ----------
    method
        ``'pc'``, ``'mc'`` or ``'worst_case'``.
    order
        PC order (``pc`` only).
    samples, repeat, seed
        Monte-Carlo size, repeat index and seed (``mc`` only).
    reduce
        Impose only the hull vertices of the points (exact, and fast).
    """

    method: str
    order: int | None = None
    samples: int | None = None
    repeat: int | None = None
    seed: int | None = None
    reduce: bool = True

    @property
    def key(self) -> tuple[str, int | None, int | None, int | None, bool]:
        """Return what identifies the solve in the log: method, order, samples, seed, reduce."""
        return (self.method, self.order, self.samples, self.seed, self.reduce)


def row_key(row: dict[str, Any]) -> tuple[Any, ...]:
    """Return what identifies a row's solve: method, order, samples, seed, reduce."""
    return (row['method'], row['order'], row['samples'], row['seed'], row['reduce'])


def sweep_specs(orders: Iterable[int], samples: Iterable[int], repeats: int, *,
                reduce: bool = True, worst_case: bool = True) -> list[SolveSpec]:
    """Return the solves of a sweep: worst case first, then PC by order, then MC by size.

    Parameters
    ----------
    orders
        PC orders, each >= 0.
    samples
        Monte-Carlo sample sizes, each >= 1.
    repeats
        Independent Monte-Carlo repeats per size, 1..:data:`MAX_REPEATS`.
    reduce
        Hull reduction flag of every solve.
    worst_case
        Include the worst-case (vertex) design (it needs bounded support).

    Returns
    -------
    list of SolveSpec

    Raises
    ------
    ArgumentError
        Naming the argument, on an order < 0, a size < 1 or repeats out of range.
    """
    orders = sorted(set(int(o) for o in orders))
    sizes = sorted(set(int(s) for s in samples))
    if any(o < 0 for o in orders):
        raise ArgumentError(f'orders must be >= 0, got {min(orders)}')
    if any(s < 1 for s in sizes):
        raise ArgumentError(f'samples must be >= 1, got {min(sizes)}')
    if sizes and not 1 <= repeats <= MAX_REPEATS:
        raise ArgumentError(f'repeats must be between 1 and {MAX_REPEATS} (seeds 1000 S + repeat '
                            f'must not collide), got {repeats}')
    specs = [SolveSpec(Method.WORST_CASE, reduce=reduce)] if worst_case else []
    specs += [SolveSpec(Method.PC, order=o, reduce=reduce) for o in orders]
    specs += [SolveSpec(Method.MC, samples=s, repeat=k, seed=mc_seed(s, k), reduce=reduce)
              for s in sizes for k in range(repeats)]
    return specs


def solve_one(model: UncertainModel, spec: SolveSpec) -> dict[str, Any]:
    """Solve one design of the sweep and return its row of the log.

    A design that cannot be posed, or any error in the solver, becomes a row
    with status ``error`` and the message in ``reason``: a sweep never stops at
    one solve.

    Parameters
    ----------
    model
        The uncertain model.
    spec
        What to solve.

    Returns
    -------
    dict
        One value per :data:`CSV_COLUMNS` entry (None when not applicable).
    """
    row: dict[str, Any] = dict.fromkeys(CSV_COLUMNS)
    row.update(method=spec.method, order=spec.order, samples=spec.samples, repeat=spec.repeat,
               seed=spec.seed, reduce=spec.reduce, model_hash=model.hash,
               worker=f'{socket.gethostname()}:{os.getpid()}')
    # The figure needs the a-priori scenario bound only: no re-solves for support constraints.
    kwargs: dict[str, Any] = {'reduce': spec.reduce, 'objective': Objective.TRACE_Y,
                              'scenario_support': False}
    if spec.method == Method.PC:
        kwargs['order'] = spec.order
    elif spec.method == Method.MC:
        kwargs.update(samples=spec.samples, seed=spec.seed)
    t0 = time.perf_counter()
    try:
        r = synthesize(model, spec.method, **kwargs)
    except (PcRobustError, ArithmeticError, np.linalg.LinAlgError) as exc:
        row.update(status=Status.ERROR, reason=f'{type(exc).__name__}: {exc}',
                   wall_time_s=time.perf_counter() - t0)
        return row
    row['wall_time_s'] = time.perf_counter() - t0
    b = r.blocks
    v = r.verification
    bounds = r.certified_region.bounds
    row.update(
        lmi_size=b.lmi_size, n_variables=r.n_variables, points=b.points,
        hull_vertices=b.hull_vertices, status=r.status, trace_y=r.trace_y,
        p_norm=r.p_norm, trace_p=None if r.P is None else float(np.trace(r.P)),
        certified_mass=r.certified_mass,
        certified_bounds=None if bounds is None else json.dumps([[float(x) for x in lh]
                                                                 for lh in bounds]),
        worst_case_gap=r.worst_case_gap, scenario_epsilon=r.scenario_epsilon,
        max_real_eig=v.max_real_eig, robustly_stable=v.robustly_stable,
        solver=r.solver, solve_time_s=r.solve_time_s, reason=r.reason)
    return normalise(row)


def normalise(row: dict[str, Any]) -> dict[str, Any]:
    """Return the row with plain Python values, exactly as reading it back from CSV gives."""
    out: dict[str, Any] = {}
    for k in CSV_COLUMNS:
        v = row.get(k)
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            out[k] = None
        elif k in _INT:
            out[k] = int(v)
        elif k in _FLOAT:
            out[k] = float(v)
        elif k in _BOOL:
            out[k] = bool(v)
        else:
            out[k] = str(v)
    return out
