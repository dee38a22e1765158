"""The cost-risk curve: the best certified cost for each probability of violation ε.

For ε on a log grid from 0.3 to 1e-4 (:data:`EPSILONS`), each design that can
answer "certified but for a probability ε" is solved, with each objective (max
tr Y, min tr P):

``coverage``
    the coverage design of c = 1 - ε (:func:`~pc_robust_ros.core.coverage_lqr`):
    the best box of mass 1 - ε, a deterministic certificate on a set of that mass;
``pc``
    PC by order, each at ε = 1 - its hull mass (its extreme Gauss nodes' box);
``mc_a_priori``
    Monte Carlo with the least S whose a-priori scenario bound (Campi & Garatti
    2008) is ε, at confidence 1 - β;
``mc_wait_and_judge``
    Monte Carlo with the least S whose wait-and-judge bound (Campi & Garatti 2018)
    is ε for the support constraints the solve has (S grows until the count found
    agrees with the one assumed);
``worst_case``
    the vertex design on the whole support (ε = 0), where it is bounded.

The MC points bound the probability that a new plant violates the LMI, with
confidence 1 - β; coverage and PC certify a set of mass 1 - ε outright.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from pc_robust_ros.core import SynthesisError, UncertainModel, coverage_lqr, synthesize
from pc_robust_ros.core.boxes import used_parameters
from pc_robust_ros.core.coverage import pc_order_for
from pc_robust_ros.core.names import Objective
from pc_robust_ros.core.scenario import samples_for, wait_and_judge_epsilon

__all__ = ['EPSILONS', 'TRADEOFF_COLUMNS', 'SERIES', 'tradeoff_rows', 'MAX_ORDER']

#: ε of the curve: 15 points, log-spaced from 0.3 to 1e-4.
EPSILONS = tuple(float(e) for e in np.logspace(math.log10(0.3), -4, 15))
#: Highest PC order of the curve (the order setting's limit).
MAX_ORDER = 60
#: The series, in the order of the plot's legend.
SERIES = ('coverage', 'pc', 'mc_a_priori', 'mc_wait_and_judge', 'worst_case')
#: The columns of the CSV, one row per design.
TRADEOFF_COLUMNS = ('density', 'series', 'objective', 'epsilon_target', 'epsilon', 'mass',
                    'order', 'samples', 'support_constraints', 'status', 'trace_y', 'trace_p',
                    'bounds', 'solve_time_s')

def _zeta(model: UncertainModel) -> int:
    """Return the number of scenario decision variables of Theorem 3 (Y and W)."""
    return model.n * (model.n + 1) // 2 + model.m * model.n


def _row(density: str, series: str, objective: Objective, r: Any, **extra: Any
         ) -> dict[str, Any]:
    row = dict.fromkeys(TRADEOFF_COLUMNS)
    row.update(density=density, series=series, objective=objective.value,
               status=str(r.status), trace_y=r.trace_y,
               trace_p=None if r.P is None else float(np.trace(r.P)),
               solve_time_s=r.solve_time_s)
    bounds = r.certified_region.bounds
    row['bounds'] = None if bounds is None else [list(b) for b in bounds]
    row.update(extra)
    return row


def _mc_wait_and_judge(model: UncertainModel, eps: float, beta: float, objective: Objective,
                       seed: int) -> tuple[Any, int, int]:
    """Return the MC design whose wait-and-judge bound is eps, its S and support count."""
    zeta, support = _zeta(model), 1
    for _ in range(6):
        S = samples_for(eps, zeta, beta, support)
        r = synthesize(model, 'mc', samples=S, seed=seed, objective=objective,
                       scenario_beta=beta, verify=False, worst_case_reference=False)
        found = None if r.scenario is None else r.scenario.support_constraints
        if not r.ok or found is None or found <= support:
            return r, S, support if found is None else found
        support = found
    return r, S, support


def tradeoff_rows(model: UncertainModel, density: str = '', *,
                  epsilons: Iterable[float] = EPSILONS, beta: float = 1e-6, seed: int = 0,
                  objectives: Iterable[str] = ('trace_y', 'trace_p'),
                  progress: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """Return the curve's designs, one row per design (:data:`TRADEOFF_COLUMNS`).

    Parameters
    ----------
    model
        The uncertain model.
    density
        A label for the rows (the density the model was given).
    epsilons
        The grid of ε.
    beta
        The confidence parameter of the MC scenario bounds.
    seed
        The seed of the MC samples.
    objectives
        ``trace_y`` (max tr Y) and/or ``trace_p`` (min tr P).
    progress
        Called with one line per series done.
    """
    eps_grid = sorted({float(e) for e in epsilons}, reverse=True)
    say = progress or (lambda _line: None)
    rows: list[dict[str, Any]] = []
    zeta = _zeta(model)
    used = used_parameters(model)
    for name in objectives:
        objective = Objective(name)
        for eps in eps_grid:
            r = coverage_lqr(model, 1.0 - eps, objective=objective.value, verify=False,
                             worst_case_reference=False, compare=False)
            rows.append(_row(density, 'coverage', objective, r, epsilon_target=eps,
                             epsilon=None if r.certified_mass is None else
                             1.0 - r.certified_mass, mass=r.certified_mass))
        say(f'{density or "model"} {objective}: coverage at {len(eps_grid)} values of epsilon')
        last = pc_order_for(model, 1.0 - min(eps_grid), MAX_ORDER)
        top = MAX_ORDER if last is None else last[0]
        for order in range(1, top + 1):
            r = synthesize(model, 'pc', order=order, objective=objective,
                           truncation='tensor' if len(used) > 1 else 'total', verify=False,
                           worst_case_reference=False)
            mass = r.certified_mass
            rows.append(_row(density, 'pc', objective, r, order=order, mass=mass,
                             epsilon=None if mass is None else 1.0 - mass))
        say(f'{density or "model"} {objective}: PC orders 1-{top}')
        for eps in eps_grid:
            S = samples_for(eps, zeta, beta)
            r = synthesize(model, 'mc', samples=S, seed=seed, objective=objective,
                           scenario_beta=beta, verify=False, worst_case_reference=False,
                           scenario_support=False)
            rows.append(_row(density, 'mc_a_priori', objective, r, epsilon_target=eps,
                             epsilon=r.scenario_epsilon, samples=S, mass=r.certified_mass))
            r, S, k = _mc_wait_and_judge(model, eps, beta, objective, seed)
            rows.append(_row(density, 'mc_wait_and_judge', objective, r, epsilon_target=eps,
                             epsilon=wait_and_judge_epsilon(k, zeta, S, beta), samples=S,
                             support_constraints=k, mass=r.certified_mass))
        say(f'{density or "model"} {objective}: MC, a priori and wait and judge')
        if model.bounded:
            try:
                r = synthesize(model, 'worst_case', objective=objective, verify=False,
                               worst_case_reference=False)
            except SynthesisError:
                continue
            rows.append(_row(density, 'worst_case', objective, r, epsilon=0.0, mass=1.0))
    return rows
