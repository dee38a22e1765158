"""Batch simulation: exact discretisation against an independent ODE solver, stability
verdicts, divergence handling, and the cost integral against its closed form."""

import math

import numpy as np
import pytest
from models import flat_model
from scipy.integrate import solve_ivp

from pc_robust_ros.core.cost import cost_integral
from pc_robust_ros.core.discretize import closed_loop, discretize
from pc_robust_ros.core.draws import draw_deltas, draw_initial_states
from pc_robust_ros.core.errors import ArgumentError
from pc_robust_ros.core.expm import expm_batched
from pc_robust_ros.core.simulate import BatchSimulator, simulate


@pytest.fixture(scope='module')
def gain(f16):
    """The PC design of the F-16 (order 5): stabilising on the whole support of Δ."""
    from pc_robust_ros.core import synthesize

    res = synthesize(f16, 'pc', order=5)
    assert res.ok, res.reason
    return res.K


X0 = np.array([1.0, 0.1, -0.05, 0.02, 0.5])
EDGES = np.array([[-1.0], [0.0], [1.0]])  # both ends and the middle of the support


@pytest.mark.parametrize('which', ['designed', 'open_loop'])
def test_exact_steps_match_an_independent_ode_solver(f16, gain, which):
    K = gain if which == 'designed' else np.zeros((f16.m, f16.n))
    dt, steps = 0.01, 300  # 3 s
    res = simulate(f16, K, EDGES, X0, dt, steps)
    Acl = closed_loop(f16, K, EDGES)
    for s in range(len(EDGES)):
        ivp = solve_ivp(lambda _t, x, A=Acl[s]: A @ x, (0.0, res.t[-1]), X0, method='DOP853',
                        t_eval=res.t, rtol=1e-12, atol=1e-12)
        assert ivp.success
        scale = np.abs(ivp.y).max()
        assert np.abs(res.x[:, s, :] - ivp.y.T).max() <= 1e-8 * scale
    assert np.allclose(res.u, res.x @ K.T, rtol=0, atol=1e-12 * np.abs(res.u).max())
    assert res.x.shape == (steps + 1, 3, f16.n) and res.u.shape == (steps + 1, 3, f16.m)
    assert res.t[0] == 0 and math.isclose(res.t[-1], steps * dt)


def test_batched_expm_agrees_with_scipy(rng):
    import scipy.linalg

    for scale in (1e-6, 0.05, 1.0, 8.0, 60.0):
        A = rng.standard_normal((10, 5, 5)) * scale
        ref = np.stack([scipy.linalg.expm(a) for a in A])
        mine = expm_batched(A)
        err = np.abs(mine - ref).max(axis=(1, 2)) / np.abs(ref).max(axis=(1, 2))
        assert err.max() < 1e-12 * max(1.0, scale), scale
    # A defective (Jordan) block, where eigen-decompositions fail: exp(J t) = e^t [[1, t], [0, 1]].
    J = np.array([[[1.0, 1.0], [0.0, 1.0]]]) * 0.5
    np.testing.assert_allclose(expm_batched(J)[0], np.exp(0.5) * np.array([[1, 0.5], [0, 1]]),
                               rtol=1e-15)
    with pytest.raises(ArgumentError, match='square'):
        expm_batched(np.zeros((2, 3, 4)))


def test_designed_gain_is_stable_and_open_loop_is_not(f16, gain, rng):
    deltas = draw_deltas(rng, f16, 200)
    assert deltas.shape == (200, 1) and np.all(np.abs(deltas) <= 1)
    Phi, eig_k = discretize(f16, gain, deltas, 0.01)
    assert Phi.shape == (200, f16.n, f16.n)
    assert np.all(eig_k < 0)
    _, eig_0 = discretize(f16, np.zeros((f16.m, f16.n)), deltas, 0.01)
    assert np.all(eig_0 > 0)
    # Open loop at the nominal Δ = 0: the seed paper's unstable mode at +0.293.
    _, nominal = discretize(f16, np.zeros((f16.m, f16.n)), [[0.0]], 0.01)
    assert nominal[0] == pytest.approx(0.2931, abs=5e-4)

    x0 = draw_initial_states(rng, 200, f16.n, mode='random')
    closed = simulate(f16, gain, deltas, x0, 0.05, 1200)  # 60 s
    assert closed.stable.all() and not closed.diverged.any()
    norms = np.linalg.norm(closed.x, axis=2)
    assert np.all(norms[-1] < 0.1 * norms[0]) and np.all(norms[-1] < norms[600])
    opened = simulate(f16, np.zeros((f16.m, f16.n)), deltas, x0, 0.05, 1200)
    assert not opened.stable.any()
    assert np.all(np.linalg.norm(opened.x[-1], axis=1) > 1e3 * norms[0])


def test_diverging_plants_are_flagged_and_frozen(f16, gain):
    deltas = np.array([[-1.0], [1.0]])
    K = np.zeros((f16.m, f16.n))
    dt, steps = 0.1, 900  # e^(0.28 * 90 s) >> 1e6
    sim = BatchSimulator(f16, K, deltas, X0, dt)
    free = X0.copy()
    states = [sim.x]
    for _ in range(steps):
        x, u = sim.step()
        assert np.all(np.isfinite(x)) and np.all(np.isfinite(u))
        np.testing.assert_allclose(u, x @ K.T)
        states.append(x)
    assert sim.k == steps and sim.t == pytest.approx(steps * dt)
    assert sim.diverged.all()
    X = np.array(states)
    norms = np.linalg.norm(X, axis=2)
    threshold = 1e6 * np.linalg.norm(X0)
    for s in range(2):
        k = sim.diverged_step[s]
        assert 0 < k < steps
        assert np.all(norms[:k, s] <= threshold) and norms[k, s] > threshold
        assert np.all(X[k:, s] == X[k, s])  # frozen at the first state past the threshold
    # The frozen state is what the unfrozen recursion reaches at that step.
    for _ in range(sim.diverged_step[0]):
        free = sim.Phi[0] @ free
    np.testing.assert_allclose(X[sim.diverged_step[0], 0], free, rtol=1e-9)

    # A stable plant beside them is untouched.
    res = simulate(f16, gain, deltas, X0, dt, steps)
    assert not res.diverged.any() and np.all(res.diverged_step == -1)


def test_overflow_never_reaches_the_states():
    # Φ = e^(800) overflows to inf: the first step is already non-finite.
    model = flat_model([['8000.0']], [[1.0]], [[1.0]], [[1.0]])
    res = simulate(model, [[0.0]], [[0.0]], [1.0], dt=0.1, steps=5)
    assert np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.u))
    assert res.diverged.tolist() == [True] and res.diverged_step.tolist() == [1]
    assert np.all(res.x[:, 0, 0] == 1.0)  # frozen at the last finite value, x0
    assert np.isinf(res.cost(model.Q, model.R)[0])


def test_cost_integral_of_a_scalar_loop_matches_the_closed_form():
    a, b, k, q, r, x0 = 0.5, 1.0, -2.0, 2.0, 3.0, 1.5
    model = flat_model([[str(a)]], [[b]], [[q]], [[r]])
    dt, steps = 1e-3, 4000
    res = simulate(model, [[k]], [[0.0]], [x0], dt, steps)
    lam = a + b * k
    T = steps * dt
    exact = (q + r * k * k) * x0 ** 2 * (math.exp(2 * lam * T) - 1) / (2 * lam)
    assert res.max_real_eig[0] == pytest.approx(lam)
    np.testing.assert_allclose(res.x[:, 0, 0], x0 * np.exp(lam * res.t), rtol=1e-12)
    J = res.cost(model.Q, model.R)
    assert J.shape == (1,)
    assert J[0] == pytest.approx(exact, rel=1e-6)  # trapezoid error ~ (λ dt)^2 / 12
    # One plant given as (T, n) gives a scalar; a diverged flag gives inf.
    one = cost_integral(res.t, res.x[:, 0, :], res.u[:, 0, :], model.Q, model.R)
    assert float(one) == pytest.approx(exact, rel=1e-6)
    assert np.isinf(cost_integral(res.t, res.x, res.u, model.Q, model.R, diverged=[True])[0])


def test_initial_states(rng):
    fixed = draw_initial_states(None, 4, 3, mode='fixed', x0=[1.0, 2.0, 3.0])
    assert fixed.shape == (4, 3) and np.all(fixed == [1.0, 2.0, 3.0])
    cov = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 0.0]])  # singular is fine
    a = draw_initial_states(np.random.default_rng(3), 20000, 3, mode='random', cov=cov)
    b = draw_initial_states(np.random.default_rng(3), 20000, 3, mode='random', cov=cov)
    assert np.array_equal(a, b)  # the explicit generator makes it reproducible
    np.testing.assert_allclose(np.cov(a.T), cov, atol=0.05)
    assert np.all(a[:, 2] == 0)
    shifted = draw_initial_states(rng, 10, 3, mode='random', x0=[5.0, 5.0, 5.0], cov=1e-20 * cov)
    np.testing.assert_allclose(shifted, 5.0)
    with pytest.raises(ArgumentError, match='mode'):
        draw_initial_states(rng, 2, 3, mode='uniform')
    with pytest.raises(ArgumentError, match='x0 is required'):
        draw_initial_states(rng, 2, 3)
    with pytest.raises(ArgumentError, match=r'x0 must have shape \(3,\)'):
        draw_initial_states(rng, 2, 3, x0=[1.0, 2.0])
    with pytest.raises(ArgumentError, match='cov must be positive semidefinite'):
        draw_initial_states(rng, 2, 2, mode='random', cov=[[1.0, 0.0], [0.0, -1.0]])
    with pytest.raises(ArgumentError, match='cov must be symmetric'):
        draw_initial_states(rng, 2, 2, mode='random', cov=[[1.0, 0.5], [0.0, 1.0]])
    with pytest.raises(ArgumentError, match='rng'):
        draw_initial_states(None, 2, 2, mode='random')
    with pytest.raises(ArgumentError, match='samples'):
        draw_initial_states(rng, 0, 2, x0=[0.0, 0.0])


def test_inputs_are_validated_naming_the_field(f16, gain):
    good = dict(K=gain, deltas=EDGES, x0=X0, dt=0.01)

    def sim(**kw):
        args = {**good, **kw}
        return BatchSimulator(f16, args['K'], args['deltas'], args['x0'], args['dt'])

    with pytest.raises(ArgumentError, match='K must be 2x5, got 5x2'):
        sim(K=gain.T)
    with pytest.raises(ArgumentError, match=r'deltas must have shape \(S, 1\)'):
        sim(deltas=np.zeros((3, 2)))
    with pytest.raises(ArgumentError, match='deltas has entries that are not finite'):
        sim(deltas=[[np.nan]])
    with pytest.raises(ArgumentError, match=r'x0 must have shape \(5,\)'):
        sim(x0=np.zeros(4))
    with pytest.raises(ArgumentError, match=r'x0 must have shape \(5,\)'):
        sim(x0=np.zeros((2, 5)))
    for dt in (0.0, -0.1, float('inf'), 'fast'):
        with pytest.raises(ArgumentError, match='dt must be'):
            sim(dt=dt)
    with pytest.raises(ArgumentError, match='divergence'):
        BatchSimulator(f16, gain, EDGES, X0, 0.01, divergence=0.5)
    with pytest.raises(ArgumentError, match='steps'):
        simulate(f16, gain, EDGES, X0, 0.01, -1)
    with pytest.raises(ArgumentError, match='u must have shape'):
        cost_integral([0.0, 1.0], np.zeros((2, 3, 5)), np.zeros((2, 2, 2)), f16.Q, f16.R)
    # One x0 per plant is accepted as is.
    per_plant = sim(x0=np.arange(15.0).reshape(3, 5))
    assert np.array_equal(per_plant.x, np.arange(15.0).reshape(3, 5))
