"""Semidefinite programs in LMI form, as data that any solver backend can read.

A program is

    minimise c^T x  subject to  F_j(x) = F_j0 + sum_i x_i F_ji ⪯ 0  for every block j,
                                E x = e  (optional),

held as groups of equally-sized blocks so that the conic data can be built
with array operations, not Python loops over blocks. The backends that solve
it are in :mod:`pc_robust_ros.core.solvers`; their outcomes are data:
:class:`SolveOutcome` carries a :class:`~pc_robust_ros.core.names.Status` and
the solver's own words.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Protocol

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .names import Status

__all__ = ['BlockGroup', 'LmiGroup', 'SDP', 'SolveOutcome', 'sym_basis', 'sym_from_coords',
           'svec_indices', 'smat', 'LMI_BYTES']

FloatArray = NDArray[np.float64]

#: Memory one LMI's solve may take (its coefficients or its factors, and their work).
LMI_BYTES = 2 * 2**30



@lru_cache(maxsize=64)
def svec_indices(k: int) -> tuple[NDArray[np.intp], NDArray[np.intp], FloatArray]:
    """Return row, column and scale of the svec of a ``k x k`` symmetric matrix.

    The order is Clarabel's: the upper triangle, column by column, with the
    off-diagonal entries scaled by sqrt(2) so that svec(A).svec(B) = tr(AB).
    """
    cols, rows = np.tril_indices(k)  # (r, c) with c <= r, by rows -> (c, r): upper, by columns
    scale = np.where(rows == cols, 1.0, math.sqrt(2.0))
    return rows, cols, scale


@lru_cache(maxsize=64)
def sym_basis(n: int) -> FloatArray:
    """Return the basis ``E_ab`` (a <= b) of symmetric ``n x n`` matrices.

    The shape is ``(n(n+1)/2, n, n)``.

    Coordinates in this basis are the matrix entries themselves: ``Y = sum y_ab E_ab``.
    """
    rows, cols, _ = svec_indices(n)
    E = np.zeros((rows.size, n, n))
    idx = np.arange(rows.size)
    E[idx, rows, cols] = 1.0
    E[idx, cols, rows] = 1.0
    return E


def smat(v: FloatArray, k: int) -> FloatArray:
    """Return the symmetric ``k x k`` matrices of svec coordinates ``v`` (the inverse of svec).

    ``v`` has shape ``(..., k(k+1)/2)`` in the order of :func:`svec_indices`.
    """
    rows, cols, scale = svec_indices(k)
    out = np.zeros((*v.shape[:-1], k, k))
    out[..., rows, cols] = v / scale
    out[..., cols, rows] = v / scale
    return out


def sym_from_coords(y: FloatArray, n: int) -> FloatArray:
    """Return the symmetric matrix with coordinates ``y`` in :func:`sym_basis`."""
    rows, cols, _ = svec_indices(n)
    M = np.zeros((n, n))
    M[rows, cols] = y
    M[cols, rows] = y
    return M


@dataclass(frozen=True)
class BlockGroup:
    """``J`` blocks of size ``k``: ``F0`` is ``(J, k, k)`` and ``F`` is ``(J, nvar, k, k)``.

    ``seed``, for a single large block, is a ``(k, s)`` orthonormal set of directions
    on which the block alone keeps the program bounded (for the Galerkin LMI, the
    mean's block): where :mod:`pc_robust_ros.core.subspace` starts.
    """

    F0: FloatArray
    F: FloatArray
    label: str = ''
    seed: FloatArray | None = field(default=None, compare=False, repr=False)

    @property
    def count(self) -> int:
        """Return the number of blocks."""
        return int(self.F.shape[0])

    @property
    def size(self) -> int:
        """Return the size ``k`` of each block."""
        return int(self.F.shape[-1])

    def value(self, x: FloatArray) -> FloatArray:
        """Return ``F_j(x)`` for every block, shape ``(J, k, k)``."""
        return self.F0 + np.einsum('jvab,v->jab', self.F, x)

    def max_eig(self, x: FloatArray) -> float:
        """Return the largest eigenvalue of any block at ``x`` (<= 0 when feasible)."""
        V = self.value(x)
        return float(np.linalg.eigvalsh(0.5 * (V + V.transpose(0, 2, 1))).max())

    def subset(self, keep: NDArray[np.intp]) -> BlockGroup:
        """Return the group of the blocks ``keep`` only."""
        return BlockGroup(self.F0[keep], self.F[keep], f'{self.label} on a subset')

    def compressed(self, U: FloatArray) -> BlockGroup:
        """Return the single block imposed on the subspace U (k x r): Uᵀ F(x) U."""
        FU = np.matmul(np.matmul(U.T, self.F[0]), U)
        return BlockGroup((U.T @ self.F0[0] @ U)[None], FU[None], f'{self.label} on a subspace')


class LmiGroup(Protocol):
    """What the backends read of a group of LMI blocks.

    A :class:`BlockGroup` (dense coefficients), or one held by its factors
    (:class:`~pc_robust_ros.core.factored.FactoredGroup`).
    """

    @property
    def F0(self) -> FloatArray: ...  # noqa: D102
    @property
    def F(self) -> FloatArray: ...  # noqa: D102
    @property
    def label(self) -> str: ...  # noqa: D102
    @property
    def seed(self) -> FloatArray | None: ...  # noqa: D102
    @property
    def count(self) -> int: ...  # noqa: D102
    @property
    def size(self) -> int: ...  # noqa: D102
    def value(self, x: FloatArray) -> FloatArray: ...  # noqa: D102
    def max_eig(self, x: FloatArray) -> float: ...  # noqa: D102
    def subset(self, keep: NDArray[np.intp]) -> LmiGroup: ...  # noqa: D102
    def compressed(self, U: FloatArray) -> BlockGroup: ...  # noqa: D102


@dataclass(frozen=True)
class SDP:
    """A semidefinite program in LMI form (see the module docstring)."""

    c: FloatArray
    groups: tuple[LmiGroup, ...]
    E: FloatArray | None = None
    e: FloatArray | None = None

    @property
    def nvar(self) -> int:
        """Return the number of scalar decision variables."""
        return int(self.c.size)

    def max_eig(self, x: FloatArray) -> float:
        """Return the largest eigenvalue over all blocks at ``x``."""
        return max(g.max_eig(x) for g in self.groups)

    def dense_bytes(self) -> int:
        """Return the memory of the dense coefficients, their conic data and one copy."""
        return 3 * 8 * self.nvar * sum(g.count * g.size * g.size for g in self.groups)

    def conic_data(self) -> tuple[sp.csc_matrix, FloatArray]:
        """Return ``A`` and ``b`` of ``A x + s = b``, ``s`` in the PSD cones (after equalities)."""
        rows_A, rows_b = [], []
        if self.E is not None:
            rows_A.append(np.atleast_2d(self.E))
            rows_b.append(np.atleast_1d(self.e))
        for g in self.groups:
            r, cidx, scale = svec_indices(g.size)
            # s_j = svec(-F_j(x)) = svec(-F_j0) - sum_i x_i svec(F_ji)
            A = (g.F[:, :, r, cidx] * scale).transpose(0, 2, 1).reshape(-1, self.nvar)
            b = (-g.F0[:, r, cidx] * scale).reshape(-1)
            rows_A.append(A)
            rows_b.append(b)
        A = np.vstack(rows_A)
        b = np.concatenate(rows_b)
        # Coefficients at rounding level relative to the data are noise (e.g. from
        # products of matrices with exact zeros); drop them so that no row is
        # nearly but not exactly empty.
        tiny = 1e-14 * max(float(np.abs(A).max()), 1e-300)
        A[np.abs(A) < tiny] = 0.0
        b[np.abs(b) < 1e-14 * max(float(np.abs(b).max()), 1.0)] = 0.0
        return sp.csc_matrix(A), b


@dataclass(frozen=True)
class SolveOutcome:
    """What a solver returned for an :class:`SDP`.

    ``z``, when the backend gives it, holds the dual multipliers of the LMI blocks:
    one ``(J, k, k)`` array per group, ``Z_j ⪰ 0``, for the program as posed (the
    objective ``c`` unscaled), so that ``c_i + Σ_j tr(Z_j F_ji) = 0`` and
    ``tr(Z_j F_j(x)) = 0`` at the optimum. By the envelope theorem the optimal
    value then moves by ``Σ_j tr(Z_j ∂F_j(x)/∂θ)`` when the data move with θ.
    """

    status: Status
    x: FloatArray | None
    solver: str
    detail: str
    iterations: int
    solve_time_s: float
    objective: float = math.nan
    info: dict[str, float] = field(default_factory=dict)
    z: tuple[FloatArray, ...] | None = field(default=None, compare=False, repr=False)

    @property
    def ok(self) -> bool:
        """Return True for an optimal solve."""
        return self.status is Status.OPTIMAL
