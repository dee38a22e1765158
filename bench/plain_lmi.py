"""The baseline a user would write: the paper's Theorem 3 LMI, dense, straight to CVXOPT.

No pc_robust_ros code: the Galerkin matrix Ā comes from ``test/dense_reference.py``
(orthonormal Legendre products and a tensor Gauss-Legendre rule), the LMI is the
paper's as written, with square-root factors of Q and R,

    [[Sym(Ā𝒴 + B̄𝒲), 𝒴Q̄^½, 𝒲ᵀR̄^½], [Q̄^½𝒴, -I, 0], [R̄^½𝒲, 0, -I]] ⪯ 0,   Y ⪰ 0,
    𝒴 = I_N ⊗ Y, 𝒲 = I_N ⊗ W, max tr Y,

of size N(2n + m), one dense numpy column per scalar of Y and W, given to
``cvxopt.solvers.sdp`` at the tolerances the package uses (gap and feasibility 1e-8),
so that both answer to the same accuracy.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))

from dense_reference import galerkin, total_degree  # noqa: E402


def plain_bytes(n: int, m: int, terms: int) -> int:
    """Return the memory of the dense columns, cvxopt's copy and its scaled copy."""
    k = n * (n + 1) // 2 + m * n
    size = terms * (2 * n + m)
    return 3 * 8 * k * size * size


def theorem3_plain(A: Callable[[np.ndarray], np.ndarray], B: np.ndarray, Q: np.ndarray,
                   R: np.ndarray, d: int, order: int, points: int) -> dict:
    """Return max tr Y of the dense LMI: status, trace_y, build_s (Ā and columns), solve_s."""
    import cvxopt
    from cvxopt import solvers

    t0 = time.perf_counter()
    n, m = B.shape
    N = len(total_degree(d, order))
    Abar = galerkin(A, d, order, points)
    eye = np.eye(N)
    Bbar = np.kron(eye, B)
    Qh = np.kron(eye, np.linalg.cholesky(Q).T)
    Rh = np.kron(eye, np.linalg.cholesky(R).T)
    a, c = N * n, N * m
    size = 2 * a + c
    scalars = [('y', i, j) for j in range(n) for i in range(j + 1)] + \
              [('w', i, j) for i in range(m) for j in range(n)]
    G = np.zeros((size * size, len(scalars)))
    obj = np.zeros(len(scalars))
    Gy = np.zeros((n * n, len(scalars)))
    for col, (kind, i, j) in enumerate(scalars):
        F = np.zeros((size, size))
        if kind == 'y':
            E = np.zeros((n, n))
            E[i, j] = E[j, i] = 1.0
            Yb = np.kron(eye, E)
            AY = Abar @ Yb
            F[:a, :a] = AY + AY.T
            F[a:2 * a, :a] = Qh @ Yb
            F[:a, a:2 * a] = (Qh @ Yb).T
            obj[col] = -1.0 if i == j else 0.0
            Gy[:, col] = -E.ravel(order='F')
        else:
            E = np.zeros((m, n))
            E[i, j] = 1.0
            Wb = np.kron(eye, E)
            BW = Bbar @ Wb
            F[:a, :a] = BW + BW.T
            F[2 * a:, :a] = Rh @ Wb
            F[:a, 2 * a:] = (Rh @ Wb).T
        G[:, col] = F.ravel(order='F')
    h = np.zeros((size, size))
    h[a:, a:] = np.eye(a + c)       # -F0: the -I blocks
    build = time.perf_counter() - t0
    opts = {'show_progress': False, 'abstol': 1e-8, 'reltol': 1e-8, 'feastol': 1e-8,
            'maxiters': 200}
    t0 = time.perf_counter()
    r = solvers.sdp(cvxopt.matrix(obj), Gs=[cvxopt.matrix(G), cvxopt.matrix(Gy)],
                    hs=[cvxopt.matrix(h), cvxopt.matrix(np.zeros((n, n)))], options=opts)
    solve = time.perf_counter() - t0
    out = {'status': r['status'], 'terms': N, 'lmi_size': size, 'variables': len(scalars),
           'build_s': build, 'solve_s': solve, 'iterations': r['iterations']}
    if r['x'] is not None:
        out['trace_y'] = -float(np.dot(obj, np.array(r['x']).ravel()))
    return out
