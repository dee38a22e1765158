"""Batch simulation of sample plants under one state-feedback gain.

Each sample plant ``s`` is the closed loop ``x' = (A(Δ_s) + B(Δ_s) K) x`` of the
uncertain model at one parameter sample Δ_s, discretised exactly once per run for
all plants at once (:mod:`pc_robust_ros.core.discretize`), so a step costs one
batched matrix-vector product and carries no integration error,

    x_{k+1} = Φ_s x_k   (continuous gain),   x_{k+1} = Φ_s x_k + Γ_s u_k   (held input).

The inputs ``u = K x`` are recorded with the states so that the cost can be
evaluated offline (:func:`pc_robust_ros.core.cost.cost_integral`).

With a controller sample time ``T > 0`` (a multiple ``N dt`` of the step, see
:func:`pc_robust_ros.core.sampling.hold_steps`) the gain is a sampled controller with
zero-order hold: the state is read at ``t = jT`` and ``u = K x(jT)`` is held until the
next sample. A discrete-time model is stepped at its own period, ``dt = T_m``, with
``u_k = K x_k`` (:func:`pc_robust_ros.core.sampling.check_sampling`). A model that
holds a continuous one (:meth:`~pc_robust_ros.core.model.UncertainModel.held`) is
simulated as that continuous plant.

A plant whose state grows past a threshold is *diverged*: it is flagged, the
step is recorded, and its state is frozen at its last finite value, so that
nothing downstream (messages, logs, plots) ever sees inf or NaN. Diverged
plants are data, not errors.

The parameter samples and initial states are inputs, never drawn inside the
simulator (:mod:`pc_robust_ros.core.draws`).

Examples
--------
>>> rng = np.random.default_rng(1)
>>> deltas = draw_deltas(rng, model, 1000)
>>> x0 = draw_initial_states(rng, 1000, model.n, mode='fixed', x0=np.ones(model.n))
>>> res = simulate(model, K, deltas, x0, dt=0.01, steps=2000)
>>> res.cost(model.Q, model.R)   # one value per plant
>>> held = simulate(model, K, deltas, x0, dt=0.01, steps=2000, sample_time=0.1)  # ZOH
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .checks import check_integer, check_shape
from .cost import cost_integral
from .discretize import check_deltas, discretize, discretize_zoh, sampled_loop_exponents
from .errors import ArgumentError
from .model import UncertainModel
from .sampling import check_dt, check_sampling, discrete_plant

__all__ = ['BatchSimulator', 'SimulationResult', 'simulate']

FloatArray = NDArray[np.float64]

#: Floor of the divergence scale, so that a plant started at the origin still has a
#: finite threshold.
_X0_FLOOR = 1e-12


def _check_x0(x0: Any, samples: int, n: int) -> FloatArray:
    try:
        X = np.asarray(x0, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ArgumentError(f'x0 must be a numeric array of shape ({n},) or ({samples}, {n}): '
                            f'{exc}') from None
    if X.shape == (n,):
        X = np.broadcast_to(X, (samples, n))
    if X.shape != (samples, n):
        raise ArgumentError(f'x0 must have shape ({n},) (one state for every plant) or '
                            f'({samples}, {n}) (one per plant), got {X.shape}')
    if not np.all(np.isfinite(X)):
        raise ArgumentError('x0 has entries that are not finite')
    return np.array(X, dtype=float)


class BatchSimulator:
    """Step ``S`` sample plants ``x_{k+1} = Φ_s x_k`` (or ``Φ_s x_k + Γ_s u_k``) under one gain.

    Parameters
    ----------
    model
        The uncertain model.
    K
        The gain, ``m x n``.
    deltas
        Parameter samples, shape ``(S, d)``.
    x0
        Initial states: shape ``(n,)`` (the same for every plant) or ``(S, n)``.
    dt
        The step, in seconds (> 0).
    divergence
        A plant diverges when ``‖x_s‖ > divergence * max(‖x0_s‖, 1e-12)`` (> 1).
    sample_time
        The controller sample time ``T`` in seconds: 0 (the default) for ``u = K x(t)``
        at all times; ``T > 0``, a multiple of ``dt``, for a sampled controller with
        zero-order hold, ``u(t) = K x(jT)`` for ``jT <= t < (j+1)T``. A discrete-time
        model is stepped at its own period (see :func:`check_sampling`).

    Attributes
    ----------
    K : numpy.ndarray
        The gain, ``m x n``.
    dt : float
        The step, in seconds.
    sample_time : float
        The controller sample time, in seconds (0: continuous).
    hold : int
        Steps per sample, ``T / dt`` (0: continuous).
    samples, n, m : int
        Numbers of plants, states and inputs.
    k : int
        Steps taken so far; the current time is ``t = k * dt``.
    Phi : numpy.ndarray
        The exact one-step transition matrices, ``(S, n, n)``: of the closed loop
        ``expm((A_s + B_s K) dt)`` when continuous, of the plant ``expm(A_s dt)`` when
        sampled (``A_d`` for a discrete-time model).
    Gamma : numpy.ndarray or None
        When sampled, the held input's effect over one step, ``(S, n, m)``
        (:func:`discretize_zoh`; ``B_d`` for a discrete-time model); None when
        continuous.
    max_real_eig : numpy.ndarray
        Per plant, ``(S,)``: the largest real part of the closed-loop eigenvalues when
        continuous; when sampled, the sampled loop's exponent ``ln ρ(Φ_T + Γ_T K) / T``
        (:func:`sampled_loop_exponents`). Negative exactly when the loop is stable.
    diverged : numpy.ndarray
        Per plant, whether it has diverged (bool, ``(S,)``).
    diverged_step : numpy.ndarray
        Per plant, the first step at which it exceeded the threshold, -1 if never.
    threshold : numpy.ndarray
        Per plant, the divergence threshold on ``‖x_s‖``.
    """

    def __init__(self, model: UncertainModel, K: Any, deltas: Any, x0: Any, dt: float,
                 divergence: float = 1e6, sample_time: float = 0.0) -> None:
        self.K = check_shape(K, model.m, model.n, 'K')
        D = check_deltas(model, deltas)
        self.dt = check_dt(dt)
        self.sample_time, self.hold = check_sampling(model, self.dt, sample_time)
        try:
            div = float(divergence)
        except (TypeError, ValueError):
            raise ArgumentError(f'divergence must be a number > 1, got {divergence!r}') from None
        if not (math.isfinite(div) and div > 1):
            raise ArgumentError(f'divergence must be finite and > 1, got {divergence!r}')
        self.samples, self.n, self.m = D.shape[0], model.n, model.m
        self._x = _check_x0(x0, self.samples, self.n)
        self.Gamma: FloatArray | None = None
        if discrete_plant(model):
            # x_{k+1} = A_d x_k + B_d u_k: the model's own step (dt is its period).
            A, B = model.matrices(D)
            self.Phi, self.Gamma = np.array(A, dtype=float), np.array(B, dtype=float)
            self.max_real_eig = sampled_loop_exponents(model, self.K, D, self.sample_time)
            self._hold_input(self._x)
        elif self.hold:
            self.Phi, self.Gamma = discretize_zoh(model, D, self.dt)
            self.max_real_eig = sampled_loop_exponents(model, self.K, D, self.sample_time)
            self._hold_input(self._x)
        else:
            self.Phi, self.max_real_eig = discretize(model, self.K, D, self.dt)
        self.threshold = div * np.maximum(np.linalg.norm(self._x, axis=1), _X0_FLOOR)
        self._threshold_sq = self.threshold ** 2
        self.k = 0
        self.diverged = np.zeros(self.samples, dtype=bool)
        self.diverged_step = np.full(self.samples, -1, dtype=np.int64)

    @property
    def t(self) -> float:
        """Return the current time ``k * dt`` (computed, never accumulated)."""
        return self.k * self.dt

    @property
    def x(self) -> FloatArray:
        """Return a copy of the current states, ``(S, n)``."""
        return self._x.copy()

    @property
    def u(self) -> FloatArray:
        """Return the current inputs, ``(S, m)``: ``K x``, or the held ``K x(jT)`` when sampled."""
        return self._u.copy() if self.hold else self._x @ self.K.T

    def _hold_input(self, x: FloatArray) -> None:
        # A sample instant: read the state, hold u = K x until the next one. Γ u is
        # constant over the hold, so it is formed once per sample, not once per step.
        with np.errstate(over='ignore', invalid='ignore'):
            self._u = x @ self.K.T
            self._gamma_u = np.einsum('sij,sj->si', self.Gamma, self._u)

    def step(self, out: FloatArray | None = None) -> tuple[FloatArray, FloatArray]:
        """Advance every plant by one step and return the new states and inputs.

        Parameters
        ----------
        out
            Optional ``(S, n)`` array to receive the new states (no allocation).

        Returns
        -------
        x : numpy.ndarray
            The states at step ``k`` (after the increment), ``(S, n)``: a fresh array
            (or ``out``) that later steps do not modify.
        u : numpy.ndarray
            The inputs from step ``k`` on, ``(S, m)``: ``K x``; when sampled, the input
            held from the last sample instant ``jT <= k dt`` (recomputed when ``k dt``
            is one). Never modified by later steps.
        """
        x_prev = self._x
        x_new = np.einsum('sij,sj->si', self.Phi, x_prev,
                          out=np.empty_like(x_prev) if out is None else out)
        if self.hold:
            # Exact over the step: the input is constant on it (zero-order hold).
            with np.errstate(over='ignore', invalid='ignore'):
                x_new += self._gamma_u
        self.k += 1
        # Squared norms: one pass, no sqrt; inf and NaN fail the <= test as well.
        sq = np.einsum('si,si->s', x_new, x_new)
        bad = ~(sq <= self._threshold_sq)
        if bad.any() or self.diverged.any():
            newly = bad & ~self.diverged
            self.diverged_step[newly] = self.k
            self.diverged |= newly
            # The first state past the threshold is kept when finite (it shows the
            # divergence); a non-finite one, or any later step, keeps the last value.
            keep = self.diverged & ~(newly & np.isfinite(sq))
            x_new[keep] = x_prev[keep]
        self._x = x_new
        if not self.hold:
            return x_new, x_new @ self.K.T
        if self.k % self.hold == 0:
            self._hold_input(x_new)
        return x_new, self._u


@dataclass(frozen=True)
class SimulationResult:
    """The trajectories of ``S`` sample plants over ``steps`` steps.

    Attributes
    ----------
    t
        Times ``k * dt``, shape ``(steps + 1,)``.
    x
        States, ``(steps + 1, S, n)``; diverged plants hold their frozen value.
    u
        Inputs ``K x``, ``(steps + 1, S, m)``; when sampled, the input held from each
        time on (``K x(jT)`` for ``jT <= t < (j+1)T``).
    diverged
        Per plant, whether it diverged, ``(S,)``.
    diverged_step
        Per plant, the first step past the threshold, -1 if never, ``(S,)``.
    max_real_eig
        Per plant, the largest real part of the closed-loop eigenvalues, ``(S,)``; when
        sampled, the sampled loop's exponent ``ln ρ(Φ_T + Γ_T K) / T``.
    dt
        The step, in seconds.
    K
        The gain simulated, ``m x n``.
    sample_time
        The controller sample time, in seconds (0: continuous).
    """

    t: FloatArray
    x: FloatArray
    u: FloatArray
    diverged: NDArray[np.bool_]
    diverged_step: NDArray[np.int64]
    max_real_eig: FloatArray
    dt: float
    K: FloatArray
    sample_time: float = 0.0

    @property
    def stable(self) -> NDArray[np.bool_]:
        """Return, per plant, whether the closed loop is exponentially stable."""
        return self.max_real_eig < 0

    def cost(self, Q: Any, R: Any) -> FloatArray:
        """Return each plant's ``∫ xᵀQx + uᵀRu dt`` (trapezoid), inf where it diverged.

        A held input's part is summed exactly (see :func:`cost_integral`).
        """
        return cost_integral(self.t, self.x, self.u, Q, R, diverged=self.diverged,
                             held=self.sample_time > 0)


def simulate(model: UncertainModel, K: Any, deltas: Any, x0: Any, dt: float, steps: int,
             divergence: float = 1e6, sample_time: float = 0.0) -> SimulationResult:
    """Simulate ``S`` sample plants under gain ``K`` for ``steps`` exact steps.

    Parameters
    ----------
    model, K, deltas, x0, dt, divergence, sample_time
        As for :class:`BatchSimulator` (``sample_time > 0``: a sampled controller with
        zero-order hold).
    steps
        Number of steps (>= 0); the result holds ``steps + 1`` samples, from ``t = 0``.

    Returns
    -------
    SimulationResult
        States, inputs, divergence flags and the per-plant stability verdict.

    Raises
    ------
    ArgumentError
        If an input has the wrong shape or value, naming the field.
    """
    check_integer(steps, 'steps', 0)
    sim = BatchSimulator(model, K, deltas, x0, dt, divergence=divergence,
                         sample_time=sample_time)
    S, n = sim.samples, sim.n
    x = np.empty((steps + 1, S, n))
    x[0] = sim._x
    if sim.hold:
        u = np.empty((steps + 1, S, sim.m))
        u[0] = sim.u
        for k in range(1, steps + 1):
            u[k] = sim.step(out=x[k])[1]
    else:
        for k in range(1, steps + 1):
            sim.step(out=x[k])
        u = x @ sim.K.T
    return SimulationResult(
        t=np.arange(steps + 1) * sim.dt, x=x, u=u, diverged=sim.diverged.copy(),
        diverged_step=sim.diverged_step.copy(), max_real_eig=sim.max_real_eig,
        dt=sim.dt, K=sim.K.copy(), sample_time=sim.sample_time)
