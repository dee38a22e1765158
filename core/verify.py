"""Checks made after every synthesis: stability over the support and the expected cost.

A PC or MC certificate holds at (the hull of) its nodes or samples, not for
every Δ. These checks look at the gain itself over the whole support: the
largest real part of eig(A(Δ) + B(Δ)K) on a dense grid (d = 1) or a large
seeded sample (d > 1), and the exact expected cost E[tr P_Δ(K)] from the
per-Δ Lyapunov equations, by high-order Gauss quadrature.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .model import UncertainModel
from .pc import generate_expansion

__all__ = ['verification_points', 'verification_set', 'max_real_eig', 'expected_cost',
           'verify_gain', 'GRID_POINTS', 'SAMPLE_POINTS', 'SAMPLE_SEED']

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


def closed_loop(model: UncertainModel, K: FloatArray, points: FloatArray) -> FloatArray:
    """Return A(Δ) + B(Δ)K at each point, shape ``(q, n, n)``."""
    A, B = model.matrices(points)
    return A + B @ K


def max_real_eig(model: UncertainModel, K: FloatArray, points: FloatArray) -> FloatArray:
    """Return max Re eig(A(Δ) + B(Δ)K) at each point."""
    return np.linalg.eigvals(closed_loop(model, K, points)).real.max(axis=1)


def _lyapunov_traces(Acl: FloatArray, QK: FloatArray) -> FloatArray:
    """Return tr P for A^T P + P A + QK = 0, for each A in the batch (inf if unstable)."""
    q, n, _ = Acl.shape
    out = np.full(q, math.inf)
    stable = np.linalg.eigvals(Acl).real.max(axis=1) < 0
    if not stable.any():
        return out
    As = Acl[stable]
    if n <= 12:
        eye = np.eye(n)
        # vec(A^T P + P A) = (I ⊗ A^T + A^T ⊗ I) vec(P), row-major vec, batched.
        At = As.transpose(0, 2, 1)
        L = np.einsum('ij,qkl->qikjl', eye, At).reshape(-1, n * n, n * n) + \
            np.einsum('qij,kl->qikjl', At, eye).reshape(-1, n * n, n * n)
        rhs = np.broadcast_to(-QK.reshape(n * n), (As.shape[0], n * n))
        P = np.linalg.solve(L, rhs[..., None])[..., 0].reshape(-1, n, n)
    else:
        P = np.stack([sla.solve_continuous_lyapunov(a.T, -QK) for a in As])
    out[stable] = np.trace(P, axis1=1, axis2=2)
    return out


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
    traces = _lyapunov_traces(closed_loop(model, K, nodes), QK)
    how = f'Gauss quadrature, {nodes_per_dim} nodes per parameter ({nodes.shape[0]} in all)'
    if not np.all(np.isfinite(traces)):
        return math.inf, how + '; unstable at a node'
    return float(weights @ traces), how


def verification_set(model: UncertainModel) -> tuple[FloatArray, str, FloatArray, FloatArray]:
    """Return the verification points, their description, and A, B at each of them.

    Computed once per synthesis and shared by the checks of the gain and of the
    certificate (for d > 1 it is a 20000-point sample).
    """
    pts, desc = verification_points(model)
    A, B = model.matrices(pts)
    return pts, desc, A, B


def verify_gain(model: UncertainModel, K: FloatArray,
                vset: tuple[FloatArray, str, FloatArray, FloatArray] | None = None
                ) -> dict[str, Any]:
    """Check a gain over the model's support (on ``vset``, from :func:`verification_set`).

    Returns
    -------
    dict
        ``max_real_eig`` (largest real part of the closed-loop eigenvalues),
        ``argmax_delta`` (where), ``robustly_stable``, ``verification_set``,
        ``expected_cost`` (E[tr P_Δ(K)]) and ``expected_cost_method``.
    """
    pts, desc, A, B = vset if vset is not None else verification_set(model)
    mre = np.linalg.eigvals(A + B @ K).real.max(axis=1)
    i = int(np.argmax(mre))
    cost, how = expected_cost(model, K)
    return {
        'max_real_eig': float(mre[i]),
        'argmax_delta': pts[i].tolist(),
        'robustly_stable': bool(mre[i] < 0),
        'unstable_fraction': float(np.mean(mre >= 0)),
        'verification_set': desc,
        'expected_cost': cost,
        'expected_cost_method': how,
    }
