"""The LMI blocks of Theorems 2 and 3, in scaled coordinates, as :class:`BlockGroup` data.

The decision variables are the symmetric Y (coordinates in :func:`sym_basis`),
W (m x n, row-major), and where needed the symmetric Z (the quadratic terms of
Theorem 3) and X (X ⪰ P, objective min tr P). A :class:`Layout` names their
slices in the decision vector.

Theorem 3 of the paper, after its Schur complement, reads

    [[Sym(Ā𝒴 + B̄𝒲) + α𝒴,  𝒴Q̄^½,  𝒲ᵀR̄^½],
     [Q̄^½𝒴,               -I,     0     ],
     [R̄^½𝒲,               0,      -I    ]]  ⪯ 0,     𝒴 = I ⊗ Y, 𝒲 = I ⊗ W.

Because 𝒴 and 𝒲 repeat one (Y, W) in every block, the quadratic terms
𝒴Q̄𝒴 + 𝒲ᵀR̄𝒲 = I ⊗ (YQY + WᵀRW); they move into one shared block
``Z ⪰ YQY + WᵀRW`` (exact), so each node block is ``Sym(A_j Y + B_j W) + αY + Z ⪯ 0``
of size n, and the coupled Galerkin block is ``Sym(Ā𝒴 + B̄𝒲) + I ⊗ (αY + Z) ⪯ 0``.
The square-root factors (``Y Q^½``, not ``-Q^-1``) keep the blocks well conditioned.

In discrete time (x⁺ = A x + B u, sample time T) Theorem 3 reads
``Y ⪰ (A Y + B W)ᵀ Y^-1 (A Y + B W) + Y Q Y + Wᵀ R W`` on the Galerkin system, the
4 x 4 Schur form with 𝒴, Ā𝒴 + B̄𝒲, 𝒴Q̄^½ and 𝒲ᵀR̄^½. The same shared Z takes the
quadratic terms, so each node block is ``[[ρ² Y - Z, (A_j Y + B_j W)ᵀ], [A_j Y + B_j W,
Y]] ⪰ 0`` of size 2n, where ρ² = exp(-alpha T) makes E[xᵀPx] shrink by at least
ρ² a step (ρ = 1 without a decay rate), and the coupled block is the same with Ā,
B̄, I ⊗ Y and I ⊗ (ρ² Y - Z), of size 2 (N + 1) n.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .galerkin import GalerkinModel
from .names import Objective
from .scaling import Scaling
from .sdp import BlockGroup, sym_basis
from .subspace import SUBSPACE_MIN_SIZE

__all__ = ['Layout', 'node_blocks', 'galerkin_block', 'dense_block', 'cost_block',
           'psd_block', 'inverse_block', 'objective_vector', 'galerkin_in',
           'discrete_node_blocks', 'discrete_galerkin_block']

FloatArray = NDArray[np.float64]


class Layout:
    """Layout of the decision vector: a named slice per variable.

    Examples
    --------
    >>> v = Layout(y=15, w=10)
    >>> v.slices['w'], v.n
    (slice(15, 25, None), 25)
    """

    def __init__(self, **sizes: int) -> None:
        self.slices: dict[str, slice] = {}
        off = 0
        for name, size in sizes.items():
            self.slices[name] = slice(off, off + size)
            off += size
        self.n = off

    def coef(self, name: str, mats: FloatArray) -> FloatArray:
        """Return the ``(nvar, k, k)`` coefficient array with ``mats`` in the slot of ``name``."""
        out = np.zeros((self.n, *mats.shape[1:]))
        out[self.slices[name]] = mats
        return out


def sym_mul(A: FloatArray, E: FloatArray) -> FloatArray:
    """Return A E + E^T A^T for a batch of A (J, n, p) and basis E (v, p, n): (J, v, n, n)."""
    AE = np.einsum('jik,vkl->jvil', A, E)
    return AE + AE.transpose(0, 1, 3, 2)


def _embed(blocks: list[tuple[int, int, FloatArray]], size: int, nv: int) -> FloatArray:
    out = np.zeros((nv, size, size))
    for r, c, M in blocks:
        out[:, r:r + M.shape[1], c:c + M.shape[2]] += M
    return out


@lru_cache(maxsize=32)
def w_basis(m: int, n: int) -> FloatArray:
    """Return the basis of m x n matrices, one entry set per element, row-major."""
    E = np.zeros((m * n, m, n))
    for i in range(m * n):
        E[i].flat[i] = 1.0
    return E


def cost_block(V: Layout, n: int, m: int, Cz: FloatArray, with_z: bool) -> BlockGroup:
    """Return ``-[[Z, Y C, W^T], [C^T Y, I, 0], [W, 0, I]] ⪯ 0``: Z ⪰ Y Q Y + W^T R W."""
    r = Cz.shape[1]
    k = n + r + m
    EY, EW = sym_basis(n), w_basis(m, n)
    YC = np.einsum('vab,bc->vac', EY, Cz)
    F = np.zeros((V.n, k, k))
    F[V.slices['y'], :n, n:n + r] = -YC
    F[V.slices['y'], n:n + r, :n] = -YC.transpose(0, 2, 1)
    F[V.slices['w'], :n, n + r:] = -EW.transpose(0, 2, 1)
    F[V.slices['w'], n + r:, :n] = -EW
    if with_z:
        F[V.slices['z'], :n, :n] = -EY
    F0 = np.zeros((1, k, k))
    F0[0, n:, n:] = -np.eye(r + m)
    return BlockGroup(F0, F[None], 'cost')


def psd_block(V: Layout, name: str, n: int, shift: float = 0.0, label: str = '') -> BlockGroup:
    """Return the block ``shift I - Y ⪯ 0``, i.e. ``Y ⪰ shift I``."""
    F = V.coef(name, -sym_basis(n))
    return BlockGroup((shift * np.eye(n))[None], F[None], label or f'{name} >= {shift:g} I')


def inverse_block(V: Layout, n: int) -> BlockGroup:
    """Return ``-[[X, I], [I, Y]] ⪯ 0``: X ⪰ Y^-1 = P (objective trace_p)."""
    E = sym_basis(n)
    F = np.zeros((V.n, 2 * n, 2 * n))
    F[V.slices['x'], :n, :n] = -E
    F[V.slices['y'], n:, n:] = -E
    F0 = np.zeros((1, 2 * n, 2 * n))
    F0[0, :n, n:] = -np.eye(n)
    F0[0, n:, :n] = -np.eye(n)
    return BlockGroup(F0, F[None], 'X >= P')


def objective_vector(V: Layout, n: int, sc: Scaling, objective: Objective) -> FloatArray:
    """Return c for max tr Y (= min -<L^T L, Y_z>) or min tr P (<= <L^-1 L^-T, X_z>)."""
    c = np.zeros(V.n)
    E = sym_basis(n)
    if objective is Objective.TRACE_Y:
        c[V.slices['y']] = -np.einsum('ab,vab->v', sc.L.T @ sc.L, E)
    else:
        c[V.slices['x']] = np.einsum('ab,vab->v', sc.Li @ sc.Li.T, E)
    return c


def node_blocks(V: Layout, Az: FloatArray, Bz: FloatArray, alpha: float, with_z: bool
                ) -> BlockGroup:
    """Return ``Sym(A_j Y + B_j W) + alpha Y (+ Z) ⪯ 0`` at every point j."""
    J, n, m = Bz.shape
    F = np.zeros((J, V.n, n, n))
    EY = sym_basis(n)
    F[:, V.slices['y']] = sym_mul(Az, EY) + alpha * EY
    F[:, V.slices['w']] = sym_mul(Bz, w_basis(m, n))
    if with_z:
        F[:, V.slices['z']] = EY
    return BlockGroup(np.zeros((J, n, n)), F, 'nodes')


def galerkin_in(gal: GalerkinModel, sc: Scaling) -> tuple[FloatArray, FloatArray]:
    """Return Ā and B̄ in the coordinates of ``sc`` (I ⊗ L^-1 Ā I ⊗ L, ...)."""
    s = gal.model.structure
    eye = np.eye(gal.terms)
    Az = np.kron(eye, sc.A(s.A0))
    Bz = np.kron(eye, sc.B(s.B0))
    for T, t in zip(gal.T, s.terms, strict=True):
        Az += np.kron(T, sc.A(t.A))
        Bz += np.kron(T, sc.B(t.B))
    return Az, Bz


def _repeated_bases(terms: int, n: int, m: int) -> tuple[FloatArray, FloatArray]:
    eye = np.eye(terms)
    EY = np.stack([np.kron(eye, E) for E in sym_basis(n)])
    EW = np.stack([np.kron(eye, E) for E in w_basis(m, n)])
    return EY, EW


def galerkin_block(V: Layout, gal: GalerkinModel, sc: Scaling, alpha: float, with_z: bool
                   ) -> BlockGroup:
    """Return the coupled LMI ``Sym(Ā 𝒴 + B̄ 𝒲) + I ⊗ (alpha Y + Z) ⪯ 0``, 𝒴 = I ⊗ Y (z-coords)."""
    N1, n, m = gal.terms, gal.model.n, gal.model.m
    Az, Bz = galerkin_in(gal, sc)
    EY, EW = _repeated_bases(N1, n, m)
    F = np.zeros((V.n, N1 * n, N1 * n))
    F[V.slices['y']] = sym_mul(Az[None], EY)[0] + alpha * EY
    F[V.slices['w']] = sym_mul(Bz[None], EW)[0]
    if with_z:
        F[V.slices['z']] = EY
    return BlockGroup(np.zeros((1, N1 * n, N1 * n)), F[None], 'galerkin',
                      seed=galerkin_seed(gal, 1))


def dense_block(V: Layout, gal: GalerkinModel, sc: Scaling, alpha: float) -> BlockGroup:
    """Return the paper's Theorem 3 LMI as written (square-root Schur factors), one block."""
    N1, n, m = gal.terms, gal.model.n, gal.model.m
    r = sc.Cz.shape[1]
    Az, Bz = galerkin_in(gal, sc)
    Cbar = np.kron(np.eye(N1), sc.Cz)
    a, b = N1 * n, N1 * r
    k = a + b + N1 * m
    EY, EW = _repeated_bases(N1, n, m)
    YC = EY @ Cbar
    Fy = _embed([(0, 0, sym_mul(Az[None], EY)[0] + alpha * EY), (0, a, YC),
                 (a, 0, YC.transpose(0, 2, 1))], k, EY.shape[0])
    Fw = _embed([(0, 0, sym_mul(Bz[None], EW)[0]), (0, a + b, EW.transpose(0, 2, 1)),
                 (a + b, 0, EW)], k, EW.shape[0])
    F = np.zeros((V.n, k, k))
    F[V.slices['y']] = Fy
    F[V.slices['w']] = Fw
    F0 = np.zeros((1, k, k))
    F0[0, a:, a:] = -np.eye(b + N1 * m)
    # No seed: the dense form is the reference as written, solved whole (with chordal
    # decomposition: 0.03-0.2 s for the F-16 at orders 2-5, where the active-subspace
    # rounds took 1.5-2.3 s; docs/numerics.md §8).
    return BlockGroup(F0, F[None], 'dense')


def _discrete_blocks(V: Layout, Az: FloatArray, Bz: FloatArray, EY: FloatArray,
                     EW: FloatArray, rho2: float, with_z: bool) -> FloatArray:
    """Return the coefficients of ``-[[ρ²𝒴 - 𝒵, (Ā𝒴 + B̄𝒲)ᵀ], [Ā𝒴 + B̄𝒲, 𝒴]] ⪯ 0`` per batch."""
    J, a = Az.shape[0], Az.shape[1]
    F = np.zeros((J, V.n, 2 * a, 2 * a))
    AE = np.einsum('jik,vkl->jvil', Az, EY)
    BE = np.einsum('jik,vkl->jvil', Bz, EW)
    y, w = V.slices['y'], V.slices['w']
    F[:, y, :a, :a] = -rho2 * EY
    F[:, y, a:, a:] = -EY
    F[:, y, a:, :a] = -AE
    F[:, y, :a, a:] = -AE.transpose(0, 1, 3, 2)
    F[:, w, a:, :a] = -BE
    F[:, w, :a, a:] = -BE.transpose(0, 1, 3, 2)
    if with_z:
        F[:, V.slices['z'], :a, :a] = EY
    return F


def discrete_node_blocks(V: Layout, Az: FloatArray, Bz: FloatArray, rho2: float,
                         with_z: bool) -> BlockGroup:
    """Return ``[[ρ² Y - Z, (A_j Y + B_j W)ᵀ], [A_j Y + B_j W, Y]] ⪰ 0`` at every point j."""
    J, n, m = Bz.shape
    F = _discrete_blocks(V, Az, Bz, sym_basis(n), w_basis(m, n), rho2, with_z)
    return BlockGroup(np.zeros((J, 2 * n, 2 * n)), F, 'nodes')


def discrete_galerkin_block(V: Layout, gal: GalerkinModel, sc: Scaling, rho2: float,
                            with_z: bool) -> BlockGroup:
    """Return the coupled discrete LMI on the Galerkin system, 𝒴 = I ⊗ Y (z-coords)."""
    N1, n, m = gal.terms, gal.model.n, gal.model.m
    Az, Bz = galerkin_in(gal, sc)
    EY, EW = _repeated_bases(N1, n, m)
    F = _discrete_blocks(V, Az[None], Bz[None], EY, EW, rho2, with_z)
    a = N1 * n
    return BlockGroup(np.zeros((1, 2 * a, 2 * a)), F, 'galerkin', seed=galerkin_seed(gal, 2))


def galerkin_seed(gal: GalerkinModel, halves: int) -> FloatArray:
    """Return the directions where a coupled Galerkin block's active subspace starts.

    The rows of the extreme Gauss nodes (:attr:`GalerkinModel.node_directions`) in
    each of the block's ``halves`` when they are at most ``SUBSPACE_MIN_SIZE``
    directions, else the mean's rows (basis term 0); either bounds the program on
    its own. From the nodes, the F-16 held at T = 0.1 s (order 10, block 110) ends
    in 1 round on 20 directions where the mean took 27. Larger node seeds took fewer
    rounds but cost more than they saved, because a relaxation's cost grows steeply
    with its cone: 32 directions (4 corners of a 2-parameter tensor basis, discrete)
    0.9 s against 0.5 s from the mean, 64 directions 12.8 s against 3.0 s
    (``docs/numerics.md`` §9).
    """
    n = gal.model.n
    nodes = gal.node_directions
    if nodes is None or halves * nodes.shape[1] * n > SUBSPACE_MIN_SIZE:
        nodes = np.eye(gal.terms)[:, :1]
    return sla.block_diag(*[np.kron(nodes, np.eye(n))] * halves)
