"""The matrix exponential of a stack of small matrices (the simulator's and the hold's)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ArgumentError

__all__ = ['expm_batched']

FloatArray = NDArray[np.float64]


# Padé [13/13] coefficients and the scaling threshold θ_13 of Higham (2005), Table 2.3.
_PADE13 = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
           129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
           40840800.0, 960960.0, 16380.0, 182.0, 1.0)
_THETA13 = 5.371920351148152


def _mm(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.matmul(a, b)


def expm_batched(A: Any) -> FloatArray:
    """Return ``expm(A_s)`` for a stack of square matrices, shape ``(S, n, n)``.

    Scaling and squaring with the Padé [13/13] approximant (Higham 2005, SIAM J. Matrix
    Anal. Appl. 26(4), Algorithm 2.3, its m = 13 branch), each matrix scaled by its own
    power of two, in stacked ``np.matmul`` products: for 20000 7 x 7 matrices 1.8 ms a
    product (3.5 ms with both cores busy), against 13 ms (30 ms) for the same product as
    an ``einsum`` loop, and where ``scipy.linalg.expm`` loops over the matrices in
    Python. Agrees with ``scipy.linalg.expm`` to rounding.
    """
    M = np.array(A, dtype=float)
    if M.ndim != 3 or M.shape[1] != M.shape[2]:
        raise ArgumentError(f'A must be a stack of square matrices (S, n, n), got {M.shape}')
    S, n, _ = M.shape
    norm1 = np.abs(M).sum(axis=1).max(axis=1)
    s = np.ceil(np.log2(np.maximum(norm1, np.finfo(float).tiny) / _THETA13))
    s = np.clip(np.nan_to_num(s, nan=0.0, posinf=1023.0), 0, 1023).astype(np.int64)
    M /= np.ldexp(1.0, s)[:, None, None]
    b = _PADE13
    eye = np.broadcast_to(np.eye(n), M.shape)
    A2 = _mm(M, M)
    A4 = _mm(A2, A2)
    A6 = _mm(A2, A4)
    U = _mm(M, _mm(A6, b[13] * A6 + b[11] * A4 + b[9] * A2)
            + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * eye)
    V = (_mm(A6, b[12] * A6 + b[10] * A4 + b[8] * A2)
         + b[6] * A6 + b[4] * A4 + b[2] * A2 + b[0] * eye)
    X = np.linalg.solve(V - U, V + U)
    for k in range(int(s.max()) if S else 0):
        sq = s > k
        X[sq] = _mm(X[sq], X[sq])
    return np.ascontiguousarray(X)
