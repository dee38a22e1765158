"""EMS analysis and gain synthesis: Theorems 1-3, with Monte-Carlo and worst-case variants.

The seed paper's Theorems 1-3, its Monte-Carlo counterparts (mcStability,
mc:feasible, mc:optimal) and the worst-case (vertex) design.

Formulations
------------
``split``
    One small LMI per point: the Gauss nodes (exact when the Galerkin matrices
    commute, NUMERICS.md §1), the Monte-Carlo samples (the paper's mc:optimal),
    or the vertices of the support box (worst case). With ``reduce`` only the
    convex-hull vertices of the points are kept, which is exact (§7).
``coupled``
    The Galerkin LMI as one block-sparse block of size (N + 1) n, needed when
    the Galerkin matrices do not commute (total-degree bases with d >= 2,
    non-affine dependence).
``dense``
    The paper's Theorem 3 LMI as written, one block of size (N + 1)(2n + m)
    (square-root Schur factors), kept as the reference.

Conditioning
------------
The F-16 problem is badly scaled (the LQR P spans 1e-3..1e3). Every program is
posed in coordinates z = L^-1 x, v = R^(1/2) u in which the nominal problem is
well balanced, with the quadratic terms of Theorem 3 moved into one shared
Schur block (``Z ⪰ Y Q Y + W^T R W``, exact). Two scalings are tried with
Clarabel, then cvxopt; only an ``optimal`` status is ever reported as success,
and the result states which attempt produced it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .galerkin import GalerkinModel, galerkin
from .lmi import SDP, BlockGroup, SolveOutcome, solve_sdp, sym_basis, sym_from_coords
from .model import UncertainModel, check_shape
from .pc import gauss_rule, generate_expansion
from .region import PointSet, certified_region, reduce_points, scenario_epsilon
from .result import SynthesisResult
from .verify import verification_set, verify_gain

__all__ = ['SynthesisError', 'synthesize', 'analyze', 'sample_parameters', 'METHODS',
           'FORMULATIONS', 'CERTIFICATE_TOL']

FloatArray = NDArray[np.float64]

METHODS = ('pc', 'mc', 'worst_case')
FORMULATIONS = ('auto', 'split', 'coupled', 'dense')
OBJECTIVES = ('trace_y', 'trace_p')
#: Largest eigenvalue (scaled coordinates) up to which an LMI counts as holding.
CERTIFICATE_TOL = 1e-7
_GRID = {1: 401, 2: 41, 3: 15, 4: 9}
#: Y_z (z-coordinates, where the nominal LQR has Y_z = I) counts as singular below this
#: ratio of its extreme eigenvalues: P = Y^-1 is then no usable certificate.
SINGULAR_Y = 1e-9
#: Below this ratio a max-tr-Y optimum has pushed a direction of Y to zero: the objective,
#: not the plant, shapes P there, and min tr P is solved instead.
DEGENERATE_Y = 1e-6
_BISECTION_RTOL = 1e-7


class SynthesisError(RuntimeError):
    """A synthesis that cannot be posed: an unstabilizable model, an unbounded support, ..."""


# -- coordinates ------------------------------------------------------------------

@dataclass(frozen=True)
class Scaling:
    """Coordinates z = L^-1 x and v = R^(1/2) u, and the factor C_z = L^T Q^(1/2)."""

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


def _msqrt(M: FloatArray, power: float) -> FloatArray:
    w, V = np.linalg.eigh(0.5 * (M + M.T))
    return (V * w**power) @ V.T


def _factor(Q: FloatArray) -> FloatArray:
    """Return C with C C^T = Q, dropping the null space (Q may be semidefinite)."""
    w, V = np.linalg.eigh(Q)
    keep = w > 1e-14 * max(w.max(), 1e-300)
    return V[:, keep] * np.sqrt(w[keep])


def check_stabilizable(A: FloatArray, B: FloatArray, where: str) -> None:
    """Raise SynthesisError when (A, B) has an uncontrollable mode with Re >= 0 (PBH test)."""
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if lam.real >= -1e-12:
            M = np.hstack([A - lam * np.eye(n), B.astype(complex)])
            s = np.linalg.svd(M, compute_uv=False)
            if s[-1] <= 1e-10 * max(s[0], 1.0):
                raise SynthesisError(
                    f'(A, B) is not stabilizable at {where}: the mode at λ = {lam:.4g} '
                    'is not controllable, so no gain can stabilise it')


def _riccati(A: FloatArray, B: FloatArray, Q: FloatArray, R: FloatArray) -> FloatArray:
    n = A.shape[0]
    Qs = Q + 1e-9 * max(float(np.abs(Q).max()), 1e-12) * np.eye(n)
    try:
        P = sla.solve_continuous_are(A, B, Qs, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SynthesisError(f'the nominal Riccati equation has no stabilising solution: {exc}'
                             ) from None
    if not np.all(np.isfinite(P)) or np.linalg.eigvalsh(0.5 * (P + P.T)).min() <= 0:
        raise SynthesisError('the nominal Riccati equation has no positive definite solution')
    return 0.5 * (P + P.T)


_SCALINGS: dict[tuple[str, str, float], list[Scaling]] = {}


def _scalings(model: UncertainModel, objective: str, alpha: float = 0.0) -> list[Scaling]:
    """Return the coordinate changes to try, best first (cached per model).

    They come from the nominal problem with the decay rate imposed, whose
    solution is the Riccati solution for A_0 + (alpha / 2) I.
    """
    key = (model.hash, objective, float(alpha))
    if key not in _SCALINGS:
        if len(_SCALINGS) > 256:
            _SCALINGS.pop(next(iter(_SCALINGS)))
        _SCALINGS[key] = _compute_scalings(model, objective, alpha)
    return _SCALINGS[key]


def _compute_scalings(model: UncertainModel, objective: str, alpha: float) -> list[Scaling]:
    A0, B0 = model.nominal()
    R = model.R
    try:
        A0 = A0 + 0.5 * alpha * np.eye(model.n)
        P0 = _riccati(A0, B0, model.Q, R)
    except SynthesisError:
        # The nominal plant cannot decay at alpha; the solver will say whether the
        # robust problem can. Fall back to the coordinates of alpha = 0.
        A0 = A0 - 0.5 * alpha * np.eye(model.n)
        P0 = _riccati(A0, B0, model.Q, R)
    Rhi = _msqrt(R, -0.5)
    C = _factor(model.Q)
    out: list[Scaling] = []
    # Geometric-mean scaling: balances the primal Y ~ P0^-1 against the dual of the
    # max-tr-Y (or min-tr-P) objective, Λ = P0 Λ̃ P0 with
    # A_cl Λ̃ + Λ̃ A_cl^T = -Y0 M Y0, M the objective weight in Y.
    try:
        K0 = -np.linalg.solve(R, B0.T @ P0)
        Acl = A0 + B0 @ K0
        Y0 = np.linalg.inv(P0)
        M = np.eye(model.n) if objective == 'trace_y' else P0 @ P0
        Lt = sla.solve_continuous_lyapunov(Acl, -(Y0 @ M @ Y0))
        Lam = P0 @ (0.5 * (Lt + Lt.T)) @ P0
        Yh, Yhi = _msqrt(Y0, 0.5), _msqrt(Y0, -0.5)
        G = Yh @ _msqrt(Yhi @ np.linalg.inv(Lam) @ Yhi, 0.5) @ Yh
        L = _msqrt(G, 0.5)
        if np.all(np.isfinite(L)) and np.linalg.cond(L) < 1e12:
            out.append(Scaling('geometric', L, np.linalg.inv(L), Rhi, L.T @ C))
    except (np.linalg.LinAlgError, ValueError):
        pass
    L = _msqrt(P0, -0.5)
    riccati = Scaling('riccati', L, np.linalg.inv(L), Rhi, L.T @ C)
    # The geometric mean is derived for max tr Y; min tr P does better in the
    # Riccati coordinates (measured on the F-16, orders 1..20).
    return out + [riccati] if objective == 'trace_y' else [riccati] + out


# -- points -------------------------------------------------------------------------

def sample_parameters(model: UncertainModel, samples: int, seed: int) -> FloatArray:
    """Draw ``samples`` values of Δ with ``default_rng(seed)``, one parameter after the other."""
    if samples < 1:
        raise ValueError(f'samples must be >= 1, got {samples}')
    rng = np.random.default_rng(seed)
    return np.column_stack([p.density.sample(rng, samples) for p in model.parameters])


def _worst_case_points(model: UncertainModel) -> tuple[PointSet, bool]:
    for p in model.parameters:
        if not p.density.bounded:
            raise SynthesisError(
                f'worst_case needs bounded support, but parameter {p.name!r} ~ '
                f'{p.density.spec()} is unbounded; use truncated_normal or beta')
    sup = [p.density.support for p in model.parameters]
    if model.affine:
        delta = np.array(list(itertools.product(*sup)), dtype=float)
        kind, grid = 'vertices', False
    else:
        per = _GRID.get(model.d, 5)
        delta = np.array(list(itertools.product(*[np.linspace(lo, hi, per) for lo, hi in sup])))
        kind, grid = 'grid', True
    g = model.structure.coefficients(delta, model.names)
    return PointSet(g, delta, kind), grid


# -- LMI blocks -----------------------------------------------------------------------

class _Vars:
    """Layout of the decision vector: named slices."""

    def __init__(self, **sizes: int):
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


def _sym_mul(A: FloatArray, E: FloatArray) -> FloatArray:
    """Return A E + E^T A^T for a batch of A (J, n, p) and basis E (v, p, n): (J, v, n, n)."""
    AE = np.einsum('jik,vkl->jvil', A, E)
    return AE + AE.transpose(0, 1, 3, 2)


def _embed(blocks: list[tuple[int, int, FloatArray]], size: int, nv: int) -> FloatArray:
    out = np.zeros((nv, size, size))
    for r, c, M in blocks:
        out[:, r:r + M.shape[1], c:c + M.shape[2]] += M
    return out


def _cost_block(V: _Vars, n: int, m: int, Cz: FloatArray, with_z: bool) -> BlockGroup:
    """Return ``-[[Z, Y C, W^T], [C^T Y, I, 0], [W, 0, I]] ⪯ 0``: Z ⪰ Y Q Y + W^T R W."""
    r = Cz.shape[1]
    k = n + r + m
    EY, EW = sym_basis(n), _w_basis(m, n)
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


@lru_cache(maxsize=32)
def _w_basis(m: int, n: int) -> FloatArray:
    E = np.zeros((m * n, m, n))
    for i in range(m * n):
        E[i].flat[i] = 1.0
    return E


def _psd_block(V: _Vars, name: str, n: int, shift: float = 0.0, label: str = '') -> BlockGroup:
    """Return the block ``shift I - Y ⪯ 0``, i.e. ``Y ⪰ shift I``."""
    F = V.coef(name, -sym_basis(n))
    return BlockGroup((shift * np.eye(n))[None], F[None], label or f'{name} >= {shift:g} I')


def _inverse_block(V: _Vars, n: int) -> BlockGroup:
    """Return ``-[[X, I], [I, Y]] ⪯ 0``: X ⪰ Y^-1 = P (objective trace_p)."""
    E = sym_basis(n)
    F = np.zeros((V.n, 2 * n, 2 * n))
    F[V.slices['x'], :n, :n] = -E
    F[V.slices['y'], n:, n:] = -E
    F0 = np.zeros((1, 2 * n, 2 * n))
    F0[0, :n, n:] = -np.eye(n)
    F0[0, n:, :n] = -np.eye(n)
    return BlockGroup(F0, F[None], 'X >= P')


def _objective(V: _Vars, n: int, sc: Scaling, objective: str) -> FloatArray:
    """Return c for max tr Y (= min -<L^T L, Y_z>) or min tr P (<= <L^-1 L^-T, X_z>)."""
    c = np.zeros(V.n)
    E = sym_basis(n)
    if objective == 'trace_y':
        M = sc.L.T @ sc.L
        c[V.slices['y']] = -np.einsum('ab,vab->v', M, E)
    else:
        M = sc.Li @ sc.Li.T
        c[V.slices['x']] = np.einsum('ab,vab->v', M, E)
    return c


def _node_blocks(V: _Vars, Az: FloatArray, Bz: FloatArray, alpha: float, with_z: bool
                 ) -> BlockGroup:
    """Return ``Sym(A_j Y + B_j W) + alpha Y (+ Z) ⪯ 0`` at every point j."""
    J, n, m = Bz.shape
    F = np.zeros((J, V.n, n, n))
    EY = sym_basis(n)
    F[:, V.slices['y']] = _sym_mul(Az, EY) + alpha * EY
    F[:, V.slices['w']] = _sym_mul(Bz, _w_basis(m, n))
    if with_z:
        F[:, V.slices['z']] = EY
    return BlockGroup(np.zeros((J, n, n)), F, 'nodes')


def _galerkin_block(V: _Vars, gal: GalerkinModel, sc: Scaling, alpha: float, with_z: bool
                    ) -> BlockGroup:
    """Return the coupled LMI ``Sym(Ā 𝒴 + B̄ 𝒲) + I ⊗ (alpha Y + Z) ⪯ 0``, 𝒴 = I ⊗ Y (z-coords)."""
    s = gal.model.structure
    N1, n, m = gal.terms, gal.model.n, gal.model.m
    Az = np.kron(np.eye(N1), sc.A(s.A0))
    Bz = np.kron(np.eye(N1), sc.B(s.B0))
    for T, t in zip(gal.T, s.terms, strict=True):
        Az += np.kron(T, sc.A(t.A))
        Bz += np.kron(T, sc.B(t.B))
    eye = np.eye(N1)
    EY = np.stack([np.kron(eye, E) for E in sym_basis(n)])
    EW = np.stack([np.kron(eye, E) for E in _w_basis(m, n)])
    F = np.zeros((V.n, N1 * n, N1 * n))
    F[V.slices['y']] = _sym_mul(Az[None], EY)[0] + alpha * EY
    F[V.slices['w']] = _sym_mul(Bz[None], EW)[0]
    if with_z:
        F[V.slices['z']] = EY
    return BlockGroup(np.zeros((1, N1 * n, N1 * n)), F[None], 'galerkin')


def _dense_block(V: _Vars, gal: GalerkinModel, sc: Scaling, alpha: float) -> BlockGroup:
    """Return the paper's Theorem 3 LMI as written (square-root Schur factors), one block."""
    s = gal.model.structure
    N1, n, m = gal.terms, gal.model.n, gal.model.m
    r = sc.Cz.shape[1]
    eye = np.eye(N1)
    Az = np.kron(eye, sc.A(s.A0))
    Bz = np.kron(eye, sc.B(s.B0))
    for T, t in zip(gal.T, s.terms, strict=True):
        Az += np.kron(T, sc.A(t.A))
        Bz += np.kron(T, sc.B(t.B))
    Cbar = np.kron(eye, sc.Cz)
    a, b = N1 * n, N1 * r
    k = a + b + N1 * m
    EY = np.stack([np.kron(eye, E) for E in sym_basis(n)])
    EW = np.stack([np.kron(eye, E) for E in _w_basis(m, n)])
    YC = EY @ Cbar
    Fy = _embed([(0, 0, _sym_mul(Az[None], EY)[0] + alpha * EY), (0, a, YC),
                 (a, 0, YC.transpose(0, 2, 1))], k, EY.shape[0])
    Fw = _embed([(0, 0, _sym_mul(Bz[None], EW)[0]), (0, a + b, EW.transpose(0, 2, 1)),
                 (a + b, 0, EW)], k, EW.shape[0])
    F = np.zeros((V.n, k, k))
    F[V.slices['y']] = Fy
    F[V.slices['w']] = Fw
    F0 = np.zeros((1, k, k))
    F0[0, a:, a:] = -np.eye(b + N1 * m)
    return BlockGroup(F0, F[None], 'dense')


# -- problem assembly -------------------------------------------------------------------

@dataclass(frozen=True)
class _Posed:
    """What a design needs besides the scaling: its points or its Galerkin model."""

    formulation: str
    points: PointSet | None
    gal: GalerkinModel | None


def _theorem3_sdp(model: UncertainModel, posed: _Posed, sc: Scaling, objective: str,
                  alpha: float) -> tuple[SDP, _Vars]:
    n, m = model.n, model.m
    nY = n * (n + 1) // 2
    dense = posed.formulation == 'dense'
    sizes = {'y': nY, 'w': m * n}
    if not dense:
        sizes['z'] = nY
    if objective == 'trace_p':
        sizes['x'] = nY
    V = _Vars(**sizes)
    groups = []
    if posed.formulation == 'split':
        A, B = model.structure.matrices(posed.points.g)  # type: ignore[union-attr]
        groups.append(_node_blocks(V, sc.A(A), sc.B(B), alpha, with_z=True))
    elif posed.formulation == 'coupled':
        groups.append(_galerkin_block(V, posed.gal, sc, alpha, with_z=True))  # type: ignore
    else:
        groups.append(_dense_block(V, posed.gal, sc, alpha))  # type: ignore[arg-type]
    if not dense:
        groups.append(_cost_block(V, n, m, sc.Cz, with_z=True))
    groups.append(_psd_block(V, 'y', n, 0.0, 'Y >= 0'))
    if objective == 'trace_p':
        groups.append(_inverse_block(V, n))
    return SDP(_objective(V, n, sc, objective), tuple(groups)), V


def _theorem2_sdp(model: UncertainModel, posed: _Posed, sc: Scaling, alpha: float
                  ) -> tuple[SDP, _Vars]:
    """Return Theorem 2 as published: a feasibility problem in Y ⪰ I and W.

    Sym(A Y + B W) + alpha Y ⪯ 0 at every block (or the coupled Galerkin LMI);
    the LMI is homogeneous, so Y ⪰ I only fixes the scale.
    """
    n, m = model.n, model.m
    V = _Vars(y=n * (n + 1) // 2, w=m * n)
    if posed.formulation == 'split':
        A, B = model.structure.matrices(posed.points.g)  # type: ignore[union-attr]
        lmi = _node_blocks(V, sc.A(A), sc.B(B), alpha, with_z=False)
    else:
        lmi = _galerkin_block(V, posed.gal, sc, alpha, with_z=False)  # type: ignore[arg-type]
    return SDP(np.zeros(V.n), (lmi, _psd_block(V, 'y', n, 1.0, 'Y >= I'))), V


def _recentred(sc: Scaling, out: SolveOutcome, V: _Vars) -> Scaling | None:
    """Return coordinates centred on an approximate solution: L L^T = Y, so Y_z = I there."""
    if out.x is None:
        return None
    n = sc.L.shape[0]
    Y = sc.L @ sym_from_coords(out.x[V.slices['y']], n) @ sc.L.T
    w, U = np.linalg.eigh(0.5 * (Y + Y.T))
    if not np.all(np.isfinite(w)) or w.max() <= 0:
        return None
    w = np.maximum(w, 1e-10 * w.max())
    L = (U * np.sqrt(w)) @ U.T
    Cq = np.linalg.solve(sc.L.T, sc.Cz)  # Q^(1/2) factor in x-coordinates
    return Scaling('recentred', L, np.linalg.inv(L), sc.Rhi, L.T @ Cq)


def _solve_chain(build: Any, scalings: list[Scaling], solver: str
                 ) -> tuple[SolveOutcome, Scaling, SDP, _Vars, list[str], float]:
    """Solve with a chain of attempts; stop at the first optimal (or infeasible) answer.

    1. Clarabel in the best coordinates;
    2. cvxopt, an independent interior-point solver that copes better with the
       degenerate optima of many nearly redundant blocks (unreduced sample sets),
       in each set of coordinates;
    3. both again in coordinates re-centred on Clarabel's approximate solution,
       for problems whose solution lies far from the nominal one (large decay rates).

    With one solver named, only that solver is used, in every set of coordinates.
    """
    if solver not in ('auto', 'clarabel', 'cvxopt'):
        raise ValueError(f"solver must be 'auto', 'clarabel' or 'cvxopt', got {solver!r}")
    log: list[str] = []
    total = 0.0
    first = None
    seed = None

    def attempts() -> Any:
        if solver == 'auto':
            yield 'clarabel', scalings[0]
            for sc in scalings:
                yield 'cvxopt', sc
        else:
            for sc in scalings:
                yield solver, sc
        rec = _recentred(*seed) if seed is not None else None
        if rec is not None:
            for name in (('clarabel', 'cvxopt') if solver == 'auto' else (solver,)):
                yield name, rec

    for name, sc in attempts():
        sdp, V = build(sc)
        out = solve_sdp(sdp, name)
        total += out.solve_time_s
        log.append(f'{name} ({sc.name} scaling): {out.status} [{out.detail}]')
        if out.status in ('optimal', 'infeasible'):
            return out, sc, sdp, V, log, total
        if first is None:
            first = (out, sc, sdp, V)
        if seed is None and out.x is not None and name == 'clarabel':
            seed = (sc, out, V)
    assert first is not None
    return (*first, log, total)


def _singular_y(out: SolveOutcome, V: _Vars, n: int, ratio: float = SINGULAR_Y) -> bool:
    if not out.ok or out.x is None:
        return False
    w = np.linalg.eigvalsh(sym_from_coords(out.x[V.slices['y']], n))
    return bool(w[0] <= ratio * max(w[-1], 1e-300))


def _solver_label(log: list[str]) -> str:
    """Return the solver that answered, stating any fallback: 'cvxopt (after clarabel x2)'."""
    names = [e.split(' ')[0] for e in log]
    if len(names) <= 1:
        return names[0] if names else ''
    return f'{names[-1]} (fallback after {", ".join(e.split(" [")[0] for e in log[:-1])})'


def _pose(model: UncertainModel, method: str, order: int, truncation: str, samples: int,
          seed: int, formulation: str, theorem: int) -> tuple[_Posed, dict[str, Any], list[str]]:
    """Choose the formulation and build the points or the Galerkin model."""
    notes: list[str] = []
    if formulation not in FORMULATIONS:
        raise ValueError(f'formulation must be one of {", ".join(FORMULATIONS)}, '
                         f'got {formulation!r}')
    if method == 'pc':
        gal = galerkin(model, generate_expansion(order, model.densities, truncation))
        commuting = gal.joint_eigenvalues is not None
        info = {'basis_terms': gal.terms, 'galerkin_commutator': gal.commutator}
        if formulation == 'auto':
            formulation = 'split' if commuting else 'coupled'
            why = (f'the Galerkin matrices commute (|[T_i, T_j]| = {gal.commutator:.1e}): '
                   f'exact split into {gal.terms} node blocks' if commuting else
                   f'the Galerkin matrices do not commute (|[T_i, T_j]| = '
                   f'{gal.commutator:.2g}): coupled LMI')
            info['choice'] = f'auto: {why}'
        elif formulation == 'split' and not commuting:
            raise ValueError(f"formulation 'split' is exact only when the Galerkin matrices "
                             f'commute; here |[T_i, T_j]| = {gal.commutator:.2g}. Use auto or '
                             'coupled')
        if formulation == 'dense' and theorem != 3:
            raise ValueError("formulation 'dense' is the paper's Theorem 3 LMI; use theorem 3")
        for p in model.parameters:
            if not p.density.bounded and order > 0:
                nodes = gauss_rule(p.density, order + 1)[0]
                notes.append(
                    f'warning: {p.name} ~ {p.density.spec()} has unbounded support; at order '
                    f'{order} its Gauss nodes reach [{nodes.min():.3g}, {nodes.max():.3g}] and '
                    'spread further with every order, so the design grows more conservative '
                    'instead of converging (NUMERICS.md §5); consider truncated_normal or beta')
        points = None
        if formulation == 'split':
            mu = gal.joint_eigenvalues
            delta = gal.block_nodes()
            points = PointSet(mu, delta, 'gauss_nodes' if delta is not None else 'eigenvalues')
        return _Posed(formulation, points, gal), info, notes
    if formulation not in ('auto', 'split'):
        raise ValueError(f"formulation {formulation!r} applies to method pc only")
    if method == 'mc':
        delta = sample_parameters(model, samples, seed)
        g = model.structure.coefficients(delta, model.names)
        return _Posed('split', PointSet(g, delta, 'samples'), None), {}, notes
    if method == 'worst_case':
        points, grid = _worst_case_points(model)
        info = {'grid': grid}
        if grid:
            notes.append('worst case on a grid of the support box: the dependence is not '
                         'affine, so the design is checked on the grid, not proven for the box')
        return _Posed('split', points, None), info, notes
    raise ValueError(f'method must be one of {", ".join(METHODS)}, got {method!r}')


def _blocks_info(sdp: SDP, posed: _Posed, model: UncertainModel, reduction: dict[str, Any] | None
                 ) -> dict[str, Any]:
    """Describe the LMI: its point (or Galerkin) blocks, the shared blocks, the paper's size."""
    first, rest = sdp.groups[0], sdp.groups[1:]
    n, m = model.n, model.m
    paper_blocks = (reduction['points'] if reduction else
                    posed.points.count if posed.points is not None else
                    posed.gal.terms if posed.gal is not None else 0)  # type: ignore[union-attr]
    info: dict[str, Any] = {
        'count': first.count,
        'sizes': [first.size] * first.count,
        'shared': {g.label: g.size for g in rest},
        # The LMI as the paper writes it has (N + 1)(2n + m) rows for PC and S(2n + m) for MC.
        'lmi_size': int(paper_blocks) * (2 * n + m),
    }
    if reduction is not None:
        info.update(reduction)
        info['reduced'] = True
    elif posed.points is not None:
        info.update({'points': posed.points.count, 'hull_vertices': None, 'reduced': False,
                     'reduction': 'not requested'})
    else:
        info.update({'points': None, 'hull_vertices': None, 'reduced': False,
                     'reduction': f'not applicable: the {posed.formulation} formulation has no '
                                  'point blocks to reduce'})
    return info


def _certified_alpha(P: FloatArray, Acl: FloatArray) -> float:
    """Return the largest alpha with Acl^T P + P Acl + alpha P ⪯ 0 for every Acl in the batch."""
    Ph = _msqrt(P, -0.5)
    S = Ph @ (Acl.transpose(0, 2, 1) @ P + P @ Acl) @ Ph
    return float(-np.linalg.eigvalsh(0.5 * (S + S.transpose(0, 2, 1))).max())


def _galerkin_closed_loop(gal: GalerkinModel, K: FloatArray) -> FloatArray:
    return gal.Abar + gal.Bbar @ np.kron(np.eye(gal.terms), K)


def _certificate_on_set(vset: tuple[FloatArray, str, FloatArray, FloatArray], sc: Scaling,
                        Yz: FloatArray, Wz: FloatArray, alpha: float, lmi: str
                        ) -> tuple[float, float]:
    """Return the largest eigenvalue of the per-Δ LMI on the verification set.

    Also returns the fraction of the set where the LMI holds.
    """
    _, _, A, B = vset
    Az, Bz = sc.A(A), sc.B(B)
    AY = Az @ Yz + Bz @ Wz
    F = AY + AY.transpose(0, 2, 1) + alpha * Yz
    if lmi == 'cost':
        YC = Yz @ sc.Cz
        F = F + YC @ YC.T + Wz.T @ Wz
    lam = np.linalg.eigvalsh(F).max(axis=1)
    return float(lam.max()), float(np.mean(lam <= CERTIFICATE_TOL))


def synthesize(model: UncertainModel, method: str = 'pc', *, order: int = 5,
               truncation: str = 'total', samples: int = 200, seed: int = 0, theorem: int = 3,
               objective: str = 'trace_y', decay_rate: float = 0.0,
               maximize_decay: bool = False, cost_bound: float = 10.0,
               formulation: str = 'auto', reduce: bool = True, solver: str = 'auto',
               scenario_beta: float = 1e-6, worst_case_reference: bool = True,
               verify: bool = True) -> SynthesisResult:
    """Design a state-feedback gain u = Kx that is EMS-stabilising for the random plant.

    Parameters
    ----------
    model
        The uncertain model.
    method
        ``'pc'`` (polynomial chaos, the paper), ``'mc'`` (the LMIs at ``samples``
        plants drawn with ``seed``) or ``'worst_case'`` (the vertices of the
        support box; a grid for non-affine dependence).
    order, truncation
        PC order and basis truncation (``'total'`` or ``'tensor'``).
    samples, seed
        Monte-Carlo sample size and seed (``numpy.random.default_rng(seed)``).
    theorem
        3 (default): the optimal gain of Theorem 3. 2: a gain certified to
        decay at ``decay_rate`` (Theorem 2); of the many, the one with the
        least expected-cost bound tr P.
    objective
        Theorem 3: ``'trace_y'`` (maximise tr Y, as published) or ``'trace_p'``
        (minimise tr P, the bound on the expected cost for E[x0 x0^T] = I).
    decay_rate
        Certified decay rate alpha of E[x^T P x] to impose (0: none).
    maximize_decay
        Theorem 2: find the largest certified alpha whose expected-cost bound
        tr P stays within ``cost_bound`` times the nominal LQR's tr P.
    formulation
        ``'auto'``, ``'split'``, ``'coupled'`` or ``'dense'`` (see the module docstring).
    reduce
        Keep only the convex-hull vertices of the points (exact; split formulations).
    solver
        ``'auto'`` (Clarabel, then cvxopt), ``'clarabel'`` or ``'cvxopt'``.
    scenario_beta
        Confidence parameter of the scenario bound reported for ``'mc'``.
    worst_case_reference
        Also solve the worst-case design, to report ``worst_case_gap``.
    verify
        Check the gain over the support afterwards.

    Returns
    -------
    SynthesisResult
        Its ``status`` says whether the solve is ``optimal``; the gain is None otherwise.

    Raises
    ------
    ValueError
        On invalid arguments (naming the field).
    SynthesisError
        When the problem cannot be posed (unstabilizable model, unbounded support
        for ``worst_case``).

    Examples
    --------
    >>> from pc_robust_ros.core import load_model
    >>> r = synthesize(load_model(), 'pc', order=5)
    >>> r.status, round(r.trace_y, 3)
    ('optimal', 733.081)
    """
    if method not in METHODS:
        raise ValueError(f'method must be one of {", ".join(METHODS)}, got {method!r}')
    if theorem not in (2, 3):
        raise ValueError(f'theorem must be 2 or 3, got {theorem!r}')
    if objective not in OBJECTIVES:
        raise ValueError(f'objective must be one of {", ".join(OBJECTIVES)}, got {objective!r}')
    if not math.isfinite(decay_rate) or decay_rate < 0:
        raise ValueError(f'decay_rate must be >= 0, got {decay_rate!r}')
    if theorem == 2 and decay_rate <= 0 and not maximize_decay:
        raise ValueError('theorem 2 needs decay_rate > 0, or maximize_decay')
    if method == 'pc' and (not isinstance(order, (int, np.integer)) or order < 0):
        raise ValueError(f'order must be an integer >= 0, got {order!r}')
    if method == 'mc' and (not isinstance(samples, (int, np.integer)) or samples < 1):
        raise ValueError(f'samples must be an integer >= 1, got {samples!r}')
    A0, B0 = model.nominal()
    check_stabilizable(A0, B0, 'the mean of Δ')

    posed, pose_info, notes = _pose(model, method, order, truncation, samples, seed,
                                    formulation, theorem)
    reduction = None
    full = posed
    if reduce and posed.points is not None:
        kept, reduction = reduce_points(posed.points)
        posed = replace(posed, points=kept)

    def run(obj: str, a: float, feasibility: bool = False) -> tuple[Any, ...]:
        scs = _scalings(model, obj, a)
        if feasibility:
            return _solve_chain(lambda sc: _theorem2_sdp(model, posed, sc, a), scs, solver)
        return _solve_chain(lambda sc: _theorem3_sdp(model, posed, sc, obj, a), scs, solver)

    alpha = float(decay_rate)
    lmi = 'cost'  # which LMI the certificate satisfies: Theorem 3's or Theorem 2's
    if theorem == 2 and maximize_decay:
        # The largest alpha whose least expected-cost bound stays within cost_bound
        # times the nominal LQR's (without a bound, high gain buys any decay rate).
        limit = cost_bound * float(np.trace(_riccati(A0, B0, model.Q, model.R)))
        objective = 'trace_p'
        alpha, out, sc, sdp, V, log, total_time = _maximize_decay(
            lambda a: (lambda sc: _theorem3_sdp(model, posed, sc, 'trace_p', a),
                       _scalings(model, 'trace_p', a)), solver, limit)
    elif theorem == 2:
        # Theorem 2's LMI is homogeneous in (Y, W): among its solutions, take the one
        # with the least expected-cost bound (Theorem 3 with the decay constraint and
        # objective trace_p; same feasible set, as scaling (Y, W) by a small c > 0
        # makes Theorem 3's quadratic terms negligible). Should that solve not
        # converge, Theorem 2's own LMI gives a feasible gain, or an infeasibility
        # certificate.
        objective = 'trace_p'
        out, sc, sdp, V, log, total_time = run('trace_p', alpha)
        if out.status != 'optimal':
            out2, sc2, sdp2, V2, log2, t2 = run('trace_p', alpha, feasibility=True)
            total_time += t2
            log += log2
            if out2.status in ('optimal', 'infeasible'):
                out, sc, sdp, V, lmi = out2, sc2, sdp2, V2, 'decay'
                if out2.ok:
                    notes.append('the least-cost selection did not converge; this is a '
                                 "feasible gain of Theorem 2's LMI, not the least-cost one")
    else:
        out, sc, sdp, V, log, total_time = run(objective, alpha)
        if objective == 'trace_y' and (_singular_y(out, V, model.n, DEGENERATE_Y) or
                                       (alpha > 0 and out.status not in ('optimal',
                                                                         'infeasible'))):
            # Max tr Y can put its optimum at a singular Y (P unbounded), typically
            # under a decay constraint; min tr P has a finite optimum whenever the
            # LMI is feasible.
            out2, sc2, sdp2, V2, log2, t2 = run('trace_p', alpha)
            total_time += t2
            log += log2
            if out2.ok:
                notes.append('maximising tr Y has its optimum at a singular Y (P unbounded) '
                             'here; the gain minimises tr P instead (objective trace_p)')
                out, sc, sdp, V, objective = out2, sc2, sdp2, V2, 'trace_p'
            elif alpha > 0:
                # Is there any finite certificate? Theorem 2's homogeneous LMI decides.
                out3, sc3, sdp3, V3, log3, t3 = run('trace_p', alpha, feasibility=True)
                total_time += t3
                log += log3
                if out3.status == 'infeasible':
                    out, sc, sdp, V = out3, sc3, sdp3, V3

    blocks = _blocks_info(sdp, posed, model, reduction)
    blocks.update(pose_info)
    base = dict(method=method, order=order if method == 'pc' else None,
                samples=samples if method == 'mc' else None,
                seed=seed if method == 'mc' else None, formulation=posed.formulation,
                solver=_solver_label(log), n_variables=sdp.nvar,
                blocks=blocks, solve_time_s=total_time)
    zeta = model.n * (model.n + 1) // 2 + model.m * model.n + (1 if theorem == 2 else 0)
    eps = scenario_epsilon(zeta, samples, scenario_beta) if method == 'mc' else None
    if not out.ok:
        reason = '; '.join(log)
        if out.status == 'infeasible':
            what = (f'no gain certifies decay rate {alpha:g}' if alpha > 0 else
                    'no common (Y, W) satisfies the LMI at every block')
            reason = f'infeasible: {what} ({reason})'
        reason = '; '.join(notes + [reason])
        return SynthesisResult(K=None, P=None, Y=None, W=None, trace_y=None, p_norm=None,
                               alpha=None, status=out.status, reason=reason,
                               scenario_epsilon=eps, **base)

    x = out.x
    assert x is not None
    n, m = model.n, model.m
    Yz = sym_from_coords(x[V.slices['y']], n)
    Wz = x[V.slices['w']].reshape(m, n)
    Y, W = sc.unscale(Yz, Wz)
    Y = 0.5 * (Y + Y.T)
    if _singular_y(out, V, n) or np.linalg.eigvalsh(Y).min() <= 0:
        w = np.linalg.eigvalsh(Yz)
        return SynthesisResult(
            K=None, P=None, Y=None, W=None, trace_y=None, p_norm=None, alpha=None,
            status='failed', scenario_epsilon=eps, **base,
            reason='; '.join(notes + [f'the optimal Y is singular (eigenvalues of Y_z from '
                                      f'{w[0]:.2g} to {w[-1]:.2g}): P = Y^-1 is unbounded, so '
                                      'there is no usable certificate', *log]))
    P = np.linalg.inv(Y)
    P = 0.5 * (P + P.T)
    K = W @ P

    # The decay rate that P itself certifies, on the blocks it was imposed on. It must
    # meet the request (and be > 0, EMS stability), or the certificate is not one.
    if posed.points is not None:
        Ab, Bb = model.structure.matrices(posed.points.g)
        cert_alpha = _certified_alpha(P, Ab + Bb @ K)
    else:
        cert_alpha = _certified_alpha(np.kron(np.eye(posed.gal.terms), P),  # type: ignore
                                      _galerkin_closed_loop(posed.gal, K)[None])  # type: ignore
    if not cert_alpha > max(alpha * (1 - 1e-6), 0.0):
        return SynthesisResult(
            K=None, P=None, Y=None, W=None, trace_y=None, p_norm=None, alpha=None,
            status='failed', scenario_epsilon=eps, **base,
            reason='; '.join(notes + [f'the solution certifies decay rate {cert_alpha:.6g}, '
                                      f'not the {alpha:g} asked for: P = Y^-1 is too ill-'
                                      f'conditioned to be a certificate', *log]))
    verification: dict[str, Any] = {}
    if verify:
        vset = verification_set(model)
        verification = verify_gain(model, K, vset)
        lam, frac = _certificate_on_set(vset, sc, Yz, Wz, alpha, lmi)
        verification['lmi_max_eig_on_set'] = lam
        verification['lmi_holds_fraction'] = frac
    verification['lmi_residual'] = sdp.max_eig(x)
    verification['certificate_tol'] = CERTIFICATE_TOL
    verification['decay_rate_requested'] = alpha
    verification['scaling'] = sc.name
    verification['lmi'] = ('theorem 3 (cost)' if lmi == 'cost' else 'theorem 2 (decay)')
    verification['objective'] = objective if lmi == 'cost' else None
    verification['trace_p'] = float(np.trace(P))
    if method == 'mc':
        verification['scenario_beta'] = scenario_beta
        verification['scenario_decision_variables'] = zeta
    if notes:
        verification['warnings'] = notes

    region, mass = _region(model, full, method, pose_info)
    gap = None
    if worst_case_reference and method != 'worst_case' and theorem == 3 and model.bounded:
        gap = _worst_case_gap(model, objective, alpha, float(np.trace(Y)), float(np.trace(P)))
    reason = '; '.join(notes + ([f'after {"; ".join(log[:-1])}'] if len(log) > 1 else []))
    return SynthesisResult(
        K=K, P=P, Y=Y, W=W, trace_y=float(np.trace(Y)), p_norm=float(np.linalg.norm(P, 2)),
        alpha=cert_alpha, status='optimal', reason=reason, verification=verification,
        worst_case_gap=gap, certified_region=region, certified_mass=mass,
        scenario_epsilon=eps, points=None if posed.points is None else posed.points.g, **base)


def _region(model: UncertainModel, posed: _Posed, method: str, info: dict[str, Any]
            ) -> tuple[dict[str, Any], float]:
    if posed.points is None:
        why = ('the Galerkin matrices do not commute, so the LMI holds for the projected '
               'system, at no set of Δ that a hull argument can name' if posed.formulation ==
               'coupled' else 'the dense LMI certifies the Galerkin-projected system')
        if posed.formulation == 'dense' and posed.gal is not None and \
                posed.gal.joint_eigenvalues is not None:
            mu = posed.gal.joint_eigenvalues
            pts = PointSet(mu, posed.gal.block_nodes(), 'gauss_nodes')
            return certified_region(model, pts)
        return certified_region(model, None, reason=why)
    return certified_region(model, posed.points, box=method == 'worst_case',
                            grid=bool(info.get('grid')))


_WORST_CASE: dict[tuple[str, str, float], tuple[float, float] | None] = {}


def _worst_case_cached(model: UncertainModel, objective: str, alpha: float
                       ) -> tuple[float, float] | None:
    key = (model.hash, objective, alpha)
    if key not in _WORST_CASE:
        r = synthesize(model, 'worst_case', objective=objective, decay_rate=alpha,
                       worst_case_reference=False, verify=False)
        _WORST_CASE[key] = (r.trace_y, float(np.trace(r.P))) if r.ok else None  # type: ignore
        if len(_WORST_CASE) > 64:
            _WORST_CASE.pop(next(iter(_WORST_CASE)))
    return _WORST_CASE[key]


def _worst_case_gap(model: UncertainModel, objective: str, alpha: float, trace_y: float,
                    trace_p: float) -> float | None:
    """Return how much less conservative than the worst case a design is (>= 0)."""
    try:
        wc = _worst_case_cached(model, objective, alpha)
    except SynthesisError:
        return None
    if wc is None:
        return None
    if objective == 'trace_y':
        return (trace_y - wc[0]) / abs(wc[0])
    return (wc[1] - trace_p) / abs(wc[1])


def _maximize_decay(build: Any, solver: str, limit: float) -> tuple[Any, ...]:
    """Bisect on alpha (a GEVP): the largest alpha with an optimal solve and tr P <= limit."""
    total = 0.0
    solves = 0

    def feasible(a: float) -> tuple[bool, Any]:
        nonlocal total, solves
        try:
            out, sc, sdp, V, lg, t = _solve_chain(*build(a), solver)
        except SynthesisError:  # no nominal solution at this decay rate
            return False, None
        total += t
        solves += 1
        ok = out.ok and _trace_p(out, sc, V) <= limit
        return ok, (out, sc, sdp, V, lg)

    ok, best = feasible(0.0)
    if not ok:
        return (0.0, *best, total)
    lo, hi = 0.0, 1.0
    while hi <= 1e6:
        ok, sol = feasible(hi)
        if not ok:
            break
        lo, best = hi, sol
        hi *= 2.0
    while hi - lo > _BISECTION_RTOL * max(hi, 1e-12):
        mid = 0.5 * (lo + hi)
        ok, sol = feasible(mid)
        if ok:
            lo, best = mid, sol
        else:
            hi = mid
    out, sc, sdp, V, lg = best
    return (lo, out, sc, sdp, V, [f'bisection on alpha ({solves} solves); {lg[-1]}'], total)


def _trace_p(out: SolveOutcome, sc: Scaling, V: _Vars) -> float:
    n = sc.L.shape[0]
    Yz = sym_from_coords(out.x[V.slices['y']], n)  # type: ignore[index]
    return float(np.trace(sc.Li.T @ np.linalg.inv(Yz) @ sc.Li))


# -- Theorem 1 --------------------------------------------------------------------------

def analyze(model: UncertainModel, K: Any, method: str = 'pc', *, order: int = 5,
            truncation: str = 'total', samples: int = 200, seed: int = 0,
            formulation: str = 'auto', reduce: bool = True, solver: str = 'auto',
            scenario_beta: float = 1e-6) -> SynthesisResult:
    """Certify EMS stability of u = Kx with the largest decay rate alpha (Theorem 1, a GEVP).

    Bisection on alpha over the feasibility of
    ``A_cl^T P + P A_cl + alpha P ⪯ 0`` at every block (or the coupled Galerkin
    LMI), P ⪰ 0, tr P fixed.

    Parameters
    ----------
    model
        The uncertain model.
    K
        The gain, m x n.
    method, order, truncation, samples, seed, formulation, reduce, solver, scenario_beta
        As for :func:`synthesize`.

    Returns
    -------
    SynthesisResult
        ``alpha`` is the certified decay rate and ``P`` its certificate;
        status ``infeasible`` when no alpha >= 0 can be certified.
    """
    K = check_shape(K, model.m, model.n, 'K')
    if method not in METHODS:
        raise ValueError(f'method must be one of {", ".join(METHODS)}, got {method!r}')
    if formulation == 'dense':
        raise ValueError("formulation 'dense' is the Theorem 3 LMI; use auto, split or coupled")
    posed, pose_info, notes = _pose(model, method, order, truncation, samples, seed,
                                    formulation, 1)
    reduction = None
    if reduce and posed.points is not None:
        kept, reduction = reduce_points(posed.points)
        posed = replace(posed, points=kept)
    n = model.n
    if posed.points is not None:
        A, B = model.structure.matrices(posed.points.g)
        Acl = A + B @ K
    else:
        Acl = _galerkin_closed_loop(posed.gal, K)[None]  # type: ignore[arg-type]
    eig_max = float(np.linalg.eigvals(Acl).real.max())
    # Coordinates from the nominal closed loop's Lyapunov function.
    A0, B0 = model.nominal()
    Acl0 = A0 + B0 @ K
    L = np.eye(n)
    if np.linalg.eigvals(Acl0).real.max() < 0:
        Pk = sla.solve_continuous_lyapunov(Acl0.T, -(model.Q + K.T @ model.R @ K + 1e-9 *
                                                     np.eye(n)))
        Pk = 0.5 * (Pk + Pk.T)
        if np.linalg.eigvalsh(Pk).min() > 0:
            L = _msqrt(Pk, -0.5)
    Li = np.linalg.inv(L)
    big = Acl.shape[-1]
    Lb = np.kron(np.eye(big // n), L)
    Acl_z = np.linalg.inv(Lb) @ Acl @ Lb
    V = _Vars(p=n * (n + 1) // 2, t=1)
    E = sym_basis(n)
    Eb = np.stack([np.kron(np.eye(big // n), e) for e in E])

    def build(alpha: float) -> SDP:
        J = Acl_z.shape[0]
        F = np.zeros((J, V.n, big, big))
        AtE = np.einsum('jki,vkl->jvil', Acl_z, Eb)  # A^T E
        F[:, V.slices['p']] = AtE + AtE.transpose(0, 1, 3, 2) + alpha * Eb
        F[:, V.slices['t']] = -np.eye(big)
        g1 = BlockGroup(np.zeros((J, big, big)), F, 'nodes')
        g2 = BlockGroup(np.zeros((1, n, n)), V.coef('p', -E)[None], 'P >= 0')
        Eq = np.zeros((1, V.n))
        Eq[0, V.slices['p']] = np.einsum('vaa->v', E)
        c = np.zeros(V.n)
        c[V.slices['t']] = 1.0
        return SDP(c, (g1, g2), Eq, np.array([float(n)]))

    total = 0.0
    solves = 0
    order_ = order if method == 'pc' else None
    base = dict(method=method, order=order_, samples=samples if method == 'mc' else None,
                seed=seed if method == 'mc' else None, formulation=posed.formulation,
                n_variables=V.n)
    zeta = n * (n + 1) // 2
    eps = scenario_epsilon(zeta, samples, scenario_beta) if method == 'mc' else None

    def feasible(alpha: float) -> tuple[bool, SolveOutcome, SDP]:
        nonlocal total, solves
        sdp = build(alpha)
        out = solve_sdp(sdp, 'clarabel' if solver in ('auto', 'clarabel') else 'cvxopt')
        if not out.ok and solver == 'auto':
            out = solve_sdp(sdp, 'cvxopt')
        total += out.solve_time_s
        solves += 1
        return bool(out.ok and out.x is not None and out.x[V.slices['t']][0] < -1e-9), out, sdp

    hi = -2.0 * eig_max
    ok0, out0, sdp0 = feasible(0.0) if hi > 0 else (False, None, build(0.0))
    blocks = _blocks_info(sdp0, posed, model, reduction)
    blocks.update(pose_info)
    if not ok0:
        where = 'at a block' if posed.points is not None else 'for the Galerkin system'
        reason = (f'infeasible: A + BK is not Hurwitz {where} (max Re λ = {eig_max:.4g})'
                  if hi <= 0 else 'infeasible: no common P certifies EMS stability')
        return SynthesisResult(K=K, P=None, Y=None, W=None, trace_y=None, p_norm=None,
                               alpha=None, status='infeasible', reason='; '.join(notes + [reason]),
                               solver='clarabel', solve_time_s=total, blocks=blocks,
                               verification=verify_gain(model, K), scenario_epsilon=eps, **base)
    lo, best = 0.0, out0
    while hi - lo > _BISECTION_RTOL * hi:
        mid = 0.5 * (lo + hi)
        ok, out, _ = feasible(mid)
        if ok:
            lo, best = mid, out
        else:
            hi = mid
    Pz = sym_from_coords(best.x[V.slices['p']], n)  # type: ignore[index]
    P = Li.T @ Pz @ Li
    P = 0.5 * (P + P.T)
    verification = verify_gain(model, K)
    verification['lmi_residual'] = build(lo).max_eig(best.x)  # type: ignore[arg-type]
    verification['bisection_solves'] = solves
    verification['alpha_upper_bound'] = hi
    if notes:
        verification['warnings'] = notes
    region, mass = _region(model, posed, method, pose_info)
    return SynthesisResult(
        K=K, P=P, Y=None, W=None, trace_y=None, p_norm=float(np.linalg.norm(P, 2)), alpha=lo,
        status='optimal', reason='; '.join(notes), solver=best.solver, solve_time_s=total,
        blocks=blocks, verification=verification, certified_region=region,
        certified_mass=mass, scenario_epsilon=eps, **base)
