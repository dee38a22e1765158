"""Orthonormal polynomial-chaos bases, Gauss rules and Galerkin projections.

Vocabulary follows chaospy: :func:`generate_expansion` builds the basis
``phi_0 .. phi_N`` for independent parameters, orthonormal under their joint
density, so that ``E[Phi Phi^T] = I``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .densities import Density
from .errors import ArgumentError
from .names import Truncation, choice

#: Quadrature nodes evaluated at once by :meth:`PolynomialChaos.project`.
PROJECTION_CHUNK = 1 << 15

__all__ = [
    'gauss_rule',
    'orthonormal_polynomials',
    'multi_indices',
    'basis_size',
    'PolynomialChaos',
    'generate_expansion',
]

FloatArray = NDArray[np.float64]

def gauss_rule(density: Density, n: int) -> tuple[FloatArray, FloatArray]:
    """Return the ``n``-point Gauss rule of a density.

    The nodes are the eigenvalues of the Jacobi matrix (Golub-Welsch).

    Parameters
    ----------
    density
        The weight.
    n
        Number of nodes; the rule integrates polynomials of degree ``2n - 1`` exactly.

    Returns
    -------
    nodes, weights : numpy.ndarray
        Nodes in increasing order and positive weights summing to one.
    """
    if n < 1:
        raise ArgumentError(f'a Gauss rule needs at least one node, got n={n}')
    alpha, beta = density.recurrence(n)
    if n == 1:
        return alpha[:1].copy(), np.ones(1)
    nodes = sla.eigh_tridiagonal(alpha, np.sqrt(beta[1:]), eigvals_only=True)
    # Christoffel numbers 1 / sum_k p_k(x_j)^2 keep full relative accuracy for the
    # tiny weights at the extreme nodes, where the squared first components of
    # the eigenvectors (Golub-Welsch) lose it.
    weights = 1.0 / np.sum(_orthonormal(alpha, beta, n - 1, nodes) ** 2, axis=1)
    return nodes, weights / weights.sum()


def orthonormal_polynomials(density: Density, order: int, x: FloatArray) -> FloatArray:
    """Evaluate the orthonormal polynomials of degree 0..order at ``x``.

    Returns
    -------
    numpy.ndarray
        Shape ``(len(x), order + 1)``.
    """
    alpha, beta = density.recurrence(order + 1)
    return _orthonormal(alpha, beta, order, x)


def _orthonormal(alpha: FloatArray, beta: FloatArray, order: int, x: FloatArray) -> FloatArray:
    x = np.asarray(x, dtype=float).ravel()
    out = np.empty((x.size, order + 1))
    out[:, 0] = 1.0
    if order >= 1:
        out[:, 1] = (x - alpha[0]) / math.sqrt(beta[1])
    for k in range(1, order):
        out[:, k + 1] = (
            (x - alpha[k]) * out[:, k] - math.sqrt(beta[k]) * out[:, k - 1]
        ) / math.sqrt(beta[k + 1])
    return out


def multi_indices(d: int, order: int, truncation: str = Truncation.TOTAL
                  ) -> NDArray[np.int64]:
    """Return the multi-indices of the basis, in graded order.

    Parameters
    ----------
    d
        Number of parameters.
    order
        Polynomial order ``p``.
    truncation
        ``'total'``: total degree at most ``p`` (``C(p + d, d)`` terms);
        ``'tensor'``: each degree at most ``p`` (``(p + 1)**d`` terms).

    Returns
    -------
    numpy.ndarray
        Shape ``(N + 1, d)``; row 0 is the constant.
    """
    tensor = choice(Truncation, truncation, 'truncation') is Truncation.TENSOR
    if order < 0:
        raise ArgumentError(f'order must be >= 0, got {order}')
    if tensor:
        rows = list(itertools.product(range(order + 1), repeat=d))
    else:
        # Total degree <= order, generated directly (the tensor grid has (p + 1)^d rows).
        rows = [tuple(r) for r in _compositions(d, order)]
    # Graded: by total degree, then reverse-lexicographic (first variable varies slowest).
    rows.sort(key=lambda r: (sum(r), tuple(-v for v in r)))
    return np.array(rows, dtype=np.int64).reshape(len(rows), d)


def _compositions(d: int, budget: int) -> Iterator[list[int]]:
    """Yield every d-tuple of non-negative integers with sum at most ``budget``."""
    if d == 0:
        yield []
        return
    for first in range(budget + 1):
        for rest in _compositions(d - 1, budget - first):
            yield [first, *rest]


def basis_size(d: int, order: int, truncation: str = Truncation.TOTAL) -> int:
    """Return the number of basis terms, ``C(p + d, d)`` (total) or ``(p + 1)^d`` (tensor)."""
    if choice(Truncation, truncation, 'truncation') is Truncation.TENSOR:
        return (order + 1) ** d
    return math.comb(order + d, d)


@dataclass(frozen=True)
class PolynomialChaos:
    """An orthonormal polynomial-chaos basis for independent parameters.

    Attributes
    ----------
    densities
        One density per parameter.
    order
        Polynomial order ``p``.
    truncation
        ``'total'`` or ``'tensor'``.
    """

    densities: tuple[Density, ...]
    order: int
    truncation: Truncation = Truncation.TOTAL

    def __post_init__(self) -> None:
        if not self.densities:
            raise ArgumentError('a polynomial-chaos basis needs at least one parameter')
        object.__setattr__(self, 'truncation', choice(Truncation, self.truncation, 'truncation'))
        if not isinstance(self.order, (int, np.integer)) or self.order < 0:
            raise ArgumentError(f'order must be an integer >= 0, got {self.order!r}')

    @property
    def d(self) -> int:
        """Return the number of parameters."""
        return len(self.densities)

    @cached_property
    def indices(self) -> NDArray[np.int64]:
        """Return the multi-indices, shape ``(N + 1, d)``."""
        return multi_indices(self.d, self.order, self.truncation)

    @property
    def size(self) -> int:
        """Return the number of basis terms ``N + 1``."""
        return int(self.indices.shape[0])

    def evaluate(self, points: FloatArray) -> FloatArray:
        """Evaluate the basis at points of shape ``(q, d)``; returns ``(q, N + 1)``."""
        pts = np.asarray(points, dtype=float).reshape(-1, self.d)
        out = np.ones((pts.shape[0], self.size))
        for k, dens in enumerate(self.densities):
            table = orthonormal_polynomials(dens, self.order, pts[:, k])
            out *= table[:, self.indices[:, k]]
        return out

    def quadrature(self, points_per_dim: int | Sequence[int]) -> tuple[FloatArray, FloatArray]:
        """Return the tensor Gauss rule with the given points per dimension.

        Returns
        -------
        nodes, weights : numpy.ndarray
            Shapes ``(q, d)`` and ``(q,)``.
        """
        if isinstance(points_per_dim, (int, np.integer)):
            points_per_dim = [int(points_per_dim)] * self.d
        if len(points_per_dim) != self.d:
            raise ArgumentError(f'points_per_dim needs {self.d} entries, got '
                                f'{len(points_per_dim)}')
        rules = [gauss_rule(dens, int(n))
                 for dens, n in zip(self.densities, points_per_dim, strict=True)]
        nodes = np.array(list(itertools.product(*[r[0] for r in rules]))).reshape(-1, self.d)
        weights = np.prod(np.array(list(itertools.product(*[r[1] for r in rules]))), axis=1)
        return nodes, weights

    def galerkin(self, values: FloatArray, nodes: FloatArray, weights: FloatArray) -> FloatArray:
        """Project a scalar function onto the basis: ``E[Phi Phi^T g]``.

        Parameters
        ----------
        values
            ``g`` at the quadrature nodes, shape ``(q,)``.
        nodes, weights
            A quadrature rule of the joint density (see :meth:`quadrature`).

        Returns
        -------
        numpy.ndarray
            The symmetric ``(N + 1, N + 1)`` Galerkin matrix.
        """
        phi = self.evaluate(nodes)
        g = np.asarray(values, dtype=float).reshape(-1)
        G = phi.T @ ((weights * g)[:, None] * phi)
        return 0.5 * (G + G.T)

    def project(self, g: Callable[[FloatArray], FloatArray], variables: Sequence[int],
                points: Sequence[int]) -> FloatArray:
        """Return ``E[Phi Phi^T g]`` for a ``g`` of the parameters ``variables`` only.

        The rule runs over those parameters alone: for the others, orthonormality
        gives ``E[phi_a phi_b] = δ_ab``, so entries whose other indices differ are
        exactly zero. Nodes are taken in chunks: memory stays within
        ``PROJECTION_CHUNK x (N + 1)`` whatever the number of nodes.

        Parameters
        ----------
        g
            The function, called with points of shape ``(q, d)`` (the other
            coordinates at the parameters' means); returns ``(q,)``.
        variables
            The parameters ``g`` depends on.
        points
            Gauss points for each of ``variables``.

        Returns
        -------
        numpy.ndarray
            The symmetric ``(N + 1, N + 1)`` Galerkin matrix.
        """
        S = list(variables)
        idx = self.indices
        others = [k for k in range(self.d) if k not in S]
        same = np.all(idx[:, None, others] == idx[None, :, others], axis=2)
        if not S:
            value = float(np.asarray(g(self.mean[None])).reshape(-1)[0])
            return value * same.astype(float)
        sub, inverse = np.unique(idx[:, S], axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        rules = [gauss_rule(self.densities[k], int(n)) for k, n in zip(S, points, strict=True)]
        counts = [r[0].size for r in rules]
        total = math.prod(counts)
        G = np.zeros((sub.shape[0], sub.shape[0]))
        for start in range(0, total, PROJECTION_CHUNK):
            flat = np.arange(start, min(start + PROJECTION_CHUNK, total))
            digits = np.unravel_index(flat, counts)
            x = np.tile(self.mean, (flat.size, 1))
            w = np.ones(flat.size)
            psi = np.ones((flat.size, sub.shape[0]))
            for j, k in enumerate(S):
                nodes, weights = rules[j]
                x[:, k] = nodes[digits[j]]
                w = w * weights[digits[j]]
                table = orthonormal_polynomials(self.densities[k], self.order, x[:, k])
                psi *= table[:, sub[:, j]]
            gw = w * np.asarray(g(x), dtype=float).reshape(-1)
            G += psi.T @ (gw[:, None] * psi)
        out = G[np.ix_(inverse, inverse)] * same
        return 0.5 * (out + out.T)

    @cached_property
    def mean(self) -> FloatArray:
        """Return the parameters' means, shape ``(d,)``."""
        return np.array([dens.mean() for dens in self.densities])

    def exact_points(self, degree: Sequence[int | None]) -> list[int]:
        """Return Gauss points per dimension that project degree-``q`` functions exactly.

        ``E[phi_i phi_j g]`` has per-dimension degree at most ``2p + q``, which an
        ``n``-point Gauss rule integrates exactly when ``2n - 1 >= 2p + q``. A
        ``None`` degree (not a polynomial) gets ``p + 40`` points.
        """
        return [self.order + 40 if q is None else self.order + (int(q) + 2) // 2 for q in degree]


def generate_expansion(
    order: int, densities: Sequence[Density], truncation: str = Truncation.TOTAL
) -> PolynomialChaos:
    """Build the orthonormal polynomial-chaos basis of a given order.

    Parameters
    ----------
    order
        Polynomial order ``p`` (0 gives the constant alone).
    densities
        One density per independent parameter.
    truncation
        ``'total'`` (default) or ``'tensor'``.

    Returns
    -------
    PolynomialChaos

    Examples
    --------
    >>> from pc_robust_ros.core.densities import Uniform
    >>> pc = generate_expansion(3, [Uniform(-1, 1), Uniform(-1, 1)])
    >>> pc.size
    10
    """
    return PolynomialChaos(tuple(densities), int(order), truncation)
