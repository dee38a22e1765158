"""Certify an LMI optimum from a solver's primal and dual, trusting no solver status.

For ``max tr Y`` subject to the continuous-time Theorem 3 LMI at a set of plants, or on
a Galerkin system with 𝒴 = I_N ⊗ Y and 𝒲 = I_N ⊗ W,

    lin_j(𝒴, 𝒲) + 𝒴 Q̄ 𝒴 + 𝒲ᵀ R̄ 𝒲 ⪯ 0,   lin_j = A_j 𝒴 + 𝒴 A_jᵀ + B_j 𝒲 + 𝒲ᵀ B_jᵀ,

(the paper's Schur forms, with -Q⁻¹ and -R⁻¹ blocks or with square-root factors and -I,
describe the same set), this module gives two numbers that bracket the optimum tr Y*,
each checked in numpy:

- a *lower bound*: tr Y of a point verified feasible by eigenvalues. A point that
  violates the LMI by ε (rounding, a solver's tolerance) is shrunk to t (Y, W): the
  LMI at t x is t (lin + quad) - t (1 - t) quad, which is ⪯ 0 once
  (1 - t) λ_min(quad) ≥ ε, since quad ≻ 0 when Y ≻ 0 and Q ≻ 0;
- an *upper bound*, by weak duality with any multipliers Z_j ⪰ 0 of a Schur form
  F_j(x) ⪯ 0 (a solver's dual clipped to the PSD cone, or the same polished: written
  Z_j = V_j S_j V_jᵀ on the range V_j of its eigenvalues above 1e-9 of the largest, S_j
  corrected by least squares to make the dual residual vanish, then clipped; the
  smaller of the two bounds counts): for feasible x,
  tr Y ≤ tr Y - Σ_j ⟨Z_j, F_j(x)⟩ = -Σ_j ⟨Z_j, F_j(0)⟩ + r(x), with r the dual
  residual, a linear functional bounded by ‖r‖ ‖(Y, W)‖_F. Every feasible point has
  ‖(Y, W)‖_F ≤ 2 ‖(A_j, B_j)‖_F / (√N μ), μ = min(λ_min Q, λ_min R), because
  tr(quad) ≥ N μ ‖(Y, W)‖²_F and tr(lin_j) ≥ -2 ‖(A_j, B_j)‖_F √N ‖(Y, W)‖_F.

A test then asserts that the package's own value lies in the bracket and that the
bracket is narrow: that proves the value optimal to the bracket's width, whatever any
solver said of itself.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np


def lift(N: int, Y: np.ndarray, W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return I_N ⊗ Y and I_N ⊗ W."""
    eye = np.eye(N)
    return np.kron(eye, Y), np.kron(eye, W)


def inverse_schur_lmi(a: np.ndarray, b: np.ndarray, Q: np.ndarray, R: np.ndarray, Y, W):
    """Return the Schur form [[lin, Y, Wᵀ], [Y, -Q⁻¹, 0], [W, 0, -R⁻¹]] in numpy (N = 1)."""
    n, m = b.shape
    lin = a @ Y + Y @ a.T + b @ W + W.T @ b.T
    return np.block([[lin, Y, W.T],
                     [Y, -np.linalg.inv(Q), np.zeros((n, m))],
                     [W, np.zeros((m, n)), -np.linalg.inv(R)]])


def quadratic_lmi(a, b, Q, R, Y, W, N: int = 1) -> np.ndarray:
    """Return lin + 𝒴Q̄𝒴 + 𝒲ᵀR̄𝒲 for a batch of plants (a: (J, Nn, Nn), b: (J, Nn, Nm))."""
    Yb, Wb = lift(N, Y, W)
    Qb, Rb = lift(N, Q, R)
    AY = a @ Yb + b @ Wb
    return AY + AY.transpose(0, 2, 1) + Yb @ Qb @ Yb + Wb.T @ Rb @ Wb


def feasible_lower_bound(a, b, Q, R, Y, W, N: int = 1) -> tuple[float, float]:
    """Return tr(t Y) for the largest t ≤ 1 at which (t Y, t W) is verified feasible, and t."""
    M = quadratic_lmi(a, b, Q, R, Y, W, N)
    eps = max(0.0, float(np.linalg.eigvalsh(M).max()))
    low = float(np.linalg.eigvalsh(Y @ Q @ Y + W.T @ R @ W).min())
    if not low > 0:
        raise AssertionError(f'the quadratic term is not positive definite (λ_min {low:.3g})')
    t = 1.0 - eps / low if eps > 0 else 1.0
    for _ in range(60):
        if np.linalg.eigvalsh(quadratic_lmi(a, b, Q, R, t * Y, t * W, N)).max() <= 0.0:
            return t * float(np.trace(Y)), t
        t -= max(1e-15, 2 * (1.0 - t))
    raise AssertionError('no shrink of the point is feasible')


def feasible_radius(a, b, Q, R, N: int = 1) -> float:
    """Return a bound on ‖(Y, W)‖_F over the feasible set (see the module docstring)."""
    mu = min(np.linalg.eigvalsh(Q).min(), np.linalg.eigvalsh(R).min())
    norms = [np.sqrt(np.sum(aj ** 2) + np.sum(bj ** 2)) for aj, bj in zip(a, b, strict=True)]
    return 2 * min(norms) / (np.sqrt(N) * mu)


def _directions(n: int, m: int):
    """Yield the unit directions (Y, W) of the decision variables."""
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


def dual_upper_bound(forms: Sequence[Callable[[np.ndarray, np.ndarray], np.ndarray]],
                     Zs: Sequence[np.ndarray], n: int, m: int, radius: float) -> float:
    """Return the weak-duality bound on max tr Y subject to ``form_j(Y, W) ⪯ 0`` for all j.

    ``forms`` are the affine Schur forms F_j(Y, W) whose multipliers the solver gave as
    ``Zs``; ``radius`` bounds ‖(Y, W)‖_F on the feasible set (:func:`feasible_radius`).
    """
    zero_y, zero_w = np.zeros((n, n)), np.zeros((m, n))
    dirs = list(_directions(n, m))
    F0 = [form(zero_y, zero_w) for form in forms]
    F = [np.stack([form(Y, W) for Y, W in dirs]) - f0 for form, f0 in zip(forms, F0, strict=True)]
    c = np.array([np.trace(Y) for Y, _ in dirs])

    def bound(blocks: list[np.ndarray]) -> float:
        offset = -sum(float(np.sum(Z * f0)) for Z, f0 in zip(blocks, F0, strict=True))
        r = c - sum(np.einsum('kab,ab->k', Fj, Z) for Fj, Z in zip(F, blocks, strict=True))
        # r as matrices (R_Y, R_W) with r(Y, W) = <R_Y, Y> + <R_W, W>, for the Frobenius
        # bound.
        RY, RW = np.zeros((n, n)), np.zeros((m, n))
        for ri, (Y, W) in zip(r, dirs, strict=True):
            if Y.any():
                RY += ri * Y / np.sum(Y * Y)
            else:
                RW += ri * W
        return offset + float(np.sqrt(np.sum(RY ** 2) + np.sum(RW ** 2))) * radius

    return min(bound([_psd(Z) for Z in Zs]), bound(_polished(Zs, F, c)))


def _psd(Z: np.ndarray) -> np.ndarray:
    lam, U = np.linalg.eigh(0.5 * (Z + Z.T))
    return (U * np.clip(lam, 0.0, None)) @ U.T


def _polished(Zs, F, c) -> list[np.ndarray]:
    """Z_j = V_j S_j V_jᵀ on its range, S_j corrected to Σ_j <Z_j, F_ji> = c_i, clipped."""
    ranges, rows = [], []
    for Z, Fj in zip(Zs, F, strict=True):
        lam, V = np.linalg.eigh(0.5 * (Z + Z.T))
        keep = lam > 1e-9 * max(lam.max(), 1e-300)
        V, lam = V[:, keep], lam[keep]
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
        blocks.append(V @ _psd(S + S.T - np.diag(np.diag(S))) @ V.T)
    return blocks
