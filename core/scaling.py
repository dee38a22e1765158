"""Coordinates in which the synthesis LMIs are well conditioned.

The F-16 problem is badly scaled: the nominal LQR solution P spans six decades
(eigenvalues from about 1e-3 to 7e2), Q spans 1e-3..1e2 and R 5e-3..1e2. Posed
in the model's own coordinates, the paper's LMI fails in Clarabel already at
order 1 (measured with cvxpy + Clarabel, see ``docs/numerics.md``). Every
program here is therefore posed in coordinates

    z = L^-1 x,   v = R^(1/2) u,

chosen from the nominal problem (the model at the mean of Δ), in which that
problem is well balanced:

``riccati``
    L L^T = P0^-1, P0 the nominal Riccati solution: the nominal Y is I.
``geometric``
    L L^T = the geometric mean of P0^-1 and the inverse of the objective's dual
    (from a Lyapunov equation of the nominal closed loop): the primal and the dual
    of max tr Y are balanced against each other.
``recentred``
    L L^T = an approximate solution of the problem itself, for problems whose
    solution lies far from the nominal one.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .errors import SynthesisError
from .model import UncertainModel
from .names import Objective

__all__ = ['Scaling', 'msqrt', 'factor', 'check_stabilizable', 'nominal_riccati',
           'nominal_cost', 'scalings',
           'recentred']

FloatArray = NDArray[np.float64]

#: Scalings kept per (model, objective, decay rate); the oldest is dropped beyond this.
_CACHE_SIZE = 256


@dataclass(frozen=True)
class Scaling:
    """Coordinates z = L^-1 x and v = R^(1/2) u, and the factor C_z = L^T Q^(1/2).

    Attributes
    ----------
    name
        ``riccati``, ``geometric`` or ``recentred``.
    L, Li
        The state transformation and its inverse.
    Rhi
        R^(-1/2).
    Cz
        A square-root factor of the state weight in z-coordinates,
        ``C_z C_z^T = L^T Q L``.
    """

    name: str
    L: FloatArray
    Li: FloatArray
    Rhi: FloatArray
    Cz: FloatArray

    def A(self, A: FloatArray) -> FloatArray:
        """Return L^-1 A L (batched)."""
        return self.Li @ A @ self.L

    def B(self, B: FloatArray) -> FloatArray:
        """Return L^-1 B R^(-1/2) (batched)."""
        return self.Li @ B @ self.Rhi

    def unscale(self, Yz: FloatArray, Wz: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Return Y = L Y_z L^T and W = R^(-1/2) W_z L^T."""
        return self.L @ Yz @ self.L.T, self.Rhi @ Wz @ self.L.T


def msqrt(M: FloatArray, power: float) -> FloatArray:
    """Return ``M ** power`` for a symmetric positive definite ``M`` (by eigenvalues)."""
    w, V = np.linalg.eigh(0.5 * (M + M.T))
    return (V * w**power) @ V.T


def factor(Q: FloatArray) -> FloatArray:
    """Return C with C C^T = Q, dropping the null space (Q may be semidefinite)."""
    w, V = np.linalg.eigh(Q)
    keep = w > 1e-14 * max(w.max(), 1e-300)
    return V[:, keep] * np.sqrt(w[keep])


def check_stabilizable(A: FloatArray, B: FloatArray, where: str, discrete: bool = False
                       ) -> None:
    """Raise SynthesisError when (A, B) has an uncontrollable unstable mode (PBH test).

    Unstable: Re λ >= 0 in continuous time, |λ| >= 1 in discrete time.
    """
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if (abs(lam) >= 1 - 1e-12) if discrete else (lam.real >= -1e-12):
            M = np.hstack([A - lam * np.eye(n), B.astype(complex)])
            s = np.linalg.svd(M, compute_uv=False)
            if s[-1] <= 1e-10 * max(s[0], 1.0):
                raise SynthesisError(
                    f'(A, B) is not stabilizable at {where}: the mode at λ = {lam:.4g} '
                    'is not controllable, so no gain can stabilise it')


def nominal_riccati(A: FloatArray, B: FloatArray, Q: FloatArray, R: FloatArray,
                    discrete: bool = False) -> FloatArray:
    """Return the stabilising solution P of the continuous (or discrete) Riccati equation.

    Q is regularised by 1e-9 of its largest entry, so that a semidefinite Q with
    an undetectable mode still gives a positive definite P.

    Raises
    ------
    SynthesisError
        When there is no stabilising, positive definite solution.
    """
    n = A.shape[0]
    Qs = Q + 1e-9 * max(float(np.abs(Q).max()), 1e-12) * np.eye(n)
    what = 'the nominal discrete Riccati equation' if discrete else 'the nominal Riccati equation'
    solve = sla.solve_discrete_are if discrete else sla.solve_continuous_are
    try:
        P = solve(A, B, Qs, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SynthesisError(f'{what} has no stabilising solution: {exc}') from None
    if not np.all(np.isfinite(P)) or np.linalg.eigvalsh(0.5 * (P + P.T)).min() <= 0:
        raise SynthesisError(f'{what} has no positive definite solution')
    return 0.5 * (P + P.T)


def nominal_cost(model: UncertainModel, alpha: float = 0.0) -> FloatArray:
    """Return the nominal LQR's P (continuous or discrete, as the model), decaying at alpha.

    In discrete time a decay rate alpha scales the plant by exp(alpha T / 2), as it
    shifts A by alpha / 2 in continuous time.
    """
    A0, B0 = model.nominal()
    if model.discrete:
        s = math.exp(0.5 * alpha * model.sample_time)
        return nominal_riccati(s * A0, s * B0, model.Q, model.R, discrete=True)
    return nominal_riccati(A0 + 0.5 * alpha * np.eye(model.n), B0, model.Q, model.R)


_CACHE: OrderedDict[tuple[str, Objective, float], list[Scaling]] = OrderedDict()


def scalings(model: UncertainModel, objective: Objective, alpha: float = 0.0) -> list[Scaling]:
    """Return the coordinate changes to try, best first (cached per model).

    They come from the nominal problem with the decay rate imposed, whose
    solution is the Riccati solution for A_0 + (alpha / 2) I.

    Raises
    ------
    SynthesisError
        When the nominal plant has no stabilising Riccati solution at all.
    """
    key = (model.hash, Objective(objective), float(alpha))
    if key not in _CACHE:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.popitem(last=False)
        _CACHE[key] = _compute(model, Objective(objective), float(alpha))
    return _CACHE[key]


def _compute(model: UncertainModel, objective: Objective, alpha: float) -> list[Scaling]:
    if model.discrete:
        return [_discrete_riccati(model, alpha)]
    A0, B0 = model.nominal()
    R = model.R
    try:
        A0 = A0 + 0.5 * alpha * np.eye(model.n)
        P0 = nominal_riccati(A0, B0, model.Q, R)
    except SynthesisError:
        # The nominal plant cannot decay at alpha; the solver will say whether the
        # robust problem can. Fall back to the coordinates of alpha = 0.
        A0 = A0 - 0.5 * alpha * np.eye(model.n)
        P0 = nominal_riccati(A0, B0, model.Q, R)
    Rhi = msqrt(R, -0.5)
    C = factor(model.Q)
    out: list[Scaling] = []
    # Geometric-mean scaling: balances the primal Y ~ P0^-1 against the dual of the
    # max-tr-Y (or min-tr-P) objective, Λ = P0 Λ̃ P0 with
    # A_cl Λ̃ + Λ̃ A_cl^T = -Y0 M Y0, M the objective weight in Y.
    try:
        K0 = -np.linalg.solve(R, B0.T @ P0)
        Acl = A0 + B0 @ K0
        Y0 = np.linalg.inv(P0)
        M = np.eye(model.n) if objective is Objective.TRACE_Y else P0 @ P0
        Lt = sla.solve_continuous_lyapunov(Acl, -(Y0 @ M @ Y0))
        Lam = P0 @ (0.5 * (Lt + Lt.T)) @ P0
        Yh, Yhi = msqrt(Y0, 0.5), msqrt(Y0, -0.5)
        G = Yh @ msqrt(Yhi @ np.linalg.inv(Lam) @ Yhi, 0.5) @ Yh
        L = msqrt(G, 0.5)
        if np.all(np.isfinite(L)) and np.linalg.cond(L) < 1e12:
            out.append(Scaling('geometric', L, np.linalg.inv(L), Rhi, L.T @ C))
    except (np.linalg.LinAlgError, ValueError):
        pass
    L = msqrt(P0, -0.5)
    riccati = Scaling('riccati', L, np.linalg.inv(L), Rhi, L.T @ C)
    # The geometric mean is derived for max tr Y; min tr P does better in the
    # Riccati coordinates (measured on the F-16, orders 1..20).
    return out + [riccati] if objective is Objective.TRACE_Y else [riccati] + out


def _discrete_riccati(model: UncertainModel, alpha: float) -> Scaling:
    """Return the nominal discrete Riccati coordinates (with the decay rate, else without)."""
    try:
        P0 = nominal_cost(model, alpha)
    except SynthesisError:
        P0 = nominal_cost(model, 0.0)
    L = msqrt(P0, -0.5)
    return Scaling('riccati', L, np.linalg.inv(L), msqrt(model.R, -0.5), L.T @ factor(model.Q))


def recentred(sc: Scaling, Yz: FloatArray) -> Scaling | None:
    """Return coordinates centred on an approximate solution ``Y_z`` (in ``sc``'s coordinates).

    The new L has L L^T = Y = L_sc Y_z L_sc^T, so that the solution is I there; None
    when ``Y_z`` is not finite or has no positive eigenvalue.
    """
    Y = sc.L @ Yz @ sc.L.T
    w, U = np.linalg.eigh(0.5 * (Y + Y.T))
    if not np.all(np.isfinite(w)) or w.max() <= 0:
        return None
    w = np.maximum(w, 1e-10 * w.max())
    L = (U * np.sqrt(w)) @ U.T
    Cq = np.linalg.solve(sc.L.T, sc.Cz)  # Q^(1/2) factor in x-coordinates
    return Scaling('recentred', L, np.linalg.inv(L), sc.Rhi, L.T @ Cq)
