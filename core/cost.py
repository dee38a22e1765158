"""The quadratic cost of simulated trajectories, ``∫ xᵀQx + uᵀRu dt``, per plant."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .checks import check_shape
from .errors import ArgumentError

__all__ = ['cost_integral']

FloatArray = NDArray[np.float64]

# numpy < 2 names it trapz.
_trapezoid = getattr(np, 'trapezoid', None) or np.trapz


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
    ArgumentError
        If the shapes do not agree, naming the field.
    """
    tt = np.asarray(t, dtype=float)
    X = np.asarray(x, dtype=float)
    U = np.asarray(u, dtype=float)
    single = X.ndim == 2
    if single:
        X, U = X[:, None, :], (U[:, None, :] if U.ndim == 2 else U)
    if tt.ndim != 1 or tt.size < 1:
        raise ArgumentError(f't must be a 1-d array of sample times, got shape {tt.shape}')
    if tt.size > 1 and not np.all(np.diff(tt) > 0):
        raise ArgumentError('t must be strictly increasing')
    if X.ndim != 3 or X.shape[0] != tt.size:
        raise ArgumentError(f'x must have shape ({tt.size}, S, n), got {np.shape(x)}')
    T, S, n = X.shape
    if U.ndim != 3 or U.shape[:2] != (T, S):
        raise ArgumentError(f'u must have shape ({T}, {S}, m), got {np.shape(u)}')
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
            raise ArgumentError(f'diverged must have shape ({S},), got {flags.shape}')
        J = np.where(flags, np.inf, J)
    return J[0] if single else J
