"""Draws of a simulation: the parameter samples and the initial states of the plants.

They are inputs of the simulator, never drawn inside it: a caller that compares gains
draws them once and reuses them for every gain (common random numbers), so that the
gains are compared on the same plants. Each draw takes its generator explicitly.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .checks import check_integer, check_shape
from .errors import ArgumentError
from .model import UncertainModel

__all__ = ['draw_deltas', 'draw_initial_states', 'check_vector']

FloatArray = NDArray[np.float64]


def draw_deltas(rng: np.random.Generator, model: UncertainModel, samples: int) -> FloatArray:
    """Draw parameter samples Δ_s from the model's densities, shape ``(samples, d)``.

    The parameters are independent; column ``k`` is drawn from parameter ``k``.
    """
    if not isinstance(rng, np.random.Generator):
        raise ArgumentError(f'rng must be a numpy.random.Generator, got {type(rng).__name__}')
    S = check_integer(samples, 'samples', 1)
    return np.column_stack([np.asarray(p.density.sample(rng, S), dtype=float).reshape(S)
                            for p in model.parameters])


def check_vector(x: Any, n: int, name: str) -> FloatArray:
    """Return ``x`` as a finite float vector of ``n`` values, or raise naming ``name``."""
    try:
        v = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ArgumentError(f'{name} must be a numeric vector of {n} values: {exc}') from None
    if v.shape != (n,):
        raise ArgumentError(f'{name} must have shape ({n},), got {v.shape}')
    if not np.all(np.isfinite(v)):
        raise ArgumentError(f'{name} has entries that are not finite')
    return v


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
    ArgumentError
        Naming the field: an unknown mode, a missing or misshapen ``x0``, a ``cov`` that
        is not ``n x n`` symmetric positive semidefinite, or a missing generator.
    """
    S = check_integer(samples, 'samples', 1)
    check_integer(n, 'n', 1)
    if mode == 'fixed':
        if x0 is None:
            raise ArgumentError("x0 is required when mode='fixed'")
        return np.array(np.broadcast_to(check_vector(x0, n, 'x0'), (S, n)))
    if mode != 'random':
        raise ArgumentError(f"mode must be 'fixed' or 'random', got {mode!r}")
    if not isinstance(rng, np.random.Generator):
        raise ArgumentError("rng must be a numpy.random.Generator when mode='random'")
    mean = np.zeros(n) if x0 is None else check_vector(x0, n, 'x0')
    C = np.eye(n) if cov is None else check_shape(cov, n, n, 'cov')
    scale = max(1.0, float(np.abs(C).max()))
    if not np.allclose(C, C.T, rtol=0, atol=1e-12 * scale):
        raise ArgumentError('cov must be symmetric')
    w, V = np.linalg.eigh(0.5 * (C + C.T))
    if w.min() < -1e-12 * scale:
        raise ArgumentError(f'cov must be positive semidefinite (smallest eigenvalue '
                            f'{w.min():.3g})')
    # A square root through eigh, not Cholesky, so that a singular covariance works too.
    L = V * np.sqrt(np.clip(w, 0.0, None))
    return mean + rng.standard_normal((S, n)) @ L.T
