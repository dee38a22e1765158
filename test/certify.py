"""Certify an LMI optimum from a solver's primal and dual, trusting no solver status.

For ``max tr Y`` subject to the continuous-time Theorem 3 LMI at a set of plants,

    lin_j(Y, W) + Y Q Y + Wᵀ R W ⪯ 0,   lin_j = A_j Y + Y A_jᵀ + B_j W + Wᵀ B_jᵀ,

(the paper's Schur form with the -Q⁻¹ and -R⁻¹ blocks is the same set), this module
gives two numbers that bracket the optimum tr Y*, each checked in numpy:

- a *lower bound*: tr Y of a point verified feasible by eigenvalues. A point that
  violates the LMI by ε (rounding, a solver's tolerance) is shrunk to t (Y, W): the
  LMI at t x is t (lin + quad) - t (1 - t) quad, which is ⪯ 0 once
  (1 - t) λ_min(quad) ≥ ε, since quad = YQY + WᵀRW ≻ 0 when Y ≻ 0 and Q ≻ 0;
- an *upper bound*, by weak duality with any multipliers Z_j ⪰ 0 (a solver's dual,
  polished: written Z_j = V_j S_j V_jᵀ on the range V_j of its eigenvalues above
  1e-9 of the largest, S_j is corrected by least squares to make the dual residual
  vanish, then clipped to the PSD cone): for feasible x, tr Y ≤ tr Y - Σ_j ⟨Z_j, F_j(x)⟩ =
  -Σ_j ⟨Z_j, F_j0⟩ + r(x), with r the dual residual, a linear functional bounded by
  ‖r‖ ‖(Y, W)‖_F. Every feasible point has ‖(Y, W)‖_F ≤ 2 ‖(A_j, B_j)‖_F / μ,
  μ = min(λ_min Q, λ_min R), because tr(quad) ≥ μ ‖(Y, W)‖²_F and
  tr(lin_j) ≥ -2 ‖(A_j, B_j)‖_F ‖(Y, W)‖_F.

A test then asserts that the package's own value lies in the bracket and that the
bracket is narrow: that proves the value optimal to the bracket's width, whatever any
solver said of itself.
"""

from __future__ import annotations

import numpy as np


def schur_lmi(a: np.ndarray, b: np.ndarray, Q: np.ndarray, R: np.ndarray, Y, W):
    """Return the paper's Schur form [[lin, Y, Wᵀ], [Y, -Q⁻¹, 0], [W, 0, -R⁻¹]] in numpy."""
    n, m = b.shape
    lin = a @ Y + Y @ a.T + b @ W + W.T @ b.T
    return np.block([[lin, Y, W.T],
                     [Y, -np.linalg.inv(Q), np.zeros((n, m))],
                     [W, np.zeros((m, n)), -np.linalg.inv(R)]])


def quadratic_lmi(a, b, Q, R, Y, W) -> np.ndarray:
    """Return lin + YQY + WᵀRW for a batch of plants (a: (J, n, n), b: (J, n, m))."""
    AY = a @ Y + b @ W
    return AY + AY.transpose(0, 2, 1) + Y @ Q @ Y + W.T @ R @ W


def feasible_lower_bound(a, b, Q, R, Y, W) -> tuple[float, float]:
    """Return tr(t Y) for the largest t ≤ 1 at which (t Y, t W) is verified feasible, and t."""
    M = quadratic_lmi(a, b, Q, R, Y, W)
    eps = max(0.0, float(np.linalg.eigvalsh(M).max()))
    quad = Y @ Q @ Y + W.T @ R @ W
    low = float(np.linalg.eigvalsh(quad).min())
    if not low > 0:
        raise AssertionError(f'Y W-quadratic term not positive definite (λ_min {low:.3g})')
    t = 1.0 - eps / low if eps > 0 else 1.0
    for _ in range(60):
        if np.linalg.eigvalsh(quadratic_lmi(a, b, Q, R, t * Y, t * W)).max() <= 0.0:
            return t * float(np.trace(Y)), t
        t -= max(1e-15, 2 * (1.0 - t))
    raise AssertionError('no shrink of the point is feasible')


def _directions(n: int, m: int):
    """Yield the unit directions (Y, W) of the decision variables, and their norm weights."""
    for i in range(n):
        for k in range(i, n):
            E = np.zeros((n, n))
            E[i, k] = E[k, i] = 1.0
            yield E, np.zeros((m, n))
    for i in range(m):
        for k in range(n):
            E = np.zeros((m, n))
            E[i, k] = 1.0
            yield np.zeros((n, n)), E


def dual_upper_bound(a, b, Q, R, Zs) -> float:
    """Return the weak-duality bound on max tr Y from multipliers Zs of the Schur form."""
    J, n, m = b.shape
    zero_y, zero_w = np.zeros((n, n)), np.zeros((m, n))
    F0 = np.stack([schur_lmi(a[j], b[j], Q, R, zero_y, zero_w) for j in range(J)])
    dirs = list(_directions(n, m))
    F = np.stack([np.stack([schur_lmi(a[j], b[j], Q, R, Y, W) for Y, W in dirs]) - F0[j]
                  for j in range(J)])                                  # (J, k, size, size)
    c = np.array([np.trace(Y) for Y, _ in dirs])

    # Polish: Z_j = V_j S_j V_jᵀ on its range, S_j corrected to Σ_j <Z_j, F_ji> = c_i.
    ranges, rows = [], []
    for Z, Fj in zip(Zs, F, strict=True):
        lam, V = np.linalg.eigh(0.5 * (Z + Z.T))
        V, lam = V[:, lam > 1e-9 * max(lam.max(), 1e-300)], lam[lam > 1e-9 * lam.max()]
        iu = np.triu_indices(V.shape[1])
        G = np.einsum('ap,kab,bq->kpq', V, Fj, V)
        G = G + G.transpose(0, 2, 1) - G * np.eye(V.shape[1])      # so that <S, .> uses iu
        ranges.append((V, iu, np.diag(lam)[iu]))
        rows.append(G[:, iu[0], iu[1]])
    Amat = np.hstack(rows)
    s0 = np.concatenate([r[2] for r in ranges])
    s = s0 + np.linalg.lstsq(Amat, c - Amat @ s0, rcond=None)[0]
    blocks, off = [], 0
    for V, iu, _ in ranges:
        k = V.shape[1]
        S = np.zeros((k, k))
        S[iu] = s[off:off + iu[0].size]
        off += iu[0].size
        S = S + S.T - np.diag(np.diag(S))
        lam, U = np.linalg.eigh(S)
        S = (U * np.clip(lam, 0.0, None)) @ U.T
        blocks.append(V @ S @ V.T)

    offset = -sum(float(np.sum(Z * F0[j])) for j, Z in enumerate(blocks))
    r = c - np.einsum('jkab,jab->k', F, np.stack(blocks))
    # r as matrices (R_Y, R_W) with r(Y, W) = <R_Y, Y> + <R_W, W>, for the Frobenius bound.
    RY, RW = np.zeros((n, n)), np.zeros((m, n))
    for ri, (Y, W) in zip(r, dirs, strict=True):
        RY += ri * Y / np.sum(Y * Y) if Y.any() else 0.0
        RW += ri * W if W.any() else 0.0
    mu = min(np.linalg.eigvalsh(Q).min(), np.linalg.eigvalsh(R).min())
    radius = min(2 * np.sqrt(np.sum(a[j] ** 2) + np.sum(b[j] ** 2)) / mu for j in range(J))
    return offset + float(np.sqrt(np.sum(RY ** 2) + np.sum(RW ** 2))) * radius
