"""Batch simulation of sample plants under one state-feedback gain.

Each sample plant ``s`` is the closed loop ``x' = (A(Δ_s) + B(Δ_s) K) x`` of the
uncertain model at one parameter sample Δ_s. The loop is discretised exactly,

    Φ_s = expm((A_s + B_s K) dt),   x_{k+1} = Φ_s x_k,

once per run and for all plants at once, so a step costs one batched
matrix-vector product and carries no integration error. The inputs ``u = K x``
are recorded with the states so that the cost ``∫ xᵀQx + uᵀRu dt`` can be
evaluated offline (:func:`cost_integral`).

With a controller sample time ``T > 0`` (a multiple ``N dt`` of the step, see
:func:`hold_steps`) the gain is a sampled controller with zero-order hold: the
state is read at ``t = jT``, ``u = K x(jT)`` is held until the next sample, and the
continuous plant is integrated exactly between steps with the input held,

    [Φ_s Γ_s] = the first n rows of expm([[A_s, B_s], [0, 0]] dt),
    x_{k+1} = Φ_s x_k + Γ_s u_k,

so a sampled run carries no integration error either (:func:`discretize_zoh`).
A discrete-time model (``model.sample_time`` T_m > 0, A and B being A_d and B_d)
has no behaviour between its samples: it is stepped at its own period, ``dt = T_m``,
with ``u_k = K x_k`` (:func:`check_sampling`). A model that holds a continuous one
(:meth:`~pc_robust_ros.core.model.UncertainModel.held`) is simulated as that
continuous plant.

A plant whose state grows past a threshold is *diverged*: it is flagged, the
step is recorded, and its state is frozen at its last finite value, so that
nothing downstream (messages, logs, plots) ever sees inf or NaN. Diverged
plants are data, not errors.

The parameter samples and initial states are inputs, never drawn inside the
simulator: a caller that compares gains draws them once
(:func:`draw_deltas`, :func:`draw_initial_states`) and reuses them for every
gain (common random numbers), so that the gains are compared on the same plants.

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

from .expm import expm_batched
from .model import UncertainModel, check_shape
from .zoh import zoh

__all__ = [
    'BatchSimulator',
    'SimulationResult',
    'check_sampling',
    'closed_loop',
    'cost_integral',
    'discretize',
    'discretize_zoh',
    'draw_deltas',
    'draw_initial_states',
    'expm_batched',
    'hold_steps',
    'sampled_loop_exponents',
    'simulate',
]

FloatArray = NDArray[np.float64]

# numpy < 2 names it trapz.
_trapezoid = getattr(np, 'trapezoid', None) or np.trapz

#: Floor of the divergence scale, so that a plant started at the origin still has a
#: finite threshold.
_X0_FLOOR = 1e-12

#: Relative tolerance of "the sample time is a whole number of steps" (rounding of
#: decimal inputs such as 0.3 / 0.1).
SAMPLE_TIME_RTOL = 1e-9


def _check_deltas(model: UncertainModel, deltas: Any) -> FloatArray:
    try:
        D = np.asarray(deltas, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'deltas must be a numeric array of shape (S, {model.d}): {exc}') from None
    if D.ndim == 1 and model.d == 1:
        D = D[:, None]
    if D.ndim != 2 or D.shape[1] != model.d or D.shape[0] < 1:
        raise ValueError(f'deltas must have shape (S, {model.d}) with S >= 1 '
                         f'(one row per plant, one column per parameter '
                         f'{", ".join(model.names)}), got {D.shape}')
    if not np.all(np.isfinite(D)):
        raise ValueError('deltas has entries that are not finite')
    return D


def _check_x0(x0: Any, samples: int, n: int) -> FloatArray:
    try:
        X = np.asarray(x0, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'x0 must be a numeric array of shape ({n},) or ({samples}, {n}): '
                         f'{exc}') from None
    if X.shape == (n,):
        X = np.broadcast_to(X, (samples, n))
    if X.shape != (samples, n):
        raise ValueError(f'x0 must have shape ({n},) (one state for every plant) or '
                         f'({samples}, {n}) (one per plant), got {X.shape}')
    if not np.all(np.isfinite(X)):
        raise ValueError('x0 has entries that are not finite')
    return np.array(X, dtype=float)


def _check_dt(dt: Any) -> float:
    try:
        h = float(dt)
    except (TypeError, ValueError):
        raise ValueError(f'dt must be a number of seconds, got {dt!r}') from None
    if not (math.isfinite(h) and h > 0):
        raise ValueError(f'dt must be finite and > 0, got {dt!r}')
    return h


def hold_steps(sample_time: float, dt: float) -> int:
    """Return the number of steps ``N = T / dt`` a sampled input is held (0: continuous).

    Parameters
    ----------
    sample_time
        The controller sample time ``T`` in seconds; 0 for a continuous controller.
    dt
        The simulation step in seconds (> 0).

    Returns
    -------
    int
        ``N >= 1`` with ``|T - N dt| <= 1e-9 T``, or 0 when ``T = 0``.

    Raises
    ------
    ValueError
        If ``T`` is negative or not finite, or not a whole multiple of ``dt``, naming
        both: ``controller sample time 0.25 s is not a multiple of dt 0.1 s``.

    Examples
    --------
    >>> hold_steps(0.3, 0.1)
    3
    """
    h = _check_dt(dt)
    try:
        T = float(sample_time)
    except (TypeError, ValueError):
        raise ValueError(f'controller sample time must be a number of seconds, got '
                         f'{sample_time!r}') from None
    if not (math.isfinite(T) and T >= 0):
        raise ValueError(f'controller sample time must be finite and >= 0 (0: continuous), '
                         f'got {sample_time!r}')
    if T == 0:
        return 0
    N = round(T / h)
    if N < 1 or abs(T - N * h) > SAMPLE_TIME_RTOL * T:
        raise ValueError(f'controller sample time {T:g} s is not a multiple of dt {h:g} s')
    return int(N)


def _discrete_plant(model: UncertainModel) -> bool:
    """Return whether A and B are a discrete-time plant's A_d, B_d (not a held model)."""
    return model.discrete and not model.hold


def _continuous(model: UncertainModel, what: str) -> UncertainModel:
    """Return the continuous plant of a model, or raise ValueError for a discrete one."""
    if model.hold:
        return model.continuous_model()
    if model.discrete:
        raise ValueError(f'{what} needs a continuous-time model; the model is discrete-time '
                         f'with sample time {model.sample_time:g} s')
    return model


def check_sampling(model: UncertainModel, dt: float, sample_time: float
                   ) -> tuple[float, int]:
    """Return the controller sample time a run of ``model`` uses, and its steps per sample.

    Parameters
    ----------
    model
        The model simulated.
    dt
        The simulation step, in seconds (> 0).
    sample_time
        The controller sample time asked for, in seconds (0: continuous).

    Returns
    -------
    sample_time : float
        0 for a continuous controller; else the period of the zero-order hold. A
        discrete-time model is always controlled at its own period.
    hold : int
        Steps per sample, ``sample_time / dt`` (0: continuous).

    Raises
    ------
    ValueError
        If dt does not divide the sample time (:func:`hold_steps`), or, for a
        discrete-time model, if dt or a non-zero sample time is not its period.
    """
    h = _check_dt(dt)
    N = hold_steps(sample_time, h)
    if not _discrete_plant(model):
        return (float(sample_time) if N else 0.0), N
    Tm = model.sample_time
    if abs(h - Tm) > SAMPLE_TIME_RTOL * Tm:
        raise ValueError(f'the model is discrete-time with sample time {Tm:g} s: dt must be '
                         f'{Tm:g} s, got {h:g} s')
    if N and abs(float(sample_time) - Tm) > SAMPLE_TIME_RTOL * Tm:
        raise ValueError(f'the model is discrete-time with sample time {Tm:g} s: the '
                         f'controller sample time must be {Tm:g} s, got {float(sample_time):g} s')
    return Tm, 1


def closed_loop(model: UncertainModel, K: Any, deltas: Any) -> FloatArray:
    """Return the closed-loop matrices ``A(Δ_s) + B(Δ_s) K``, shape ``(S, n, n)``.

    Raises
    ------
    ValueError
        If ``K`` is not ``m x n`` or ``deltas`` not ``(S, d)``, naming the field.
    """
    Kc = check_shape(K, model.m, model.n, 'K')
    A, B = model.matrices(_check_deltas(model, deltas))
    return A + B @ Kc


def discretize(model: UncertainModel, K: Any, deltas: Any, dt: float
               ) -> tuple[FloatArray, FloatArray]:
    """Discretise every sample plant's closed loop exactly.

    Parameters
    ----------
    model
        The uncertain model.
    K
        The gain, ``m x n`` (``u = K x``).
    deltas
        Parameter samples, shape ``(S, d)`` (or ``(S,)`` when ``d = 1``).
    dt
        The step, in seconds (> 0).

    Returns
    -------
    Phi : numpy.ndarray
        ``expm((A_s + B_s K) dt)``, shape ``(S, n, n)``.
    max_real_eig : numpy.ndarray
        The largest real part of the eigenvalues of ``A_s + B_s K``, shape ``(S,)``:
        the exact stability verdict of each plant (stable when negative).

    Raises
    ------
    ValueError
        If a shape is wrong or ``dt`` is not positive, naming the field, or the model is
        discrete-time.
    """
    h = _check_dt(dt)
    Acl = closed_loop(_continuous(model, 'discretize'), K, deltas)
    # A plant that grows by more than e^709 in one step overflows to inf; the simulator
    # flags it as diverged at its first step, so the overflow is data, not a warning.
    with np.errstate(over='ignore', invalid='ignore'):
        Phi = expm_batched(Acl * h)
    max_real_eig = np.linalg.eigvals(Acl).real.max(axis=1)
    return Phi, max_real_eig


def discretize_zoh(model: UncertainModel, deltas: Any, h: float
                   ) -> tuple[FloatArray, FloatArray]:
    """Discretise every sample plant exactly over ``h`` with its input held (zero-order hold).

    Parameters
    ----------
    model
        The uncertain model.
    deltas
        Parameter samples, shape ``(S, d)`` (or ``(S,)`` when ``d = 1``).
    h
        The interval, in seconds (> 0).

    Returns
    -------
    Phi : numpy.ndarray
        ``expm(A_s h)``, shape ``(S, n, n)``.
    Gamma : numpy.ndarray
        ``∫₀ʰ expm(A_s τ) dτ B_s``, shape ``(S, n, m)``.

    Notes
    -----
    ``[Φ Γ]`` are the first n rows of ``expm([[A, B], [0, 0]] h)`` (Van Loan 1978, IEEE
    Trans. Autom. Control 23(3), Theorem 1): no inverse of A, so a singular A is fine.
    A model that holds a continuous one is discretised from that continuous plant; a
    discrete-time model raises ValueError.
    """
    hh = _check_dt(h)
    A, B = _continuous(model, 'discretize_zoh').matrices(_check_deltas(model, deltas))
    # As in discretize(): an overflow is a diverging plant, flagged by the simulator.
    with np.errstate(over='ignore', invalid='ignore'):
        return zoh(A, B, hh)


def sampled_loop_exponents(model: UncertainModel, K: Any, deltas: Any, sample_time: float
                           ) -> FloatArray:
    """Return each plant's growth exponent under the sampled gain, ``ln ρ(Φ_T + Γ_T K) / T``.

    The sampled loop maps ``x(jT)`` to ``x((j+1)T) = (Φ_T + Γ_T K) x(jT)``
    (:func:`discretize_zoh` over ``T``); its states at the samples grow or decay like
    ``e^(λ t)`` with this ``λ``. It is the sampled counterpart of the largest real part
    of the eigenvalues of ``A + BK``: negative exactly when the sampled loop is stable
    (spectral radius below 1), and ``-inf`` for a deadbeat loop. For a discrete-time
    model, ``Φ_T + Γ_T K = A_d + B_d K`` at its own period ``T``.

    Returns
    -------
    numpy.ndarray
        Shape ``(S,)``.
    """
    T = float(sample_time)
    if not (math.isfinite(T) and T > 0):
        raise ValueError(f'sample_time must be finite and > 0, got {sample_time!r}')
    Kc = check_shape(K, model.m, model.n, 'K')
    if _discrete_plant(model):
        check_sampling(model, T, T)
        Phi, Gamma = model.matrices(_check_deltas(model, deltas))
    else:
        Phi, Gamma = discretize_zoh(model, deltas, T)
    with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
        M = Phi + Gamma @ Kc
        finite = np.all(np.isfinite(M), axis=(1, 2))
        rho = np.full(M.shape[0], np.inf)
        if finite.any():
            rho[finite] = np.abs(np.linalg.eigvals(M[finite])).max(axis=1)
        return np.log(rho) / T


def draw_deltas(rng: np.random.Generator, model: UncertainModel, samples: int) -> FloatArray:
    """Draw parameter samples Δ_s from the model's densities, shape ``(samples, d)``.

    The parameters are independent; column ``k`` is drawn from parameter ``k``.
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f'rng must be a numpy.random.Generator, got {type(rng).__name__}')
    S = _check_samples(samples)
    return np.column_stack([np.asarray(p.density.sample(rng, S), dtype=float).reshape(S)
                            for p in model.parameters])


def _vector(x: Any, n: int, name: str) -> FloatArray:
    try:
        v = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'{name} must be a numeric vector of {n} values: {exc}') from None
    if v.shape != (n,):
        raise ValueError(f'{name} must have shape ({n},), got {v.shape}')
    if not np.all(np.isfinite(v)):
        raise ValueError(f'{name} has entries that are not finite')
    return v


def _check_samples(samples: Any) -> int:
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ValueError(f'samples must be an integer >= 1, got {samples!r}')
    return int(samples)


def draw_initial_states(rng: np.random.Generator | None, samples: int, n: int,
                        mode: str = 'fixed', x0: Any = None, cov: Any = None) -> FloatArray:
    """Return initial states for ``samples`` plants, shape ``(samples, n)``.

    Parameters
    ----------
    rng
        The generator for ``mode='random'`` (unused, and may be None, for ``'fixed'``).
    samples, n
        Number of plants and of states.
    mode
        ``'fixed'``: every plant starts at ``x0`` (required, shape ``(n,)``).
        ``'random'``: ``x0_s ~ N(x0, cov)`` independently, with mean ``x0`` (zero when
        omitted) and covariance ``cov`` (identity when omitted; symmetric positive
        semidefinite).

    Raises
    ------
    ValueError
        Naming the field: an unknown mode, a missing or misshapen ``x0``, a ``cov`` that
        is not ``n x n`` symmetric positive semidefinite, or a missing generator.
    """
    S = _check_samples(samples)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f'n must be an integer >= 1, got {n!r}')
    if mode == 'fixed':
        if x0 is None:
            raise ValueError("x0 is required when mode='fixed'")
        return np.array(np.broadcast_to(_vector(x0, n, 'x0'), (S, n)))
    if mode != 'random':
        raise ValueError(f"mode must be 'fixed' or 'random', got {mode!r}")
    if not isinstance(rng, np.random.Generator):
        raise ValueError("rng must be a numpy.random.Generator when mode='random'")
    mean = np.zeros(n) if x0 is None else _vector(x0, n, 'x0')
    C = np.eye(n) if cov is None else check_shape(cov, n, n, 'cov')
    scale = max(1.0, float(np.abs(C).max()))
    if not np.allclose(C, C.T, rtol=0, atol=1e-12 * scale):
        raise ValueError('cov must be symmetric')
    w, V = np.linalg.eigh(0.5 * (C + C.T))
    if w.min() < -1e-12 * scale:
        raise ValueError(f'cov must be positive semidefinite (smallest eigenvalue {w.min():.3g})')
    # A square root through eigh, not Cholesky, so that a singular covariance works too.
    L = V * np.sqrt(np.clip(w, 0.0, None))
    return mean + rng.standard_normal((S, n)) @ L.T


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
        D = _check_deltas(model, deltas)
        self.dt = _check_dt(dt)
        self.sample_time, self.hold = check_sampling(model, self.dt, sample_time)
        try:
            div = float(divergence)
        except (TypeError, ValueError):
            raise ValueError(f'divergence must be a number > 1, got {divergence!r}') from None
        if not (math.isfinite(div) and div > 1):
            raise ValueError(f'divergence must be finite and > 1, got {divergence!r}')
        self.samples, self.n, self.m = D.shape[0], model.n, model.m
        self._x = _check_x0(x0, self.samples, self.n)
        self.Gamma: FloatArray | None = None
        if _discrete_plant(model):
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
    ValueError
        If an input has the wrong shape or value, naming the field.
    """
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
        raise ValueError(f'steps must be an integer >= 0, got {steps!r}')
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


def cost_integral(t: Any, x: Any, u: Any, Q: Any, R: Any,
                  diverged: Any = None, held: bool = False) -> FloatArray:
    """Return each plant's cost ``∫ xᵀQx + uᵀRu dt`` by the trapezoid rule.

    Parameters
    ----------
    t
        Sample times, shape ``(T,)``, increasing.
    x, u
        States ``(T, S, n)`` and inputs ``(T, S, m)``; ``(T, n)`` and ``(T, m)`` for one plant.
    Q, R
        Weights, ``n x n`` and ``m x m``.
    diverged
        Optional per-plant flags ``(S,)``; a diverged plant's cost is ``inf`` (its
        recorded trajectory is frozen, so its integral would be meaningless).
    held
        Whether ``u`` is a sampled input held from each time to the next (``u[k]``
        acts on ``[t_k, t_{k+1})``): its part is then summed by left rectangles, which
        is exact, where the trapezoid rule would smear each jump over a step (an
        error of up to ``dt/2 u0ᵀRu0``).

    Returns
    -------
    numpy.ndarray
        Shape ``(S,)``; a scalar for one plant given as ``(T, n)``.

    Raises
    ------
    ValueError
        If the shapes do not agree, naming the field.
    """
    tt = np.asarray(t, dtype=float)
    X = np.asarray(x, dtype=float)
    U = np.asarray(u, dtype=float)
    single = X.ndim == 2
    if single:
        X, U = X[:, None, :], (U[:, None, :] if U.ndim == 2 else U)
    if tt.ndim != 1 or tt.size < 1:
        raise ValueError(f't must be a 1-d array of sample times, got shape {tt.shape}')
    if tt.size > 1 and not np.all(np.diff(tt) > 0):
        raise ValueError('t must be strictly increasing')
    if X.ndim != 3 or X.shape[0] != tt.size:
        raise ValueError(f'x must have shape ({tt.size}, S, n), got {np.shape(x)}')
    T, S, n = X.shape
    if U.ndim != 3 or U.shape[:2] != (T, S):
        raise ValueError(f'u must have shape ({T}, {S}, m), got {np.shape(u)}')
    m = U.shape[2]
    Qc = check_shape(Q, n, n, 'Q')
    Rc = check_shape(R, m, m, 'R')
    xq = np.einsum('tsi,ij,tsj->ts', X, Qc, X, optimize=True)
    ur = np.einsum('tsi,ij,tsj->ts', U, Rc, U, optimize=True)
    if T < 2:
        J = np.zeros(S)
    elif held:
        J = _trapezoid(xq, tt, axis=0) + np.einsum('t,ts->s', np.diff(tt), ur[:-1])
    else:
        J = _trapezoid(xq + ur, tt, axis=0)
    if diverged is not None:
        flags = np.asarray(diverged, dtype=bool)
        if flags.shape != (S,):
            raise ValueError(f'diverged must have shape ({S},), got {flags.shape}')
        J = np.where(flags, np.inf, J)
    return J[0] if single else J
