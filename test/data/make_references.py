"""Compute the tests' reference values independently of pc_robust_ros; print them as YAML.

Nothing here imports pc_robust_ros. The F-16 matrices are typed in from the paper
(eq. f16), the Gauss nodes come from scipy.special.roots_legendre, the Galerkin
matrix of one uniform parameter is the closed-form Legendre Jacobi matrix, and
every LMI is posed in cvxpy with its own scaling and solved by CVXOPT with two
different KKT solvers, whose answers must agree. Run from the repository root:

    .venv/bin/python test/data/make_references.py > test/data/references.yaml

(about 5 minutes on two cores).
"""

from __future__ import annotations

import sys
import time

import cvxpy as cp
import numpy as np
import scipy.linalg as sla
import yaml
from scipy.special import roots_legendre
from scipy.stats import beta as beta_dist

# -- the F-16 of the paper, eq. (f16): A(d) = A0 + d A1, d ~ U[-1, 1] -----------------------

A0 = np.array([[0.1658, -13.1013, -7.2748, -32.1739, 0.2780],
               [0.0018, -0.1301, 0.9276, 0.0, -0.0012],
               [0.0, -0.6436, -0.4763, 0.0, 0.0],
               [0.0, 0.0, 1.0, 0.0, 0.0],
               [0.0, 0.0, 0.0, 0.0, -1.0]])
A1 = np.zeros((5, 5))
A1[0, 2], A1[1, 2] = -7.2748 * 0.4, 0.9276 * 0.4
B = np.array([[0.0, -0.0706], [0.0, -0.0004], [0.0, -0.0157], [0.0, 0.0], [64.94, 0.0]])
Q = np.diag([1e-1, 1e2, 1e-2, 1.0, 1e-3])
R = np.diag([1e2, 5e-3])
n, m = B.shape

# Coordinates z = L^-1 x, v = R^(1/2) u from the nominal Riccati solution: P0 = L^-T L^-1.
P0 = sla.solve_continuous_are(A0, B, Q, R)
w, V = np.linalg.eigh(P0)
L = V @ np.diag(w ** -0.5) @ V.T
Li = np.linalg.inv(L)
Rh = np.diag(np.sqrt(np.diag(R)))
Bz = Li @ B @ np.linalg.inv(Rh)
Qh = np.diag(np.sqrt(np.diag(Q)))
Cz = L.T @ Qh                    # z-coordinates of the factor Q^(1/2)


def solve(problem: cp.Problem, kkt: str) -> str:
    problem.solve(solver='CVXOPT', abstol=1e-9, reltol=1e-9, feastol=1e-9, kktsolver=kkt,
                  max_iters=400)
    return problem.status


def theorem3_at_points(points: np.ndarray, kkt: str = 'robust') -> dict:
    """Max tr Y subject to the full Theorem 3 Schur block at each point (block form)."""
    Yz = cp.Variable((n, n), symmetric=True)
    Wz = cp.Variable((m, n))
    cons = [Yz >> 0]
    for d in points:
        Az = Li @ (A0 + d * A1) @ L
        M = Az @ Yz + Bz @ Wz
        blk = cp.bmat([[M + M.T, Yz @ Cz, Wz.T],
                       [Cz.T @ Yz, -np.eye(n), np.zeros((n, m))],
                       [Wz, np.zeros((m, n)), -np.eye(m)]])
        cons.append(0.5 * (blk + blk.T) << 0)
    obj = cp.Maximize(cp.trace(L @ Yz @ L.T))
    prob = cp.Problem(obj, cons)
    status = solve(prob, kkt)
    Y = L @ Yz.value @ L.T
    W = np.linalg.inv(Rh) @ Wz.value @ L.T
    P = np.linalg.inv(Y)
    return {'status': status, 'trace_y': float(np.trace(Y)),
            'p_norm': float(np.linalg.norm(P, 2)), 'K': W @ P}


def legendre_jacobi(N: int) -> np.ndarray:
    """E[phi phi^T d] for the orthonormal Legendre basis of degree <= N, d ~ U[-1, 1]."""
    k = np.arange(1, N + 1)
    off = k / np.sqrt(4.0 * k * k - 1.0)
    return np.diag(off, 1) + np.diag(off, -1)


def theorem3_dense(N: int, kkt: str = 'robust') -> dict:
    """The paper's Theorem 3 LMI as written: one Galerkin block of size (N+1)(2n+m)."""
    T = legendre_jacobi(N)
    eye = np.eye(N + 1)
    Abar = np.kron(eye, Li @ A0 @ L) + np.kron(T, Li @ A1 @ L)
    Bbar = np.kron(eye, Bz)
    Yz = cp.Variable((n, n), symmetric=True)
    Wz = cp.Variable((m, n))
    Ybar = cp.kron(eye, Yz)
    Wbar = cp.kron(eye, Wz)
    Cbar = np.kron(eye, Cz)
    M = Abar @ Ybar + Bbar @ Wbar
    a, c = (N + 1) * n, (N + 1) * m
    blk = cp.bmat([[M + M.T, Ybar @ Cbar, Wbar.T],
                   [Cbar.T @ Ybar, -np.eye(a), np.zeros((a, c))],
                   [Wbar, np.zeros((c, a)), -np.eye(c)]])
    prob = cp.Problem(cp.Maximize(cp.trace(L @ Yz @ L.T)), [0.5 * (blk + blk.T) << 0, Yz >> 0])
    status = solve(prob, kkt)
    Y = L @ Yz.value @ L.T
    return {'status': status, 'trace_y': float(np.trace(Y)),
            'p_norm': float(np.linalg.norm(np.linalg.inv(Y), 2))}


def max_real_eig_on_grid(K: np.ndarray, points: int = 2001) -> float:
    d = np.linspace(-1.0, 1.0, points)
    return float(max(np.linalg.eigvals(A0 + x * A1 + B @ K).real.max() for x in d))


def agree(a: dict, b: dict, what: str) -> None:
    rel = abs(a['trace_y'] - b['trace_y']) / abs(b['trace_y'])
    if a['status'] != 'optimal' or b['status'] != 'optimal' or rel > 1e-7:
        sys.exit(f'{what}: the solves disagree: {a["status"]} {a["trace_y"]!r} against '
                 f'{b["status"]} {b["trace_y"]!r}')


def main() -> None:
    t0 = time.time()
    how_nodes = ('Theorem 3, max tr Y, the full Schur block [[Sym(AY+BW), YQ^1/2, W^T R^1/2], '
                 '[., -I, 0], [., 0, -I]] at the N+1 Gauss-Legendre nodes of '
                 'scipy.special.roots_legendre, posed in cvxpy in nominal Riccati coordinates '
                 '(scipy solve_continuous_are), solved by CVXOPT (tolerances 1e-9) with its '
                 'robust (LDL) and its QR KKT solvers, which agree to 1e-7 in tr Y; the '
                 'LDL values are listed')
    pc = {}
    for N in (1, 2, 3, 5, 10, 20):
        nodes = roots_legendre(N + 1)[0]
        a, b = theorem3_at_points(nodes, 'robust'), theorem3_at_points(nodes, 'qr')
        agree(a, b, f'order {N}')
        pc[N] = {'trace_y': round(a['trace_y'], 7), 'p_norm': round(a['p_norm'], 3)}
        if N == 20:
            order20_mre = max_real_eig_on_grid(a['K'])
        print(f'order {N}: {a["trace_y"]:.7f} {a["p_norm"]:.3f} ({time.time() - t0:.0f} s)',
              file=sys.stderr)
    dense = {}
    for N in (1, 2, 3):
        a = theorem3_dense(N)
        if a['status'] != 'optimal' or abs(a['trace_y'] - pc[N]['trace_y']) > 1e-6 * a['trace_y']:
            sys.exit(f'dense order {N}: {a} differs from the node form {pc[N]}')
        dense[N] = {'trace_y': round(a['trace_y'], 7)}
    wc_a = theorem3_at_points(np.array([-1.0, 1.0]), 'robust')
    wc_b = theorem3_at_points(np.array([-1.0, 1.0]), 'qr')
    agree(wc_a, wc_b, 'worst case')
    P0n = np.linalg.norm(P0, 2)
    K0 = -np.linalg.solve(R, B.T @ P0)
    mass = {N: float(roots_legendre(N + 1)[0].max()) for N in (1, 3, 5, 20)}
    eps = {S: round(float(beta_dist.ppf(1 - 1e-6, 25, S - 25 + 1)), 5)
           for S in (50, 200, 500, 1000, 2000)}
    doc = {
        'f16': {
            'source': 'the paper, eq. (f16): A(d) = A0 + d A1 (entries [0,2] and [1,2] '
                      'uncertain by +-40%), d ~ U[-1, 1], Q = diag(1e-1, 1e2, 1e-2, 1, 1e-3), '
                      'R = diag(1e2, 5e-3); typed into make_references.py',
            'matrices': {'A0': A0.tolist(), 'A1': A1.tolist(), 'B': B.tolist(),
                         'Q': Q.tolist(), 'R': R.tolist()},
            'open_loop_max_real_eig': {
                'how': 'numpy.linalg.eigvals of A0', 'value':
                    round(float(np.linalg.eigvals(A0).real.max()), 6)},
            'nominal_lqr': {
                'how': 'scipy.linalg.solve_continuous_are(A0, B, Q, R); u = K x, K = -R^-1 B^T P',
                'trace_y': round(float(np.trace(np.linalg.inv(P0))), 7),
                'p_norm': round(float(P0n), 4),
                'K': np.round(K0, 10).tolist()},
            'theorem3_pc': {'how': how_nodes, 'orders': pc},
            'theorem3_dense': {
                'how': 'the paper\'s Theorem 3 LMI as written, one block of size (N+1)(2n+m), '
                       'Galerkin matrix = the closed-form Legendre Jacobi matrix k/sqrt(4k^2-1), '
                       'same coordinates, cvxpy + CVXOPT; equal to the node form to 1e-6',
                'orders': dense},
            'order20_max_real_eig': {
                'how': 'max Re eig(A(d) + B K) over numpy.linspace(-1, 1, 2001) for the K = '
                       'W Y^-1 of the order-20 node-form solve above',
                'value': round(order20_mre, 5)},
            'worst_case': {
                'how': 'the same block form at d = -1 and d = +1 only (the LMI is affine in d, '
                       'so it then holds on [-1, 1]); both KKT solvers agree to 1e-7',
                'trace_y': round(wc_a['trace_y'], 7), 'p_norm': round(wc_a['p_norm'], 3),
                'max_real_eig': round(max_real_eig_on_grid(wc_a['K']), 6)},
            'pc_certified_mass': {
                'how': 'largest Gauss-Legendre node of N+1 points (scipy roots_legendre): the '
                       'mass of [-node, node] under U[-1, 1]',
                'orders': mass},
        },
        'scenario_epsilon': {
            'how': 'zeta = 25 decision variables, beta = 1e-6: the eps with '
                   'sum_{i<zeta} C(S,i) eps^i (1-eps)^(S-i) = beta, i.e. '
                   'scipy.stats.beta.ppf(1 - beta, zeta, S - zeta + 1)',
            'samples': eps},
    }
    print('# Reference values of the tests, none computed with pc_robust_ros.')
    print('# Generated by test/data/make_references.py; each entry says how (its "how" key).')
    print(yaml.safe_dump(doc, sort_keys=False, width=100), end='')


if __name__ == '__main__':
    main()
