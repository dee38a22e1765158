"""The checks of core's arguments, each written once: shapes, sample times, rates, levels.

A value is checked where it enters a verb of ``core`` and trusted inside (python-
control checks shapes in ``_check_shape`` at its API edge in the same way). Each
check returns the value in its working type or raises a typed error whose message
names the field, so that every entry point that takes the value says the same thing.

``sample_time`` is checked here for every verb (``core.problem.with_sample_time``
included, which turns a design's sample time into the model it works on).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ArgumentError, DesignError, PcRobustError
from .names import Method

__all__ = ['check_shape', 'check_integer', 'check_sample_time', 'check_decay_rate',
           'check_level', 'check_order', 'check_samples']

FloatArray = NDArray[np.float64]


def check_shape(M: Any, rows: int, cols: int, name: str,
                error: type[PcRobustError] = ArgumentError) -> FloatArray:
    """Return ``M`` as a finite float array of the given shape, or raise naming ``name``.

    Parameters
    ----------
    M
        The matrix (a flat sequence of ``rows * cols`` values is reshaped row-major).
    rows, cols
        Its shape.
    name
        The field, as the message names it: ``K must be 2x5, got 5x2``.
    error
        The error raised (a model's own matrices raise ModelError).
    """
    try:
        arr = np.asarray(M, dtype=float)
    except (TypeError, ValueError) as exc:
        raise error(f'{name} must be a numeric {rows}x{cols} matrix: {exc}') from None
    if arr.ndim == 1 and arr.size == rows * cols:
        arr = arr.reshape(rows, cols)
    if arr.ndim != 2 or arr.shape != (rows, cols):
        got = 'x'.join(str(s) for s in arr.shape) or 'a scalar'
        raise error(f'{name} must be {rows}x{cols}, got {got}')
    if not np.all(np.isfinite(arr)):
        raise error(f'{name} has entries that are not finite')
    return arr


def check_integer(value: Any, name: str, low: int) -> int:
    """Return ``value`` as an int if it is an integer >= ``low`` (a bool is not), or raise."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ArgumentError(f'{name} must be an integer >= {low}, got {value!r}')
    return int(value)


def check_sample_time(value: Any, *, positive: bool, name: str = 'sample_time',
                      error: type[PcRobustError] = DesignError) -> float:
    """Return a sample time in seconds: finite and > 0 (``positive``) or >= 0 (0: continuous).

    Raises
    ------
    DesignError
        (or ``error``) ``sample_time must be a number of seconds > 0, got 0``.
    """
    ok = not isinstance(value, bool) and isinstance(value, (int, float, np.floating)) \
        and math.isfinite(value) and (value > 0 if positive else value >= 0)
    if not ok:
        raise error(f'{name} must be a number of seconds {">" if positive else ">="} 0, '
                    f'got {value!r}')
    return float(value)


def check_decay_rate(value: Any) -> float:
    """Return a decay rate alpha >= 0 (0: none), or raise DesignError naming ``decay_rate``."""
    if not math.isfinite(value) or value < 0:
        raise DesignError(f'decay_rate must be >= 0, got {value!r}')
    return float(value)


def check_level(value: Any, name: str, allow_one: bool = False) -> float:
    """Return a probability in (0, 1) (or (0, 1] with ``allow_one``), or raise naming it."""
    ok = (not isinstance(value, bool) and isinstance(value, (int, float, np.floating))
          and math.isfinite(value) and 0 < value and (value <= 1 if allow_one else value < 1))
    if not ok:
        rng = '(0, 1]' if allow_one else '(0, 1)'
        raise DesignError(f'{name} must be a probability in {rng}, got {value!r}')
    return float(value)


def check_order(method: Method, order: Any) -> None:
    """Raise DesignError unless a PC design's ``order`` is an integer >= 0."""
    if method in (Method.PC, Method.PC_LOWER_BOUND) and (
            not isinstance(order, (int, np.integer)) or order < 0):
        raise DesignError(f'order must be an integer >= 0, got {order!r}')


def check_samples(method: Method, samples: Any) -> None:
    """Raise DesignError unless a Monte-Carlo design's ``samples`` is an integer >= 1."""
    if method is Method.MC and (not isinstance(samples, (int, np.integer)) or samples < 1):
        raise DesignError(f'samples must be an integer >= 1, got {samples!r}')
