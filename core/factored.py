"""LMI blocks held by their factors, never as dense coefficient arrays.

Every LMI block of this package is a sum of terms

    F_j(x) = F_j0 + Σ_t Sym(G_jt (I_N ⊗ X_t) E_tᵀ),   Sym(M) = M + Mᵀ,

where X_t is one of the program's matrix variables (Y, W, Z, ... as q x c
matrices of its decision coordinates), G_jt a K x N q matrix (Ā, B̄, a square-root
factor, ±I/2) and E_t a selection of N c of the block's K rows. The coupled
Galerkin block is ``Sym(Ā 𝒴 + B̄ 𝒲) + I ⊗ (αY + Z)``: its terms are Ā + α/2 I, B̄
and I/2 with E = I; a node block is the same with N = 1 per point.

Held densely, the coefficients F_ji of a block of size K take nvar K² numbers
(3.5 GB for n = 30, N = 20 with Y, W and Z); here the block takes K N Σq. What an
interior-point method needs is the Schur complement H_ik = Σ_j tr(F_ji S_j F_jk S_j)
for the scaling S_j = Q_jᵀ Q_j of each block, and that has a closed form in the
factors: with g = Q G (the scaled G of one term, K x N q) and u = Q E, every
scaled coefficient is ``g_a u_bᵀ + u_b g_aᵀ`` (a rank-2N matrix: column a of X's
row in each of the N blocks against column b), so

    ⟨g_a u_bᵀ + u_b g_aᵀ, g'_a' u'_b'ᵀ + u'_b' g'_a'ᵀ⟩
        = 2 tr(P_b'a P_ba') + 2 tr(Q_a'a R_bb'),

with the N x N blocks P = uᵀ g', Q = gᵀ g' and R = uᵀ u'. For all pairs at once
these are two matrix products over the N² index pairs (``docs/numerics.md`` §11):
O((Σq c)² N² + K² N Σq) per block instead of O(nvar K³ + nvar² K²).

:class:`FactoredGroup` is a group of J such blocks of one size (a Galerkin block,
or the node blocks of a point set); it offers what the backends need: the value
F_j(x), the map x ↦ F_j(x) - F_j0 and its adjoint, the scaled forms for the
Schur complement (:meth:`FactoredGroup.scaled`), the dense coefficients for the
backends that need them (:attr:`FactoredGroup.F`, built only on demand), and the
compressed and subset forms of the active-subspace and active-subset methods.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from .sdp import BlockGroup, svec_indices

__all__ = ['Term', 'Embedding', 'FactoredGroup', 'ScaledGroup', 'sym_index', 'full_index',
           'symmetrised', 'schur_complement']

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


def sym_index(start: int, n: int) -> IntArray:
    """Return the coordinate of each entry of a symmetric n x n variable (``sym_basis`` order).

    Entry (a, b) and (b, a) share one coordinate: Y = Σ y_ab E_ab with
    E_ab = e_a e_bᵀ + e_b e_aᵀ off the diagonal.
    """
    rows, cols, _ = svec_indices(n)
    idx = np.empty((n, n), dtype=np.intp)
    idx[rows, cols] = start + np.arange(rows.size)
    idx[cols, rows] = start + np.arange(rows.size)
    return idx


def full_index(start: int, q: int, c: int) -> IntArray:
    """Return the coordinate of each entry of a q x c variable (row-major)."""
    return start + np.arange(q * c, dtype=np.intp).reshape(q, c)


def symmetrised(M: FloatArray) -> FloatArray:
    """Return (M + Mᵀ) / 2 for a batch of square matrices."""
    return 0.5 * (M + M.swapaxes(-1, -2))


@dataclass(frozen=True)
class Term:
    """One term Sym(G (I_N ⊗ X) Eᵀ) of a block.

    Attributes
    ----------
    index
        The decision coordinate of each entry of X (q x c); see :func:`sym_index`.
    G
        ``(J, K, N q)`` (or ``(K, N q)``, the same for every block), columns ordered as
        the entries of I_N ⊗ X: block p, row a at column ``p q + a``.
    """

    index: IntArray
    G: FloatArray


@dataclass(frozen=True)
class Embedding:
    """Terms that share one row selection E (N blocks of c rows each).

    ``rows[p c + b]`` is the block row on which column b of X in Kronecker block p
    lands.
    """

    rows: IntArray
    N: int
    terms: tuple[Term, ...]

    @property
    def c(self) -> int:
        """Return the number of columns of the variables of this embedding."""
        return int(self.rows.size // self.N)


@dataclass(frozen=True)
class _Stacked:
    """An embedding's terms stacked: G as (J, K, N, g) and the coordinates as (g, c)."""

    rows: IntArray
    N: int
    c: int
    G: FloatArray
    index: IntArray
    nvar: int

    @property
    def g(self) -> int:
        return int(self.G.shape[-1])

    @cached_property
    def folds(self) -> tuple[IntArray, tuple[tuple[IntArray, IntArray], ...]]:
        """Return the coordinates of the entries and, per occurrence, where they sit.

        A symmetric variable's (a, b) and (b, a) share a coordinate: a Schur block over
        entries folds into coordinates by adding, for each coordinate, the rows (or
        columns) of its first entry, then of its second, ... (``(positions, entries)``
        per occurrence). Over (2n + m) n entries of each side, that is 8x faster than
        ``np.add.reduceat`` after sorting and 3x faster than a sparse product.
        """
        idx = self.index.reshape(-1)
        coords, inverse = np.unique(idx, return_inverse=True)
        seen = np.zeros(coords.size, dtype=np.intp)
        levels: list[tuple[list[int], list[int]]] = []
        for e, ci in enumerate(inverse):
            k = int(seen[ci])
            if k == len(levels):
                levels.append(([], []))
            levels[k][0].append(int(ci))
            levels[k][1].append(e)
            seen[ci] += 1
        out = [(np.array(pos, dtype=np.intp), np.array(ent, dtype=np.intp))
               for pos, ent in levels]
        first = np.empty(coords.size, dtype=np.intp)
        first[out[0][0]] = out[0][1]                # every coordinate has a first entry
        out[0] = (np.arange(coords.size, dtype=np.intp), first)
        return coords, tuple(out)


@dataclass(frozen=True)
class FactoredGroup:
    """``J`` blocks of size ``K`` given by their factors (see the module docstring).

    Attributes
    ----------
    F0
        ``(J, K, K)``, the constant parts.
    nvar
        The number of decision coordinates.
    embeddings
        The terms, grouped by their row selection.
    label, seed
        As for :class:`~pc_robust_ros.core.sdp.BlockGroup`.
    """

    F0: FloatArray
    nvar: int
    embeddings: tuple[Embedding, ...]
    label: str = ''
    seed: FloatArray | None = field(default=None, compare=False, repr=False)

    @classmethod
    def from_dense(cls, g: BlockGroup, nvar: int) -> FactoredGroup:
        """Return a dense group as factors: x as one nvar x 1 variable, N = K, G = F / 2."""
        J, K = g.count, g.size
        G = 0.5 * np.moveaxis(g.F, 1, -1).reshape(J, K, K * nvar)
        term = Term(np.arange(nvar, dtype=np.intp)[:, None], G)
        return cls(g.F0, nvar, (Embedding(np.arange(K), K, (term,)),), g.label, g.seed)

    @property
    def count(self) -> int:
        """Return the number of blocks."""
        return int(self.F0.shape[0])

    @property
    def size(self) -> int:
        """Return the size ``K`` of each block."""
        return int(self.F0.shape[-1])

    @cached_property
    def _stacked(self) -> tuple[_Stacked, ...]:
        J, K = self.count, self.size
        out = []
        for e in self.embeddings:
            parts, idx = [], []
            for t in e.terms:
                q = t.index.shape[0]
                G = np.broadcast_to(t.G, (J, K, e.N * q)) if t.G.ndim == 2 else t.G
                parts.append(G.reshape(J, K, e.N, q))
                idx.append(t.index)
            out.append(_Stacked(e.rows, e.N, e.c, np.concatenate(parts, axis=-1),
                                np.concatenate(idx, axis=0), self.nvar))
        return tuple(out)

    def linear(self, x: FloatArray) -> FloatArray:
        """Return F_j(x) - F_j0 for every block, ``(J, K, K)``."""
        J, K = self.count, self.size
        half = np.zeros((J, K, K))
        for s in self._stacked:
            GX = np.einsum('jkpa,ab->jkpb', s.G, x[s.index]).reshape(J, K, -1)
            half[:, :, s.rows] += GX
        return half + half.transpose(0, 2, 1)

    def value(self, x: FloatArray) -> FloatArray:
        """Return ``F_j(x)`` for every block, shape ``(J, K, K)``."""
        return self.F0 + self.linear(x)

    def max_eig(self, x: FloatArray) -> float:
        """Return the largest eigenvalue of any block at ``x`` (<= 0 when feasible)."""
        return float(np.linalg.eigvalsh(symmetrised(self.value(x))).max())

    def adjoint(self, U: FloatArray) -> FloatArray:
        """Return Σ_j ⟨U_j, F_ji⟩ for every coordinate i (U symmetric, ``(J, K, K)``)."""
        out = np.zeros(self.nvar)
        J, K = self.count, self.size
        for s in self._stacked:
            US = U[:, :, s.rows].reshape(J, K, s.N, s.c)
            np.add.at(out, s.index, 2.0 * np.einsum('jkpa,jkpb->ab', s.G, US))
        return out

    @cached_property
    def F(self) -> FloatArray:
        """Return the dense coefficients ``(J, nvar, K, K)`` (for the backends that need them)."""
        J, K = self.count, self.size
        half = np.zeros((J, self.nvar, K, K))
        for s in self._stacked:
            a, b, p = np.meshgrid(np.arange(s.g), np.arange(s.c), np.arange(s.N),
                                  indexing='ij')
            coord, col = s.index[a, b].ravel(), s.rows[p * s.c + b].ravel()
            # half[:, coord, :, col] += G[:, :, p, a]: one column per (a, b, p); the
            # indexed view puts the (a, b, p) axis first.
            np.add.at(half, (slice(None), coord, slice(None), col),
                      np.moveaxis(s.G[:, :, p.ravel(), a.ravel()], -1, 0))
        return half + half.transpose(0, 1, 3, 2)

    def subset(self, keep: IntArray) -> FactoredGroup:
        """Return the group of the blocks ``keep`` only."""
        emb = tuple(Embedding(e.rows, e.N, tuple(
            Term(t.index, t.G if t.G.ndim == 2 else t.G[keep]) for t in e.terms))
            for e in self.embeddings)
        return FactoredGroup(self.F0[keep], self.nvar, emb, f'{self.label} on a subset')

    def compressed(self, U: FloatArray) -> BlockGroup:
        """Return the single block imposed on the subspace U (K x r): Uᵀ F(x) U, dense."""
        assert self.count == 1
        r = U.shape[1]
        half = np.zeros((self.nvar, r, r))
        for s in self._stacked:
            gU = np.einsum('kx,kpa->xpa', U, s.G[0])                    # (r, N, g)
            uU = U[s.rows].reshape(s.N, s.c, r)                          # (N, c, r)
            T = np.einsum('xpa,pby->abxy', gU, uU)                        # (g, c, r, r)
            np.add.at(half, s.index, T)
        F0 = (U.T @ self.F0[0] @ U)[None]
        return BlockGroup(F0, (half + half.transpose(0, 2, 1))[None], f'{self.label} on a subspace')

    def scaled(self, Q: FloatArray) -> ScaledGroup:
        """Return the group under the congruence F ↦ Q F Qᵀ (Q: ``(J, K, K)``)."""
        parts = []
        J, K = self.count, self.size
        for s in self._stacked:
            g = np.matmul(Q, s.G.reshape(J, K, -1))                      # (J, K, N g)
            u = Q[:, :, s.rows]                                          # (J, K, N c)
            parts.append((s, g, u))
        return ScaledGroup(self, tuple(parts))


@dataclass(frozen=True)
class ScaledGroup:
    """A :class:`FactoredGroup` under the congruence of an interior-point scaling."""

    group: FactoredGroup
    parts: tuple[tuple[_Stacked, FloatArray, FloatArray], ...]

    def value(self, x: FloatArray) -> FloatArray:
        """Return Q (F(x) - F0) Qᵀ for every block."""
        grp = self.group
        J, K = grp.count, grp.size
        half = np.zeros((J, K, K))
        for s, g, u in self.parts:
            gX = np.einsum('jkpa,ab->jkpb', g.reshape(J, K, s.N, s.g), x[s.index])
            half += np.matmul(gX.reshape(J, K, -1), u.transpose(0, 2, 1))
        return half + half.transpose(0, 2, 1)

    def adjoint(self, V: FloatArray) -> FloatArray:
        """Return Σ_j ⟨V_j, Q F_ji Qᵀ⟩ for every coordinate i.

        V is symmetrised first: the formula 2 gᵀ V u holds for a symmetric V only,
        and a V computed as Q B Qᵀ from a symmetric B is symmetric only to rounding,
        an error that Q amplifies (it stalled the interior-point method at a dual
        residual of 1e-8, ``docs/numerics.md`` §11).
        """
        grp = self.group
        J, K = grp.count, grp.size
        V = symmetrised(V)
        out = np.zeros(grp.nvar)
        for s, g, u in self.parts:
            Vu = np.matmul(V, u).reshape(J, K, s.N, s.c)
            np.add.at(out, s.index,
                      2.0 * np.einsum('jkpa,jkpb->ab', g.reshape(J, K, s.N, s.g), Vu))
        return out

    def schur(self) -> FloatArray:
        """Return H_ik = Σ_j ⟨Q F_ji Qᵀ, Q F_jk Qᵀ⟩, ``(nvar, nvar)`` (module docstring)."""
        return schur_complement([self])


def schur_complement(groups: list[ScaledGroup]) -> FloatArray:
    """Return the Schur complement Σ over the groups' blocks, ``(nvar, nvar)``.

    The entries of each pair of embeddings are summed in entry space over every
    group whose embeddings list the same variable entries (a Galerkin or node group and
    the cost block, whose terms are in the same order), then folded into coordinates
    once: the fold is a pass over (Σq c)² numbers, as long as the products themselves
    for small N.
    """
    nvar = groups[0].group.nvar
    acc: dict[tuple[bytes, bytes], tuple[_Stacked, _Stacked, FloatArray]] = {}
    for sg in groups:
        J = sg.group.count
        for i, (a, ga, ua) in enumerate(sg.parts):
            for b, gb, ub in sg.parts[i:]:
                key = (b.index.tobytes(), a.index.tobytes())
                Hu = _pair(J, a, ga, ua, b, gb, ub)        # rows: b's entries, cols: a's
                if key in acc:
                    Hk = acc[key][2]
                    Hk += Hu
                elif (key[1], key[0]) in acc:
                    Hk = acc[key[1], key[0]][2]
                    Hk += Hu.T
                else:
                    acc[key] = (b, a, Hu)
    H = np.zeros((nvar, nvar))
    for (kb, ka), (b, a, Hu) in acc.items():
        cb, levels_b = b.folds
        ca, levels_a = a.folds
        rows = Hu[levels_b[0][1]]       # the first entry of every coordinate: in order
        for pos, ent in levels_b[1:]:
            rows[pos] += Hu[ent]
        block = rows[:, levels_a[0][1]]
        for pos, ent in levels_a[1:]:
            block[:, pos] += rows[:, ent]
        H[np.ix_(cb, ca)] += block
        if kb != ka:
            H[np.ix_(ca, cb)] += block.T
    return H


def _pair(J: int, a: _Stacked, ga: FloatArray, ua: FloatArray, b: _Stacked, gb: FloatArray,
          ub: FloatArray) -> FloatArray:
    """Return the Schur-complement entries between the terms of embeddings b (rows) and a.

    Entry [(β, j), (α, l)] for b's variable entry (β, j) and a's (α, l):
    2 tr(P^ab_lβ P^ba_jα) + 2 tr(Q^ab_αβ R^ba_jl), summed over the J blocks.
    """
    Na, Nb, ca, cb = a.N, b.N, a.c, b.c
    # P^ab = u_aᵀ g_b: [J, p, l, r, β] (p, l over a's rows; r, β over b's columns).
    Pab = np.matmul(ua.transpose(0, 2, 1), gb).reshape(J, Na, ca, Nb, b.g)
    Qab = np.matmul(ga.transpose(0, 2, 1), gb).reshape(J, Na, a.g, Nb, b.g)
    Rba = np.matmul(ub.transpose(0, 2, 1), ua).reshape(J, Nb, cb, Na, ca)
    if a is b:
        return _self_pair(J, a, Pab, Qab, Rba)
    Pba = np.matmul(ub.transpose(0, 2, 1), ga).reshape(J, Nb, cb, Na, a.g)
    X1 = Pab.transpose(2, 4, 0, 1, 3).reshape(ca * b.g, -1)           # [(l, β), (J, p, r)]
    X2 = Pba.transpose(2, 4, 0, 3, 1).reshape(cb * a.g, -1)           # [(j, α), (J, p, r)]
    Xq = Qab.transpose(2, 4, 0, 1, 3).reshape(a.g * b.g, -1)          # [(α, β), (J, p, r)]
    Xr = Rba.transpose(2, 4, 0, 3, 1).reshape(cb * ca, -1)            # [(j, l), (J, p, r)]
    return _combined(X1 @ X2.T, Xq @ Xr.T, ca, b.g, cb, a.g)


def _self_pair(J: int, a: _Stacked, P: FloatArray, Q: FloatArray, R: FloatArray) -> FloatArray:
    """Return :func:`_pair` of an embedding with itself, from the pairs p < r and p = r.

    Swapping the Kronecker indices p and r maps each sum onto itself (Q and R are
    symmetric; the two P factors trade places), so the pairs p > r need not be formed:
    half the products of the general case.
    """
    N, c, g = a.N, a.c, a.g
    up, ur = np.triu_indices(N, 1)
    dg = np.arange(N)
    # T1[(l, β), (j, α)] = Σ_pr P[p, l, r, β] P[r, j, p, α]: with x_pr = P[:, p, :, r, :]
    # it is Σ_{p<r} (x_pr x_rpᵀ + x_rp x_prᵀ) + Σ_p x_pp x_ppᵀ, a symmetric matrix.
    Pt = P.transpose(2, 4, 0, 1, 3)                                    # [l, β, J, p, r]
    D = Pt[:, :, :, dg, dg].reshape(c * g, -1)
    T1 = D @ D.T
    # T2[(α, β), (j, l)] = Σ_pr Q[p, α, r, β] R[r, j, p, l] = S + S with (α, β) and
    # (j, l) swapped, S the sum over p < r, plus the terms p = r.
    Qt = Q.transpose(2, 4, 0, 1, 3)                                    # [α, β, J, p, r]
    Rt = R.transpose(2, 4, 0, 3, 1)                                    # [j, l, J, p, r]
    T2 = (Qt[:, :, :, dg, dg].reshape(g * g, -1) @ Rt[:, :, :, dg, dg].reshape(c * c, -1).T)
    if N > 1:
        AB = Pt[:, :, :, up, ur].reshape(c * g, -1) @ Pt[:, :, :, ur, up].reshape(c * g, -1).T
        T1 += AB
        T1 += AB.T
        S = (Qt[:, :, :, up, ur].reshape(g * g, -1)
             @ Rt[:, :, :, up, ur].reshape(c * c, -1).T).reshape(g, g, c, c)
        T2 += S.reshape(g * g, c * c)
        T2 += S.transpose(1, 0, 3, 2).reshape(g * g, c * c)
    return _combined(T1, T2, c, g, c, g)


def _combined(T1: FloatArray, T2: FloatArray, ca: int, gb: int, cb: int, ga: int
              ) -> FloatArray:
    """Return 2 (T1 + T2) as [(β, j), (α, l)], from T1 [(l, β), (j, α)] and T2 [(α, β), (j, l)]."""
    out = np.empty((gb, cb, ga, ca))
    np.add(T1.reshape(ca, gb, cb, ga).transpose(1, 2, 3, 0),
           T2.reshape(ga, gb, cb, ca).transpose(1, 2, 0, 3), out=out)
    out *= 2.0
    return out.reshape(gb * cb, ga * ca)
