"""An independent plain formulation of Theorem 3: the paper's dense Galerkin LMI in cvxpy.

Nothing here imports pc_robust_ros. The model is given as Python callables, the
orthonormal Legendre basis comes from numpy.polynomial.legendre (uniform
parameters on [-1, 1]), the Galerkin matrices from a tensor Gauss-Legendre rule
over every parameter, and the LMI is the paper's, as written, with square-root
Schur factors:

    [[Sym(Ā 𝒴 + B̄ 𝒲), 𝒴 Q̄^½, 𝒲ᵀ R̄^½], [., -I, 0], [., 0, -I]] ⪯ 0,
    𝒴 = I ⊗ Y, 𝒲 = I ⊗ W, max tr Y,

posed in cvxpy and solved by CVXOPT. It is what a user would write without the
package: the tests compare against it, and ``bench/bench_coupled.py`` times it.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable

import cvxpy as cp
import numpy as np
from numpy.polynomial import legendre


def total_degree(d: int, order: int) -> list[tuple[int, ...]]:
    """The multi-indices of total degree at most ``order`` in ``d`` variables."""
    return [a for a in itertools.product(range(order + 1), repeat=d) if sum(a) <= order]


def legendre_basis(x: np.ndarray, indices: list[tuple[int, ...]]) -> np.ndarray:
    """Orthonormal Legendre products at points ``x`` (q, d) for U[-1, 1]^d: shape (q, N)."""
    top = max(max(a) for a in indices)
    # P_k orthonormal under the uniform density on [-1, 1]: sqrt(2k + 1) P_k.
    tables = [np.stack([np.sqrt(2 * k + 1) * legendre.legval(x[:, i], np.eye(top + 1)[k])
                        for k in range(top + 1)], axis=1) for i in range(x.shape[1])]
    out = np.ones((x.shape[0], len(indices)))
    for j, a in enumerate(indices):
        for i, k in enumerate(a):
            out[:, j] *= tables[i][:, k]
    return out


def galerkin(A: Callable[[np.ndarray], np.ndarray], d: int, order: int, points: int
             ) -> np.ndarray:
    """Ā = E[Φ Φᵀ ⊗ A(Δ)] by a tensor Gauss-Legendre rule with ``points`` per parameter."""
    idx = total_degree(d, order)
    x1, w1 = legendre.leggauss(points)
    w1 = w1 / 2.0  # the uniform density on [-1, 1]
    nodes = np.array(list(itertools.product(x1, repeat=d)))
    weights = np.prod(np.array(list(itertools.product(w1, repeat=d))), axis=1)
    phi = legendre_basis(nodes, idx)
    As = np.stack([A(x) for x in nodes])               # (q, n, n)
    n, N = As.shape[1], len(idx)
    # Ā[(a, i), (b, j)] = sum_q w_q phi_a(x_q) phi_b(x_q) A_ij(x_q)
    out = np.einsum('qa,qij,qb->aibj', phi * weights[:, None], As, phi, optimize=True)
    return out.reshape(N * n, N * n)


def theorem3_dense(A: Callable[[np.ndarray], np.ndarray], B: np.ndarray, Q: np.ndarray,
                   R: np.ndarray, d: int, order: int, points: int = 24,
                   solver: str = 'CVXOPT', **options) -> dict:
    """Max tr Y of the paper's dense Theorem 3 LMI for a model with constant B.

    Returns
    -------
    dict
        ``status``, ``trace_y``, ``K`` (u = K x), ``terms`` and ``solve_s`` (cvxpy's
        whole solve, canonicalisation included); for ``test/certify.py``: ``Abar``,
        ``Bbar``, ``form`` (the LMI as a numpy function of (Y, W)) and ``Z`` (its
        multiplier, None without one).
    """
    n, m = B.shape
    N = len(total_degree(d, order))
    eye = np.eye(N)
    Abar = galerkin(A, d, order, points)
    Bbar = np.kron(eye, B)
    Qh = np.linalg.cholesky(Q).T
    Rh = np.linalg.cholesky(R).T
    Y = cp.Variable((n, n), symmetric=True)
    W = cp.Variable((m, n))
    Ybar, Wbar = cp.kron(eye, Y), cp.kron(eye, W)
    M = Abar @ Ybar + Bbar @ Wbar
    a, c = N * n, N * m
    blk = cp.bmat([[M + M.T, Ybar @ np.kron(eye, Qh.T), Wbar.T @ np.kron(eye, Rh.T)],
                   [np.kron(eye, Qh) @ Ybar, -np.eye(a), np.zeros((a, c))],
                   [np.kron(eye, Rh) @ Wbar, np.zeros((c, a)), -np.eye(c)]])
    prob = cp.Problem(cp.Maximize(cp.trace(Y)), [0.5 * (blk + blk.T) << 0, Y >> 0])
    t0 = time.perf_counter()
    prob.solve(solver=solver, **options)
    elapsed = time.perf_counter() - t0
    con = prob.constraints[0]

    def form(Yv: np.ndarray, Wv: np.ndarray) -> np.ndarray:
        """The same LMI in numpy."""
        Yb, Wb = np.kron(eye, Yv), np.kron(eye, Wv)
        Mv = Abar @ Yb + Bbar @ Wb
        return np.block([[Mv + Mv.T, Yb @ np.kron(eye, Qh.T), Wb.T @ np.kron(eye, Rh.T)],
                         [np.kron(eye, Qh) @ Yb, -np.eye(a), np.zeros((a, c))],
                         [np.kron(eye, Rh) @ Wb, np.zeros((c, a)), -np.eye(c)]])

    out = {'status': prob.status, 'terms': N, 'solve_s': elapsed, 'Abar': Abar,
           'Bbar': Bbar, 'form': form,
           'Z': None if con.dual_value is None else np.asarray(con.dual_value)}
    if Y.value is not None:
        out['trace_y'] = float(np.trace(Y.value))
        out['K'] = W.value @ np.linalg.inv(Y.value)
    return out


def coupled_matrices(nonaffine: bool = True, d: int = 3
                     ) -> tuple[Callable[[np.ndarray], np.ndarray], np.ndarray]:
    """A(Δ) and B of ``test/models.py``'s ``coupled_model``, written here independently."""
    def A(x: np.ndarray) -> np.ndarray:
        if nonaffine:
            a10, a11 = -np.exp(0.3 * x[0]), -(0.2 + 0.1 * x[1]) ** 2
        else:
            a10, a11 = -(1 + 0.3 * x[0]), -(0.04 + 0.04 * x[1])
        a12 = 0.1 * (1 + 0.5 * x[3]) if d >= 4 else 0.1
        a30 = 0.1 * (1 + 0.5 * x[4]) if d >= 5 else 0.1
        return np.array([[0.0, 1.0, 0.0, 0.0], [a10, a11, a12, 0.0], [0.0, 0.0, 0.0, 1.0],
                         [a30, 0.0, -(1 + 0.2 * x[2]), -0.3]])

    return A, np.array([[0.0], [1.0], [0.0], [0.5]])
