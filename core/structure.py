"""The split of a model's dependence on Δ into constant and Δ-dependent terms.

    A(Δ) = A_0 + sum_k g_k(Δ) A_k,   B(Δ) = B_0 + sum_k g_k(Δ) B_k,

where each ``g_k`` is a monomial of the parameters, a non-polynomial entry expression,
or (:mod:`pc_robust_ros.core.zoh`) an entry of a zero-order hold. A model builds its
own (:attr:`pc_robust_ros.core.model.UncertainModel.structure`); Galerkin projection,
sampling and verification read it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .expr import Expr

__all__ = ['DependenceTerm', 'Structure']

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class DependenceTerm:
    """One term ``g(Δ) (A_k, B_k)`` of the model's dependence on Δ.

    Attributes
    ----------
    label
        Human-readable form of ``g``, e.g. ``d`` or ``d1*d2**2``.
    exponents
        For a monomial, the exponent of each parameter; None otherwise.
    expr
        For a non-polynomial term, the entry expression that is ``g``.
    A, B
        The coefficient matrices.
    """

    label: str
    exponents: tuple[int, ...] | None
    expr: Expr | None
    A: FloatArray
    B: FloatArray

    def evaluate(self, points: FloatArray, names: Sequence[str]) -> FloatArray:
        """Evaluate ``g`` at points of shape ``(q, d)``."""
        pts = np.asarray(points, dtype=float).reshape(-1, len(names))
        if self.exponents is not None:
            out = np.ones(pts.shape[0])
            for k, e in enumerate(self.exponents):
                if e:
                    out = out * pts[:, k] ** e
            return out
        assert self.expr is not None
        env = {n: pts[:, k] for k, n in enumerate(names)}
        return np.broadcast_to(self.expr.evaluate(env), (pts.shape[0],)).astype(float)

    def degrees(self) -> tuple[int, ...] | None:
        """Return the per-parameter degree of ``g``, or None if not a polynomial."""
        return self.exponents


@dataclass(frozen=True)
class Structure:
    """The split ``A(Δ) = A_0 + sum_k g_k(Δ) A_k`` (and B likewise)."""

    A0: FloatArray
    B0: FloatArray
    terms: tuple[DependenceTerm, ...]

    @property
    def affine(self) -> bool:
        """Return True when every ``g_k`` is one parameter to the first power."""
        return all(t.exponents is not None and sum(t.exponents) == 1 for t in self.terms)

    @property
    def polynomial(self) -> bool:
        """Return True when every entry is a polynomial in Δ."""
        return all(t.exponents is not None for t in self.terms)

    def coefficients(self, points: FloatArray, names: Sequence[str]) -> FloatArray:
        """Return ``g_k`` at each point: shape ``(q, r)`` for ``r`` terms."""
        pts = np.asarray(points, dtype=float).reshape(-1, len(names))
        if not self.terms:
            return np.zeros((pts.shape[0], 0))
        return np.column_stack([t.evaluate(pts, names) for t in self.terms])

    def matrices(self, g: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Return A and B for coefficient rows ``g`` of shape ``(q, r)``.

        Returns
        -------
        A, B : numpy.ndarray
            Shapes ``(q, n, n)`` and ``(q, n, m)``.
        """
        g = np.asarray(g, dtype=float)
        if g.ndim != 2:
            g = g.reshape(-1, len(self.terms))
        A = np.broadcast_to(self.A0, (g.shape[0], *self.A0.shape)).copy()
        B = np.broadcast_to(self.B0, (g.shape[0], *self.B0.shape)).copy()
        for k, t in enumerate(self.terms):
            A += g[:, k, None, None] * t.A
            B += g[:, k, None, None] * t.B
        return A, B
