"""The sample plants of a gain, discretised exactly: closed loops, holds, loop exponents.

Each sample plant ``s`` is the closed loop ``x' = (A(Δ_s) + B(Δ_s) K) x`` of the
uncertain model at one parameter sample Δ_s, discretised exactly over a step,

    Φ_s = expm((A_s + B_s K) dt),

for all plants at once; with the input held over the step (a sampled controller),

    [Φ_s Γ_s] = the first n rows of expm([[A_s, B_s], [0, 0]] dt),

so that a simulation carries no integration error (:mod:`pc_robust_ros.core.simulate`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .checks import check_sample_time, check_shape
from .errors import ArgumentError
from .expm import expm_batched
from .model import UncertainModel
from .sampling import check_dt, check_sampling, discrete_plant
from .zoh import zoh

__all__ = ['check_deltas', 'continuous_plant', 'closed_loop', 'discretize', 'discretize_zoh',
           'sampled_loop_exponents']

FloatArray = NDArray[np.float64]


def check_deltas(model: UncertainModel, deltas: Any) -> FloatArray:
    """Return parameter samples as a finite ``(S, d)`` array, or raise naming ``deltas``."""
    try:
        D = np.asarray(deltas, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ArgumentError(f'deltas must be a numeric array of shape (S, {model.d}): '
                            f'{exc}') from None
    if D.ndim == 1 and model.d == 1:
        D = D[:, None]
    if D.ndim != 2 or D.shape[1] != model.d or D.shape[0] < 1:
        raise ArgumentError(f'deltas must have shape (S, {model.d}) with S >= 1 '
                            f'(one row per plant, one column per parameter '
                            f'{", ".join(model.names)}), got {D.shape}')
    if not np.all(np.isfinite(D)):
        raise ArgumentError('deltas has entries that are not finite')
    return D


def continuous_plant(model: UncertainModel, what: str) -> UncertainModel:
    """Return the continuous plant of a model, or raise ArgumentError for a discrete one."""
    if model.hold:
        return model.continuous_model()
    if model.discrete:
        raise ArgumentError(f'{what} needs a continuous-time model; the model is discrete-time '
                            f'with sample time {model.sample_time:g} s')
    return model


def closed_loop(model: UncertainModel, K: Any, deltas: Any) -> FloatArray:
    """Return the closed-loop matrices ``A(Δ_s) + B(Δ_s) K``, shape ``(S, n, n)``.

    Raises
    ------
    ArgumentError
        If ``K`` is not ``m x n`` or ``deltas`` not ``(S, d)``, naming the field.
    """
    Kc = check_shape(K, model.m, model.n, 'K')
    A, B = model.matrices(check_deltas(model, deltas))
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
    ArgumentError
        If a shape is wrong or ``dt`` is not positive, naming the field, or the model is
        discrete-time.
    """
    h = check_dt(dt)
    Acl = closed_loop(continuous_plant(model, 'discretize'), K, deltas)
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
    discrete-time model raises ArgumentError.
    """
    hh = check_dt(h)
    A, B = continuous_plant(model, 'discretize_zoh').matrices(check_deltas(model, deltas))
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
    T = check_sample_time(sample_time, positive=True, error=ArgumentError)
    Kc = check_shape(K, model.m, model.n, 'K')
    if discrete_plant(model):
        check_sampling(model, T, T)
        Phi, Gamma = model.matrices(check_deltas(model, deltas))
    else:
        Phi, Gamma = discretize_zoh(model, deltas, T)
    with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
        M = Phi + Gamma @ Kc
        finite = np.all(np.isfinite(M), axis=(1, 2))
        rho = np.full(M.shape[0], np.inf)
        if finite.any():
            rho[finite] = np.abs(np.linalg.eigvals(M[finite])).max(axis=1)
        return np.log(rho) / T
