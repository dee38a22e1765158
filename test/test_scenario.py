"""Scenario bounds of Monte-Carlo designs, against scipy.stats.binom and their own equations.

The a-priori bound solves ``P(Bin(N, ε) <= ζ - 1) = β`` (Campi & Garatti 2008); the
wait-and-judge bound ε(k) = 1 - t(k) solves the polynomial equation of Campi &
Garatti 2018, which the package rewrites in binomial terms: here it is solved as
written, by bisection in plain Python.
"""

import math

import numpy as np
import pytest
from models import two_parameter_f16
from scipy.stats import binom

from pc_robust_ros.core import mc_lqr
from pc_robust_ros.core.errors import DesignError
from pc_robust_ros.core.scenario import scenario_epsilon, wait_and_judge_epsilon


@pytest.mark.parametrize('zeta,N,beta', [(25, 200, 1e-6), (25, 2000, 1e-6), (3, 50, 0.01),
                                          (1, 10, 0.5)])
def test_a_priori_bound_is_the_binomial_tail(zeta, N, beta):
    eps = scenario_epsilon(zeta, N, beta)
    assert binom.cdf(zeta - 1, N, eps) == pytest.approx(beta, rel=1e-8)
    assert binom.cdf(zeta - 1, N, eps * (1 - 1e-6)) > beta


def test_the_documented_a_priori_values():
    """docs/numerics.md §7: ζ = 25, β = 1e-6."""
    got = [round(scenario_epsilon(25, S, 1e-6), 3) for S in (50, 200, 500, 1000, 2000)]
    assert got == [0.793, 0.259, 0.109, 0.055, 0.028]
    assert scenario_epsilon(25, 25, 1e-6) == 1.0


def _wait_and_judge_as_written(k, N, beta):
    """The root t in (0, 1) of β/(N+1) Σ_{m=k}^{N} C(m,k) t^(m-k) - C(N,k) t^(N-k) = 0."""
    def f(t):
        s = sum(math.comb(m, k) * t ** (m - k) for m in range(k, N + 1))
        return beta / (N + 1) * s - math.comb(N, k) * t ** (N - k)

    lo, hi = 1e-12, 1 - 1e-15  # f(lo) > 0 > f(hi)
    assert f(lo) > 0 and f(hi) < 0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) > 0 else (lo, mid)
    return 1 - 0.5 * (lo + hi)


@pytest.mark.parametrize('k,N,beta', [(0, 200, 1e-6), (2, 200, 1e-6), (10, 200, 1e-6),
                                       (2, 50, 1e-3), (5, 500, 1e-2), (2, 1000, 1e-6)])
def test_wait_and_judge_solves_its_defining_equation(k, N, beta):
    eps = wait_and_judge_epsilon(k, 25, N, beta)
    assert eps == pytest.approx(_wait_and_judge_as_written(k, N, beta), rel=1e-9)


def test_wait_and_judge_is_monotone_and_below_the_a_priori_bound():
    eps = [wait_and_judge_epsilon(k, 25, 200, 1e-6) for k in range(26)]
    assert all(a < b for a, b in zip(eps, eps[1:], strict=False))
    assert eps[25] == 1.0
    assert eps[2] < scenario_epsilon(25, 200, 1e-6) / 2
    # Two support constraints and β = 1e-6: ε(2) = 0.1065 at S = 200, 0.01117 at S = 2000.
    assert eps[2] == pytest.approx(0.10651, abs=1e-5)
    assert wait_and_judge_epsilon(2, 25, 2000, 1e-6) == pytest.approx(0.011169, abs=1e-6)


def test_a_bad_beta_is_refused():
    with pytest.raises(DesignError, match=r'^scenario_beta must be in \(0, 1\), got 0'):
        wait_and_judge_epsilon(2, 25, 200, 0)


def test_mc_design_reports_both_bounds(f16):
    r = mc_lqr(f16, samples=200)
    s = r.scenario
    assert s.beta == 1e-6 and s.samples == 200 and s.decision_variables == 25
    assert s.a_priori_epsilon == r.scenario_epsilon == pytest.approx(0.2593, abs=1e-4)
    # One parameter: the two end samples are the only hull vertices, and both support.
    assert r.blocks.hull_vertices == 2
    assert (s.support_constraints, s.support_candidates, s.support_count_exact) == \
        (2, 2, True)
    assert s.a_posteriori_epsilon == pytest.approx(
        wait_and_judge_epsilon(2, 25, 200, 1e-6), rel=1e-12)


def test_support_constraints_of_a_two_parameter_design(f16):
    r = mc_lqr(two_parameter_f16(f16), samples=80, seed=3)
    s = r.scenario
    assert 1 <= s.support_constraints <= s.support_candidates <= r.blocks.hull_vertices
    assert s.support_count_exact
    assert s.a_posteriori_epsilon < s.a_priori_epsilon


def _count_by_definition(model, samples, seed):
    """Re-solve the MC design without each sample in turn; count the optimum's rises."""
    from dataclasses import replace

    from pc_robust_ros.core.names import Method, Objective
    from pc_robust_ros.core.problem import pose
    from pc_robust_ros.core.region import reduce_points
    from pc_robust_ros.core.scenario import SUPPORT_RTOL
    from pc_robust_ros.core.theorems import optimal_gain

    problem = pose(model, Method.MC, samples=samples, seed=seed)
    value = -optimal_gain(model, problem, Objective.TRACE_Y, 0.0, 'auto').attempt.outcome.objective
    count = 0
    for j in range(samples):
        rest = problem.all_points.take(np.array([i for i in range(samples) if i != j]))
        reduced, info = reduce_points(rest)
        without = replace(problem, points=reduced, all_points=rest, reduction=info)
        att = optimal_gain(model, without, Objective.TRACE_Y, 0.0, 'auto').attempt
        count += (not att.ok) or -att.outcome.objective > value + SUPPORT_RTOL * abs(value)
    return count


@pytest.mark.parametrize('case', ['two parameters', 'held at 0.4 s'])
def test_the_support_count_is_the_definitions(f16, case):
    """The compression set spares solves, not support constraints: every sample re-solved."""
    model, samples, seed = ((two_parameter_f16(f16), 60, 3) if case == 'two parameters' else
                            (f16.held(0.4), 12, 0))
    r = mc_lqr(model, samples=samples, seed=seed, verify=False, worst_case_reference=False)
    s = r.scenario
    assert s.support_count_exact
    assert s.support_constraints == _count_by_definition(model, samples, seed)


def test_the_count_can_be_skipped(f16):
    r = mc_lqr(f16, samples=200, scenario_support=False)
    assert r.scenario.support_constraints is None
    assert r.scenario.a_posteriori == 'not computed: scenario_support is false'
    assert np.isfinite(r.scenario.a_priori_epsilon)


@pytest.mark.parametrize('support', [None, 0, 2, 10])
def test_samples_for_is_the_least_size_that_reaches_epsilon(support):
    from pc_robust_ros.core.scenario import samples_for

    def bound(n):
        return (scenario_epsilon(25, n, 1e-6) if support is None else
                wait_and_judge_epsilon(support, 25, n, 1e-6))

    for eps in (0.3, 0.05, 1e-3):
        n = samples_for(eps, 25, 1e-6, support)
        assert bound(n) <= eps < bound(n - 1)
