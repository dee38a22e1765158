"""The LMI blocks of Theorems 2 and 3, in scaled coordinates, held by their factors.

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

Every block is a :class:`~pc_robust_ros.core.factored.FactoredGroup`: the factors
Ā, B̄, C̄ and ±I/2 of its terms, never the dense coefficients (which a backend
that needs them builds on demand).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .factored import Embedding, FactoredGroup, Term, full_index, sym_index
from .galerkin import GalerkinModel
from .names import Objective
from .scaling import Scaling
from .sdp import sym_basis
from .subspace import SUBSPACE_MIN_SIZE

__all__ = ['Layout', 'node_blocks', 'galerkin_block', 'dense_block', 'cost_block',
           'psd_block', 'inverse_block', 'objective_vector', 'galerkin_in',
           'discrete_node_blocks', 'discrete_galerkin_block']

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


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

    def sym(self, name: str, n: int) -> IntArray:
        """Return the coordinates of the entries of the symmetric n x n variable ``name``."""
        return sym_index(self.slices[name].start, n)

    def full(self, name: str, q: int, c: int) -> IntArray:
        """Return the coordinates of the entries of the q x c variable ``name`` (row-major)."""
        return full_index(self.slices[name].start, q, c)

    def coef(self, name: str, mats: FloatArray) -> FloatArray:
        """Return the dense ``(nvar, k, k)`` coefficients with ``mats`` in the slot of ``name``.

        For a program held densely (:class:`~pc_robust_ros.core.sdp.BlockGroup`), as
        the certification of a given gain on its box poses its small blocks.
        """
        out = np.zeros((self.n, *mats.shape[1:]))
        out[self.slices[name]] = mats
        return out


@lru_cache(maxsize=32)
def w_basis(m: int, n: int) -> FloatArray:
    """Return the basis of m x n matrices, one entry set per element, row-major."""
    E = np.zeros((m * n, m, n))
    for i in range(m * n):
        E[i].flat[i] = 1.0
    return E


def _stack(*parts: FloatArray) -> FloatArray:
    """Return the row blocks ``parts`` (each ``(..., k_i, c)``) stacked along the rows."""
    return np.concatenate(parts, axis=-2)


def cost_block(V: Layout, n: int, m: int, Cz: FloatArray, with_z: bool) -> FactoredGroup:
    """Return ``-[[Z, Y C, W^T], [C^T Y, I, 0], [W, 0, I]] ⪯ 0``: Z ⪰ Y Q Y + W^T R W."""
    r = Cz.shape[1]
    k = n + r + m
    terms = [Term(V.sym('y', n), _stack(np.zeros((n, n)), -Cz.T, np.zeros((m, n)))),
             Term(V.full('w', m, n), _stack(np.zeros((n + r, m)), -np.eye(m)))]
    if with_z:
        terms.append(Term(V.sym('z', n), _stack(-0.5 * np.eye(n), np.zeros((r + m, n)))))
    F0 = np.zeros((1, k, k))
    F0[0, n:, n:] = -np.eye(r + m)
    return FactoredGroup(F0, V.n, (Embedding(np.arange(n), 1, tuple(terms)),), 'cost')


def psd_block(V: Layout, name: str, n: int, shift: float = 0.0, label: str = ''
              ) -> FactoredGroup:
    """Return the block ``shift I - Y ⪯ 0``, i.e. ``Y ⪰ shift I``."""
    term = Term(V.sym(name, n), -0.5 * np.eye(n))
    return FactoredGroup((shift * np.eye(n))[None], V.n,
                         (Embedding(np.arange(n), 1, (term,)),), label or f'{name} >= {shift:g} I')


def inverse_block(V: Layout, n: int) -> FactoredGroup:
    """Return ``-[[X, I], [I, Y]] ⪯ 0``: X ⪰ Y^-1 = P (objective trace_p)."""
    half, zero = -0.5 * np.eye(n), np.zeros((n, n))
    F0 = np.zeros((1, 2 * n, 2 * n))
    F0[0, :n, n:] = -np.eye(n)
    F0[0, n:, :n] = -np.eye(n)
    return FactoredGroup(F0, V.n, (
        Embedding(np.arange(n), 1, (Term(V.sym('x', n), _stack(half, zero)),)),
        Embedding(np.arange(n, 2 * n), 1, (Term(V.sym('y', n), _stack(zero, half)),))),
        'X >= P')


def objective_vector(V: Layout, n: int, sc: Scaling, objective: Objective) -> FloatArray:
    """Return c for max tr Y (= min -<L^T L, Y_z>) or min tr P (<= <L^-1 L^-T, X_z>)."""
    c = np.zeros(V.n)
    E = sym_basis(n)
    if objective is Objective.TRACE_Y:
        c[V.slices['y']] = -np.einsum('ab,vab->v', sc.L.T @ sc.L, E)
    else:
        c[V.slices['x']] = np.einsum('ab,vab->v', sc.Li @ sc.Li.T, E)
    return c


def _continuous_terms(V: Layout, Az: FloatArray, Bz: FloatArray, alpha: float, with_z: bool,
                      n: int, m: int) -> tuple[Term, ...]:
    """Return the terms of ``Sym(Ā 𝒴 + B̄ 𝒲) + I ⊗ (alpha Y + Z)``: Ā + alpha/2 I, B̄, I/2."""
    k = Az.shape[-1]
    terms = [Term(V.sym('y', n), Az + 0.5 * alpha * np.eye(k)), Term(V.full('w', m, n), Bz)]
    if with_z:
        terms.append(Term(V.sym('z', n), 0.5 * np.eye(k)))
    return tuple(terms)


def node_blocks(V: Layout, Az: FloatArray, Bz: FloatArray, alpha: float, with_z: bool
                ) -> FactoredGroup:
    """Return ``Sym(A_j Y + B_j W) + alpha Y (+ Z) ⪯ 0`` at every point j."""
    J, n, m = Bz.shape
    terms = _continuous_terms(V, Az, Bz, alpha, with_z, n, m)
    return FactoredGroup(np.zeros((J, n, n)), V.n, (Embedding(np.arange(n), 1, terms),),
                         'nodes')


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


def galerkin_block(V: Layout, gal: GalerkinModel, sc: Scaling, alpha: float, with_z: bool
                   ) -> FactoredGroup:
    """Return the coupled LMI ``Sym(Ā 𝒴 + B̄ 𝒲) + I ⊗ (alpha Y + Z) ⪯ 0``, 𝒴 = I ⊗ Y (z-coords)."""
    N1, n, m = gal.terms, gal.model.n, gal.model.m
    Az, Bz = galerkin_in(gal, sc)
    terms = _continuous_terms(V, Az, Bz, alpha, with_z, n, m)
    return FactoredGroup(np.zeros((1, N1 * n, N1 * n)), V.n,
                         (Embedding(np.arange(N1 * n), N1, terms),), 'galerkin',
                         seed=galerkin_seed(gal, 1))


def dense_block(V: Layout, gal: GalerkinModel, sc: Scaling, alpha: float) -> FactoredGroup:
    """Return the paper's Theorem 3 LMI as written (square-root Schur factors), one block."""
    N1, n, m = gal.terms, gal.model.n, gal.model.m
    r = sc.Cz.shape[1]
    Az, Bz = galerkin_in(gal, sc)
    a, b, c = N1 * n, N1 * r, N1 * m
    eye = np.eye(N1)
    # [[Sym(Ā𝒴 + B̄𝒲) + α𝒴, 𝒴C̄, 𝒲ᵀ], [C̄ᵀ𝒴, -I, 0], [𝒲, 0, -I]]: the columns of
    # 𝒴 and 𝒲 land in the first a rows.
    terms = (Term(V.sym('y', n), _stack(Az + 0.5 * alpha * np.eye(a), np.kron(eye, sc.Cz.T),
                                        np.zeros((c, a)))),
             Term(V.full('w', m, n), _stack(Bz, np.zeros((b, c)), np.eye(c))))
    F0 = np.zeros((1, a + b + c, a + b + c))
    F0[0, a:, a:] = -np.eye(b + c)
    # No seed: the dense form is the reference as written, solved whole (with chordal
    # decomposition: 0.03-0.2 s for the F-16 at orders 2-5, where the active-subspace
    # rounds took 1.5-2.3 s; docs/numerics.md §8).
    return FactoredGroup(F0, V.n, (Embedding(np.arange(a), N1, terms),), 'dense')


def _discrete_embeddings(V: Layout, Az: FloatArray, Bz: FloatArray, rho2: float,
                         with_z: bool, N: int, n: int, m: int) -> tuple[Embedding, ...]:
    """Return the terms of ``-[[ρ²𝒴 - 𝒵, (Ā𝒴 + B̄𝒲)ᵀ], [Ā𝒴 + B̄𝒲, 𝒴]] ⪯ 0`` (a batch of J).

    One embedding of all 2N row blocks: 𝒴 has columns in both halves (ρ²𝒴 with Ā𝒴
    below it in the first, 𝒴 in the second), and splitting them into two embeddings
    summed the Schur complement from parts that cancel (an error of 6e-13 of its
    diagonal instead of 4e-15 on the F-16 held at 0.1 s, enough to stall the last
    iterations; ``docs/numerics.md`` §11).
    """
    J, a = Az.shape[0], Az.shape[1]
    mb = Bz.shape[-1]
    eye = np.broadcast_to(np.eye(a), (J, a, a))
    zero_a, zero_b = np.zeros((J, a, a)), np.zeros((J, a, mb))
    gy = np.concatenate([np.concatenate([-0.5 * rho2 * eye, zero_a], 2),
                         np.concatenate([-Az, -0.5 * eye], 2)], 1)
    gw = np.concatenate([np.concatenate([zero_b, zero_b], 2),
                         np.concatenate([-Bz, zero_b], 2)], 1)
    terms = [Term(V.sym('y', n), gy), Term(V.full('w', m, n), gw)]
    if with_z:
        gz = np.zeros((2 * a, 2 * a))
        gz[:a, :a] = 0.5 * np.eye(a)
        terms.append(Term(V.sym('z', n), gz))
    return (Embedding(np.arange(2 * a), 2 * N, tuple(terms)),)


def discrete_node_blocks(V: Layout, Az: FloatArray, Bz: FloatArray, rho2: float,
                         with_z: bool) -> FactoredGroup:
    """Return ``[[ρ² Y - Z, (A_j Y + B_j W)ᵀ], [A_j Y + B_j W, Y]] ⪰ 0`` at every point j."""
    J, n, m = Bz.shape
    return FactoredGroup(np.zeros((J, 2 * n, 2 * n)), V.n,
                         _discrete_embeddings(V, Az, Bz, rho2, with_z, 1, n, m), 'nodes')


def discrete_galerkin_block(V: Layout, gal: GalerkinModel, sc: Scaling, rho2: float,
                            with_z: bool) -> FactoredGroup:
    """Return the coupled discrete LMI on the Galerkin system, 𝒴 = I ⊗ Y (z-coords)."""
    N1, n, m = gal.terms, gal.model.n, gal.model.m
    Az, Bz = galerkin_in(gal, sc)
    a = N1 * n
    return FactoredGroup(np.zeros((1, 2 * a, 2 * a)), V.n,
                         _discrete_embeddings(V, Az[None], Bz[None], rho2, with_z, N1, n, m),
                         'galerkin', seed=galerkin_seed(gal, 2))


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
