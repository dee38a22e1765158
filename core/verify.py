"""Checks made after every synthesis: stability over the support and the expected cost.

A PC or MC certificate holds at (the hull of) its nodes or samples, not for
every Δ. These checks look at the gain itself over the whole support: the
largest real part of eig(A(Δ) + B(Δ)K) on a dense grid (d = 1) or a large
seeded sample (d > 1), and the exact expected cost E[tr P_Δ(K)] from the
per-Δ Lyapunov equations, by high-order Gauss quadrature.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .model import UncertainModel
from .pc import generate_expansion

__all__ = ['VerificationSet', 'verification_points', 'verification_set', 'max_real_eig',
           'lyapunov_solutions', 'expected_cost', 'verify_gain', 'GRID_POINTS', 'SAMPLE_POINTS',
           'SAMPLE_SEED']

FloatArray = NDArray[np.float64]

GRID_POINTS = 2001
SAMPLE_POINTS = 20_000
SAMPLE_SEED = 0xC0DE
#: Tail probability left out at each unbounded end of a support.
TAIL = 1e-6


def verification_points(model: UncertainModel) -> tuple[FloatArray, str]:
    """Return the points the gain is checked on, and a description of them."""
    if model.d == 1:
        dens = model.parameters[0].density
        if dens.bounded:
            lo, hi = dens.support
            pts = np.linspace(lo, hi, GRID_POINTS)
            return pts[:, None], f'grid of {GRID_POINTS} points on [{lo:g}, {hi:g}]'
        lo, hi = float(dens.ppf(TAIL)), float(dens.ppf(1 - TAIL))
        pts = np.linspace(lo, hi, GRID_POINTS)
        return pts[:, None], (f'grid of {GRID_POINTS} points on [{lo:.4g}, {hi:.4g}] (the '
                              f'{TAIL:g} and {1 - TAIL:g} quantiles; the support is unbounded)')
    rng = np.random.default_rng(SAMPLE_SEED)
    pts = np.column_stack([p.density.sample(rng, SAMPLE_POINTS) for p in model.parameters])
    corners = _box_corners(model)
    if corners is not None:
        pts = np.vstack([corners, pts])
        return pts, f'sample of {SAMPLE_POINTS} (seed {SAMPLE_SEED:#x}) plus the box vertices'
    return pts, f'sample of {SAMPLE_POINTS} (seed {SAMPLE_SEED:#x})'


def _box_corners(model: UncertainModel) -> FloatArray | None:
    if not model.bounded:
        return None
    sup = [p.density.support for p in model.parameters]
    return np.array([[sup[k][b] for k, b in enumerate(bits)]
                     for bits in np.ndindex(*(2,) * model.d)], dtype=float)


def max_real_eig(model: UncertainModel, K: FloatArray, points: FloatArray) -> FloatArray:
    """Return max Re eig(A(Δ) + B(Δ)K) at each point."""
    return np.linalg.eigvals(model.closed_loop(K, points)).real.max(axis=1)


def lyapunov_solutions(Acl: FloatArray, QK: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Solve A^T P + P A + QK = 0 for each stable A of a batch.

    Returns
    -------
    P, stable : numpy.ndarray
        ``P`` of shape ``(q, n, n)`` (NaN where A is not Hurwitz) and which A are.
    """
    q, n, _ = Acl.shape
    P = np.full((q, n, n), math.nan)
    stable = np.linalg.eigvals(Acl).real.max(axis=1) < 0
    if not stable.any():
        return P, stable
    As = Acl[stable]
    if n <= 12:
        eye = np.eye(n)
        # vec(A^T P + P A) = (I ⊗ A^T + A^T ⊗ I) vec(P), row-major vec, batched.
        At = As.transpose(0, 2, 1)
        L = np.einsum('ij,qkl->qikjl', eye, At).reshape(-1, n * n, n * n) + \
            np.einsum('qij,kl->qikjl', At, eye).reshape(-1, n * n, n * n)
        rhs = np.broadcast_to(-QK.reshape(n * n), (As.shape[0], n * n))
        P[stable] = np.linalg.solve(L, rhs[..., None])[..., 0].reshape(-1, n, n)
    else:
        P[stable] = np.stack([sla.solve_continuous_lyapunov(a.T, -QK) for a in As])
    return P, stable


def expected_cost(model: UncertainModel, K: FloatArray, nodes_per_dim: int | None = None
                  ) -> tuple[float, str]:
    """Return E[tr P_Δ(K)], the expected cost for E[x0 x0^T] = I, and how it was computed.

    ``P_Δ`` solves ``(A + BK)^T P + P (A + BK) + Q + K^T R K = 0`` at each Δ. The
    expectation uses a tensor Gauss rule of the model's density (64 nodes for
    one parameter). Infinite when the gain destabilises any quadrature node.
    """
    QK = model.Q + K.T @ model.R @ K
    if nodes_per_dim is None:
        nodes_per_dim = {1: 64, 2: 24, 3: 12}.get(model.d, 6)
    pc = generate_expansion(0, model.densities, 'tensor')
    nodes, weights = pc.quadrature(nodes_per_dim)
    P, stable = lyapunov_solutions(model.closed_loop(K, nodes), QK)
    traces = np.where(stable, np.trace(np.nan_to_num(P), axis1=1, axis2=2), math.inf)
    how = f'Gauss quadrature, {nodes_per_dim} nodes per parameter ({nodes.shape[0]} in all)'
    if not np.all(np.isfinite(traces)):
        return math.inf, how + '; unstable at a node'
    return float(weights @ traces), how


@dataclass(frozen=True)
class VerificationSet:
    """The points a gain is checked on, and the plant matrices at each of them.

    Attributes
    ----------
    points
        Δ, shape ``(q, d)``.
    description
        What the points are (a grid, a seeded sample, ...).
    A, B
        A(Δ) and B(Δ) at the points, shapes ``(q, n, n)`` and ``(q, n, m)``.
    """

    points: FloatArray
    description: str
    A: FloatArray
    B: FloatArray


def verification_set(model: UncertainModel) -> VerificationSet:
    """Return the verification points and A, B at each of them.

    Computed once per synthesis and shared by the checks of the gain and of the
    certificate (for d > 1 it is a 20000-point sample).
    """
    pts, desc = verification_points(model)
    A, B = model.matrices(pts)
    return VerificationSet(pts, desc, A, B)


def verify_gain(model: UncertainModel, K: FloatArray, vset: VerificationSet | None = None
                ) -> dict[str, Any]:
    """Check a gain over the model's support (on ``vset``, from :func:`verification_set`).

    Returns
    -------
    dict
        ``max_real_eig`` (largest real part of the closed-loop eigenvalues),
        ``argmax_delta`` (where), ``robustly_stable``, ``verification_set``,
        ``expected_cost`` (E[tr P_Δ(K)]) and ``expected_cost_method``.
    """
    vset = vset if vset is not None else verification_set(model)
    mre = np.linalg.eigvals(vset.A + vset.B @ K).real.max(axis=1)
    i = int(np.argmax(mre))
    cost, how = expected_cost(model, K)
    return {
        'max_real_eig': float(mre[i]),
        'argmax_delta': vset.points[i].tolist(),
        'robustly_stable': bool(mre[i] < 0),
        'unstable_fraction': float(np.mean(mre >= 0)),
        'verification_set': vset.description,
        'expected_cost': cost,
        'expected_cost_method': how,
    }
