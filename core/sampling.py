"""Sample times of a simulation: the step, the controller's period, and how they fit.

A run steps every ``dt`` seconds. A continuous gain acts at every step; a sampled
controller of period ``T`` reads the state every ``N = T / dt`` steps and holds its
input in between (:func:`hold_steps`), so ``T`` must be a whole multiple of ``dt``.
A discrete-time model (``model.sample_time`` T_m > 0, A and B being A_d and B_d) has
no behaviour between its samples: it is stepped at its own period, ``dt = T_m``
(:func:`check_sampling`).
"""

from __future__ import annotations

import math
from typing import Any

from .errors import ArgumentError
from .model import UncertainModel

__all__ = ['SAMPLE_TIME_RTOL', 'check_dt', 'hold_steps', 'discrete_plant', 'check_sampling']

#: Relative tolerance of "the sample time is a whole number of steps" (rounding of
#: decimal inputs such as 0.3 / 0.1).
SAMPLE_TIME_RTOL = 1e-9


def check_dt(dt: Any) -> float:
    """Return the simulation step ``dt`` in seconds: finite and > 0, or raise naming it."""
    try:
        h = float(dt)
    except (TypeError, ValueError):
        raise ArgumentError(f'dt must be a number of seconds, got {dt!r}') from None
    if not (math.isfinite(h) and h > 0):
        raise ArgumentError(f'dt must be finite and > 0, got {dt!r}')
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
    ArgumentError
        If ``T`` is negative or not finite, or not a whole multiple of ``dt``, naming
        both: ``controller sample time 0.25 s is not a multiple of dt 0.1 s``.

    Examples
    --------
    >>> hold_steps(0.3, 0.1)
    3
    """
    h = check_dt(dt)
    try:
        T = float(sample_time)
    except (TypeError, ValueError):
        raise ArgumentError(f'controller sample time must be a number of seconds, got '
                            f'{sample_time!r}') from None
    if not (math.isfinite(T) and T >= 0):
        raise ArgumentError(f'controller sample time must be finite and >= 0 (0: continuous), '
                            f'got {sample_time!r}')
    if T == 0:
        return 0
    N = round(T / h)
    if N < 1 or abs(T - N * h) > SAMPLE_TIME_RTOL * T:
        raise ArgumentError(f'controller sample time {T:g} s is not a multiple of dt {h:g} s')
    return int(N)


def discrete_plant(model: UncertainModel) -> bool:
    """Return whether A and B are a discrete-time plant's A_d, B_d (not a held model)."""
    return model.discrete and not model.hold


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
    ArgumentError
        If dt does not divide the sample time (:func:`hold_steps`), or, for a
        discrete-time model, if dt or a non-zero sample time is not its period.
    """
    h = check_dt(dt)
    N = hold_steps(sample_time, h)
    if not discrete_plant(model):
        return (float(sample_time) if N else 0.0), N
    Tm = model.sample_time
    if abs(h - Tm) > SAMPLE_TIME_RTOL * Tm:
        raise ArgumentError(f'the model is discrete-time with sample time {Tm:g} s: dt must be '
                            f'{Tm:g} s, got {h:g} s')
    if N and abs(float(sample_time) - Tm) > SAMPLE_TIME_RTOL * Tm:
        raise ArgumentError(f'the model is discrete-time with sample time {Tm:g} s: the '
                            f'controller sample time must be {Tm:g} s, got '
                            f'{float(sample_time):g} s')
    return Tm, 1
