"""Scenario bounds for Monte-Carlo designs: before the solve, and after it.

A Monte-Carlo design is a scenario program: one convex constraint (the LMI) per
sampled plant, N of them, in ζ decision variables (Y and W: ζ = n(n+1)/2 + mn).
Its solution violates the LMI of a new plant with some probability V; scenario
theory bounds V with confidence 1 - β.

**A priori** (Campi & Garatti 2008, "The exact feasibility of randomized solutions
of uncertain convex programs"): a convex scenario program has at most ζ support
constraints, and then P^N{V > ε} <= Σ_{i<ζ} C(N, i) ε^i (1 - ε)^(N-i), the
binomial tail P(Bin(N, ε) <= ζ - 1). The bound ε is the root of
``P(Bin(N, ε) <= ζ - 1) = β`` (``scipy.special.bdtr``); it depends on ζ, N and β only.

**A posteriori, "wait and judge"** (Campi & Garatti 2018, "Wait-and-judge scenario
optimization"): with s* the number of support constraints the solve actually has,
P^N{V > ε(s*)} <= β, where ε(ζ) = 1 and, for k < ζ, ε(k) = 1 - t(k) with t(k)
the one root in (0, 1) of

    β/(N + 1) Σ_{m=k}^{N} C(m, k) t^(m-k) - C(N, k) t^(N-k) = 0.

The sum is a negative-binomial probability in disguise. The chance that the
(k+1)-th success of trials with success probability ε = 1 - t comes at trial
m + 1 is C(m, k) ε^(k+1) t^(m-k); summed over m = k..N it is the chance of at
least k + 1 successes in N + 1 trials. So Σ_{m=k}^{N} C(m, k) t^(m-k) =
P(Bin(N+1, ε) >= k+1) / ε^(k+1), and since (N + 1) C(N, k) = (k + 1) C(N+1, k+1),
the equation reads

    β P(Bin(N+1, ε) >= k+1) = (k + 1) P(Bin(N+1, ε) = k+1),

which is solved here in logarithms (the tail by ``scipy.special.bdtrc``, the pmf by
``gammaln``), stable for N up to millions. Its left side over its right grows from β/(k + 1) < 1 at
ε → 0 to infinity at ε → 1.

**Counting support constraints.** A sample is a support constraint when removing
it changes the solution. Only the vertices of the samples' hull can be one (the
LMI at the others is implied, docs/numerics.md §7), and only those whose block is
active (a nonzero dual multiplier): the count re-solves the design without each
such candidate, over the hull of the remaining samples, and counts those whose
removal raises the optimum by more than :data:`SUPPORT_RTOL`; a compression set
found first on small subsets leaves few such solves (:func:`support_constraints`).
Beyond :data:`SUPPORT_MAX` samples in it, it counts all of them, an upper bound
(every support constraint lies in every compression set), for which the bound still
holds since ε(k) grows with k.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import scipy.special as sc

from .errors import ArgumentError, DesignError
from .problem import Problem
from .region import reduce_points
from .theorems import Solved

__all__ = ['scenario_epsilon', 'wait_and_judge_epsilon', 'samples_for', 'support_constraints',
           'scenario_bounds', 'SupportCount', 'SUPPORT_RTOL', 'SUPPORT_MAX']

#: A removed sample is a support constraint when the optimum rises by more than this
#: (relative); the solvers answer to about 1e-8 (docs/numerics.md §3).
SUPPORT_RTOL = 1e-6
#: Compression-set samples re-solved at most; beyond, all of them are counted.
SUPPORT_MAX = 64


def _check_beta(beta: float) -> None:
    if not 0 < beta < 1:
        raise DesignError(f'scenario_beta must be in (0, 1), got {beta}')


def scenario_epsilon(zeta: int, samples: int, beta: float) -> float:
    """Return the a-priori violation bound of a convex scenario program (Campi & Garatti 2008).

    The smallest ε with ``P(Bin(samples, ε) <= zeta - 1) <= beta``: with confidence
    1 - beta, the solution violates the constraint of a new scenario with
    probability at most ε.

    Returns
    -------
    float
        ε in (0, 1]; 1.0 when ``samples <= zeta`` (no guarantee).
    """
    _check_beta(beta)
    if samples <= zeta:
        return 1.0
    from scipy.optimize import brentq  # where it is used: see core/region.py

    f = lambda eps: float(sc.bdtr(zeta - 1, samples, eps)) - beta  # noqa: E731
    return float(brentq(f, 1e-15, 1.0 - 1e-15, xtol=1e-14, rtol=1e-12))


def wait_and_judge_epsilon(support: int, zeta: int, samples: int, beta: float) -> float:
    """Return the a-posteriori bound ε(k) for k support constraints (Campi & Garatti 2018).

    Parameters
    ----------
    support
        k, the number of support constraints the solution has.
    zeta
        The number of decision variables (ε(k) = 1 for k >= zeta).
    samples
        N, the number of scenarios.
    beta
        The confidence parameter: the bound holds with probability >= 1 - beta.

    Returns
    -------
    float
        ε(k) in (0, 1], the root of β P(Bin(N+1, ε) >= k+1) = (k+1) P(Bin(N+1, ε) = k+1)
        (module docstring).
    """
    _check_beta(beta)
    k, N = int(support), int(samples)
    if k < 0:
        raise ArgumentError(f'support must be >= 0, got {support}')
    if k >= zeta or k >= N:
        return 1.0
    log_lhs0 = math.log(beta) - math.log(k + 1)

    def f(eps: float) -> float:
        return log_lhs0 + _log_sf(k, N + 1, eps) - _log_pmf(k + 1, N + 1, eps)

    from scipy.optimize import brentq

    lo, hi = 1e-300, 1.0 - 1e-16
    if f(hi) <= 0:
        return 1.0
    # Bracket in log ε first: the root can be far below 1 / N for tiny β.
    return float(brentq(f, max(lo, _lower_bracket(f)), hi, xtol=1e-300, rtol=1e-13,
                        maxiter=500))


def _log_sf(k: int, n: int, p: float) -> float:
    # log P(Bin(n, p) > k)
    with np.errstate(divide='ignore'):
        return float(np.log(sc.bdtrc(k, n, p)))


def _log_pmf(k: int, n: int, p: float) -> float:
    # log P(Bin(n, p) = k), in logarithms throughout
    return float(sc.gammaln(n + 1) - sc.gammaln(k + 1) - sc.gammaln(n - k + 1)
                 + sc.xlogy(k, p) + sc.xlog1py(n - k, -p))


def _lower_bracket(f: Any) -> float:
    eps = 0.5
    while f(eps) > 0 and eps > 1e-300:
        eps *= 1e-3
    return eps


def samples_for(epsilon: float, zeta: int, beta: float, support: int | None = None,
                limit: int = 100_000_000) -> int:
    """Return the least N whose scenario bound is at most ``epsilon``.

    A priori (``support`` None): :func:`scenario_epsilon`; a posteriori for a solution
    with ``support`` support constraints: :func:`wait_and_judge_epsilon`. Both fall
    as N grows, so N is found by doubling and bisection.

    Raises
    ------
    ArgumentError
        When ``epsilon`` is not in (0, 1), or no N up to ``limit`` reaches it.
    """
    if not 0 < epsilon < 1:
        raise ArgumentError(f'epsilon must be in (0, 1), got {epsilon!r}')

    def bound(n: int) -> float:
        return (scenario_epsilon(zeta, n, beta) if support is None else
                wait_and_judge_epsilon(support, zeta, n, beta))

    lo, hi = max(zeta if support is None else support, 1), max(2 * zeta, 2)
    while bound(hi) > epsilon:
        lo, hi = hi, 2 * hi
        if hi > limit:
            raise ArgumentError(f'no sample size up to {limit} gives epsilon {epsilon:g}')
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if bound(mid) > epsilon else (lo, mid)
    return hi


@dataclass(frozen=True)
class SupportCount:
    """The support constraints of a scenario solution.

    Attributes
    ----------
    count
        The number found (an upper bound when ``exact`` is False).
    candidates
        Active hull vertices examined.
    exact
        Whether each candidate was re-solved without.
    how
        One line for the report.
    """

    count: int
    candidates: int
    exact: bool
    how: str


def _sample_indices(problem: Problem) -> list[int]:
    """Return, for each imposed point (a hull vertex), its index among all samples."""
    assert problem.points is not None and problem.all_points is not None
    g_all = problem.all_points.g
    out = []
    for row in problem.points.g:
        hits = np.flatnonzero(np.all(g_all == row, axis=1))
        out.append(int(hits[0]))
    return out


def support_constraints(problem: Problem, solved: Solved,
                        resolve: Callable[[Problem], Solved]) -> SupportCount:
    """Count the support constraints of a block-wise scenario solution (module docstring).

    ``resolve`` solves the same design on other points (the caller knows how). With v
    the optimum (a maximum) and v(S) that on a set S of samples, v(S) >= v(T) for
    S ⊆ T, and sample j supports the solution when v(all without j) > v (by more than
    :data:`SUPPORT_RTOL`). Two steps keep the solves on the whole set few:

    1. a compression set C: the shortest prefix of the candidates, in decreasing dual
       weight, with v(C) = v (doubling, then bisection on its length). A sample
       outside C is no support constraint, since C ⊆ all without j gives
       v(all without j) <= v(C) = v;
    2. for j in C, v(C without j) = v shows j is none either (the same inclusion);
       only the others are re-solved on all samples without j, as the definition asks.
    """
    att = solved.attempt
    pts = problem.points
    assert pts is not None and problem.all_points is not None and att.outcome.x is not None
    idx = _sample_indices(problem)
    z = att.outcome.z
    block = att.program.sdp.groups[0]
    if z is not None and z[0].shape[0] == pts.count:
        weight = np.trace(z[0], axis1=1, axis2=2)
        active = [j for j in range(pts.count) if weight[j] > 1e-9 * max(weight.max(), 1e-300)]
        active.sort(key=lambda j: -weight[j])
        why = 'active hull vertices (nonzero dual)'
    else:
        lam = np.linalg.eigvalsh(block.value(att.outcome.x)).max(axis=1)
        scale = max(float(np.abs(lam).max()), 1e-300)
        active = [j for j in range(pts.count) if lam[j] >= -1e-6 * scale]
        active.sort(key=lambda j: -lam[j])
        why = 'hull vertices whose block is active (no duals from the solver)'
    value = -float(att.outcome.objective)
    limit = value + SUPPORT_RTOL * abs(value)
    solves = [0, 0]  # on subsets, on all samples without one

    def optimum(samples: list[int], whole: bool) -> float | None:
        """Return v on these samples (indices among all), None when the solve fails."""
        solves[whole] += 1
        rest = problem.all_points.take(np.array(sorted(samples)))  # type: ignore[union-attr]
        reduced, info = reduce_points(rest)
        again = resolve(replace(problem, points=reduced, all_points=rest, reduction=info))
        return -float(again.attempt.outcome.objective) if again.attempt.ok else None

    def compresses(k: int) -> bool:
        if k == len(active):
            return True  # the inactive blocks do not bind (the solver's duals say so)
        v = optimum([idx[j] for j in active[:k]], False)
        return v is not None and v <= limit

    if not active:
        return SupportCount(0, 0, True, f'no {why}')
    lo, hi = 0, 1  # compresses(lo) is False (or lo = 0)
    while not compresses(hi):
        lo, hi = hi, min(2 * hi, len(active))
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if compresses(mid) else (mid, hi)
    kept = active[:hi]
    if len(kept) > SUPPORT_MAX:
        return SupportCount(len(kept), len(active), False,
                            f'a compression set of {len(kept)} of the {len(active)} {why}, '
                            f'more than {SUPPORT_MAX} to re-solve: counted all of it (an upper '
                            'bound)')
    count = 0
    everyone = list(range(problem.all_points.count))
    for j in kept:
        if len(kept) > 1:
            v = optimum([idx[i] for i in kept if i != j], False)
            if v is not None and v <= limit:
                continue
        without = [i for i in everyone if i != idx[j]]
        v = optimum(without, True)
        if v is None or v > limit:  # a failed solve without it: the design changes
            count += 1
    return SupportCount(count, len(active), True,
                        f'{len(active)} {why}, a compression set of {len(kept)} of them; '
                        f'{solves[0]} solves on subsets and {solves[1]} on all samples but '
                        f'one: {count} changed the optimum by more than {SUPPORT_RTOL:g} '
                        '(relative)')


def scenario_bounds(zeta: int, samples: int, beta: float, support: SupportCount | None,
                    why_not: str = '') -> dict[str, Any]:
    """Return both scenario bounds of a Monte-Carlo design, for its report."""
    out: dict[str, Any] = {
        'beta': beta, 'samples': samples, 'decision_variables': zeta,
        'a_priori_epsilon': scenario_epsilon(zeta, samples, beta),
        'a_priori': 'Campi & Garatti 2008: P(Bin(N, eps) <= zeta - 1) = beta',
    }
    if support is None:
        out.update(support_constraints=None, a_posteriori_epsilon=None,
                   a_posteriori=f'not computed: {why_not}')
        return out
    out.update(support_constraints=support.count, support_candidates=support.candidates,
               support_count_exact=support.exact, support_method=support.how,
               a_posteriori_epsilon=wait_and_judge_epsilon(support.count, zeta, samples, beta),
               a_posteriori='Campi & Garatti 2018 (wait and judge), from the support '
                            'constraints found')
    return out
