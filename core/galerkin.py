"""Galerkin projection of the uncertain model onto a polynomial-chaos basis.

With ``Phi_n = Phi ⊗ I_n`` (paper, Section II-A) and an orthonormal basis,

    Ā = E[Phi_n A(Δ) Phi_n^T] = I ⊗ A_0 + sum_k T_k ⊗ A_k,   T_k = E[Phi Phi^T g_k(Δ)],

and B̄ likewise; Q̄ = I ⊗ Q and R̄ = I ⊗ R because E[Phi Phi^T] = I.

When the T_k commute they share an orthonormal eigenbasis V, and the congruence
``V ⊗ I`` turns Ā into blkdiag(A_0 + sum_k mu_kj A_k) while leaving I ⊗ Y,
I ⊗ W, Q̄ and R̄ unchanged. The PC LMIs of Theorems 1-3 then split *exactly*
into N + 1 small blocks, one per joint eigenvalue mu_j (the Gauss nodes, for
affine dependence); see :mod:`pc_robust_ros.core.problem`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from .errors import ArgumentError, ModelError
from .model import UncertainModel
from .pc import PolynomialChaos
from .region import hull_vertices
from .structure import DependenceTerm
from .zoh import ZohTerm

__all__ = ['GalerkinModel', 'galerkin', 'galerkin_closed_loop']

FloatArray = NDArray[np.float64]

# Relative size of a commutator below which the Galerkin matrices count as commuting.
COMMUTE_TOL = 1e-10
#: Nodes of the Gauss rule of one non-polynomial term, beyond which fewer points
#: per parameter are used.
NONPOLYNOMIAL_NODES = 2_000_000
#: Seed of the weights of the generic combination that diagonalises commuting matrices.
_WEIGHT_SEED = 0x5EED
#: Change between two Gauss rules below which held-plant Galerkin matrices count as converged.
HELD_RTOL = 1e-13


@dataclass(frozen=True)
class GalerkinModel:
    """The Galerkin-projected model: Ā, B̄, Q̄, R̄ and their structure.

    Attributes
    ----------
    model, pc
        The model and basis it was projected on.
    T
        One symmetric ``(N + 1) x (N + 1)`` matrix ``E[Phi Phi^T g_k]`` per term.
    """

    model: UncertainModel
    pc: PolynomialChaos
    T: tuple[FloatArray, ...]

    @property
    def terms(self) -> int:
        """Return the number of basis terms ``N + 1``."""
        return self.pc.size

    @cached_property
    def Abar(self) -> FloatArray:
        """Return Ā, of size ``(N + 1) n``."""
        s = self.model.structure
        out = np.kron(np.eye(self.terms), s.A0)
        for T, t in zip(self.T, s.terms, strict=True):
            out += np.kron(T, t.A)
        return out

    @cached_property
    def Bbar(self) -> FloatArray:
        """Return B̄, of size ``(N + 1) n x (N + 1) m``."""
        s = self.model.structure
        out = np.kron(np.eye(self.terms), s.B0)
        for T, t in zip(self.T, s.terms, strict=True):
            out += np.kron(T, t.B)
        return out

    @cached_property
    def Qbar(self) -> FloatArray:
        """Return Q̄ = I ⊗ Q."""
        return np.kron(np.eye(self.terms), self.model.Q)

    @cached_property
    def Rbar(self) -> FloatArray:
        """Return R̄ = I ⊗ R."""
        return np.kron(np.eye(self.terms), self.model.R)

    @cached_property
    def commutator(self) -> float:
        """Return the largest relative commutator ``|T_i T_j - T_j T_i| / (|T_i| |T_j|)``."""
        return _commutator(self.T)

    @property
    def commuting(self) -> bool:
        """Return True when the Galerkin matrices commute, so the LMI splits exactly."""
        return self.commutator <= COMMUTE_TOL

    @cached_property
    def joint_eigenvalues(self) -> FloatArray | None:
        """Return the joint eigenvalues ``mu``, shape ``(N + 1, r)``, or None.

        Row j holds the value of every ``g_k`` in block j of the exact split.
        None when the matrices do not commute (or cannot be diagonalised together).
        """
        if not self.commuting:
            return None
        if not self.T:
            return np.zeros((self.terms, 0))
        joint = _diagonalise(self.T)
        return None if joint is None else joint[0]

    @cached_property
    def node_directions(self) -> FloatArray | None:
        """Return the basis-space directions of the extreme Gauss nodes, ``(N + 1, s)``, or None.

        The Galerkin matrices of the parameters themselves, ``E[Phi Phi^T Δ_i]``,
        commute for one parameter and for tensor bases: their joint eigenvectors
        are the Gauss nodes of the basis (the exact split of an affine model). The
        columns returned are those at the vertices of the nodes' hull, the blocks
        that the hull reduction keeps. A coupled (non-affine) LMI is nearly split
        in these coordinates, so these directions are where it is active: they
        seed its active subspace (:mod:`pc_robust_ros.core.subspace`). None when
        the matrices do not commute (total-degree bases in several parameters).
        """
        points = self.pc.exact_points([1])[0]
        J = tuple(self.pc.project(lambda x, i=i: x[:, i], [i], [points])
                  for i in range(self.pc.d))
        joint = _diagonalise(J) if _commutator(J) <= COMMUTE_TOL else None
        if joint is None:
            return None
        mu, V = joint
        return V[:, hull_vertices(mu)[0]]

    def block_nodes(self) -> FloatArray | None:
        """Return the blocks as points in Δ (the Gauss nodes), when the model is affine."""
        mu = self.joint_eigenvalues
        s = self.model.structure
        if mu is None or not s.affine:
            return None
        nodes = np.tile(self.model.mean_point(), (self.terms, 1))
        for k, t in enumerate(s.terms):
            nodes[:, t.exponents.index(1)] = mu[:, k]  # type: ignore[union-attr]
        return nodes


def _commutator(Ts: tuple[FloatArray, ...]) -> float:
    """Return the largest relative commutator of symmetric matrices (one batch per row)."""
    if len(Ts) < 2:
        return 0.0
    S = np.stack(Ts)
    norms = np.linalg.norm(S, 2, axis=(1, 2))
    worst = 0.0
    for i in range(len(Ts) - 1):
        a, b = S[i], S[i + 1:]
        C = np.linalg.norm(a @ b - b @ a, 2, axis=(1, 2))
        scale = np.maximum(norms[i] * norms[i + 1:], 1e-300)
        worst = max(worst, float((C / scale).max()))
    return worst


def _diagonalise(Ts: tuple[FloatArray, ...]) -> tuple[FloatArray, FloatArray] | None:
    """Return the joint eigenvalues ``(N + 1, r)`` and eigenvectors of commuting matrices.

    None when the eigenvectors of a generic combination do not diagonalise every one.
    """
    # A generic combination has simple eigenvalues; its eigenvectors then
    # diagonalise every T_k. The weights are seeded random numbers: the earlier
    # 1/(k + √2) had w_0 = w_1 + w_2, so three matrices with one spectrum (a tensor
    # basis in three parameters of one density) gave repeated eigenvalues.
    weights = np.random.default_rng(_WEIGHT_SEED).uniform(1.0, 2.0, len(Ts))
    scales = [max(np.linalg.norm(T, 2), 1e-300) for T in Ts]
    C = sum(w * T / s for w, T, s in zip(weights, Ts, scales, strict=True))
    _, V = np.linalg.eigh(C)
    mu = np.empty((Ts[0].shape[0], len(Ts)))
    for k, T in enumerate(Ts):
        D = V.T @ T @ V
        off = D - np.diag(np.diag(D))
        if np.linalg.norm(off, 2) > 1e-8 * scales[k]:
            return None
        mu[:, k] = np.diag(D)
    return mu, V


def _rule_for(t: DependenceTerm, pc: PolynomialChaos, names: tuple[str, ...]
              ) -> tuple[list[int], list[int]]:
    """Return the parameters a term depends on and the Gauss points for each.

    A monomial of degree q in a parameter is projected exactly (``p + (q + 2) // 2``
    points). A non-polynomial term gets ``p + 40`` points per parameter, fewer when
    it depends on so many parameters that the rule would exceed
    ``NONPOLYNOMIAL_NODES`` nodes (never fewer than ``p + 12``; see
    ``docs/numerics.md`` §8).
    """
    if t.exponents is not None:
        variables = [k for k, e in enumerate(t.exponents) if e]
        return variables, [pc.exact_points([t.exponents[k]])[0] for k in variables]
    assert t.expr is not None
    used = t.expr.names()
    variables = [k for k, name in enumerate(names) if name in used]
    if not variables:
        return [], []
    per = int(NONPOLYNOMIAL_NODES ** (1.0 / len(variables)))
    n = max(pc.order + 12, min(pc.order + 40, per))
    return variables, [n] * len(variables)


def galerkin(model: UncertainModel, pc: PolynomialChaos) -> GalerkinModel:
    """Project a model onto a basis (exactly, for polynomial dependence).

    Parameters
    ----------
    model
        The uncertain model.
    pc
        An orthonormal basis for the model's parameters.

    Returns
    -------
    GalerkinModel

    Raises
    ------
    ArgumentError
        If the basis does not match the model's densities.
    ModelError
        If a term of the model is not finite at a quadrature node.
    """
    if tuple(pc.densities) != model.densities:
        raise ArgumentError('the basis densities do not match the model parameters')
    terms = model.structure.terms
    held = [k for k, t in enumerate(terms) if isinstance(t, ZohTerm)]
    Ts: list[FloatArray | None] = [None] * len(terms)
    for k, t in enumerate(terms):
        if k in held:
            continue
        variables, points = _rule_for(t, pc, model.names)

        def g(x: FloatArray, t: DependenceTerm = t) -> FloatArray:
            return t.evaluate(x, model.names)

        Ts[k] = pc.project(g, variables, points)
    if held:
        for k, G in zip(held, _held_projections([terms[k] for k in held], pc, model.names),
                        strict=True):
            Ts[k] = G
    out = []
    for t, G in zip(terms, Ts, strict=True):
        assert G is not None
        if not np.all(np.isfinite(G)):
            raise ModelError(f'the term {t.label} is not finite at a quadrature node')
        # Entries that are zero in exact arithmetic come out as rounding noise
        # (~1e-17); left in, they make near-empty LMI rows that upset solvers'
        # equilibration.
        G[np.abs(G) < 64 * np.finfo(float).eps * max(np.abs(G).max(), 1e-300)] = 0.0
        out.append(G)
    return GalerkinModel(model=model, pc=pc, T=tuple(out))


def _held_projections(terms: list[DependenceTerm], pc: PolynomialChaos,
                      names: tuple[str, ...]) -> list[FloatArray]:
    """Project the entries of a zero-order-hold plant by Gauss rules grown until converged.

    The entries of ``expm([[A, B], [0, 0]] T)`` are entire functions of Δ, so Gauss
    rules converge geometrically. The rule: ``p + 1 + e`` points per parameter with
    e = 8, 16, 32, ...; stop when every Galerkin matrix changes by at most
    ``HELD_RTOL`` of the largest entry between two rules (or when the next rule would
    exceed ``NONPOLYNOMIAL_NODES`` nodes, keeping the last).
    """
    variables = list(terms[0].variables)  # type: ignore[attr-defined]
    if not variables:
        return [np.zeros((pc.size, pc.size)) for _ in terms]

    def project(extra: int) -> list[FloatArray]:
        points = [pc.order + 1 + extra] * len(variables)
        return [pc.project(lambda x, t=t: t.evaluate(x, names), variables, points)
                for t in terms]

    extra = 8
    last = project(extra)
    while (pc.order + 1 + 2 * extra) ** len(variables) <= NONPOLYNOMIAL_NODES:
        extra *= 2
        now = project(extra)
        scale = max(max(float(np.abs(G).max()) for G in now), 1e-300)
        change = max(float(np.abs(a - b).max()) for a, b in zip(now, last, strict=True))
        last = now
        if change <= HELD_RTOL * scale:
            break
    return last


def galerkin_closed_loop(gal: GalerkinModel, K: FloatArray) -> FloatArray:
    """Return Ā + B̄ (I ⊗ K), the Galerkin-projected closed loop."""
    return gal.Abar + gal.Bbar @ np.kron(np.eye(gal.terms), K)
