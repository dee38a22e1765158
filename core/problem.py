"""Posing a design: where the LMI is imposed, and in which form.

A design imposes one LMI in a common (Y, W) either at a set of points (Gauss
nodes, samples, box vertices: the *split* form, one small block per point) or on
the Galerkin-projected system as one block (the *coupled* form, or the paper's
*dense* form as written). :func:`pose` makes that choice and builds the points or
the Galerkin model; for block-wise forms it keeps only the points that matter
(the hull vertices, :mod:`pc_robust_ros.core.region`).

Why the split is exact: for affine dependence and an orthonormal basis the
Galerkin matrices T_k = E[Φ Φᵀ Δ_k] commute (for one parameter T is the Jacobi
matrix of the density), so the congruence with their common eigenvectors turns
Ā into blkdiag(A(λ_j)) and leaves I ⊗ Y, I ⊗ W, Q̄ and R̄ unchanged: the order-N
LMI *is* the LMI at the N + 1 Gauss nodes λ_j. Total-degree bases in several
parameters and non-affine dependence break the commutation; they need the
coupled form.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .checks import check_sample_time
from .errors import DesignError, SynthesisError
from .galerkin import GalerkinModel, galerkin
from .model import UncertainModel
from .names import Formulation, Method, Truncation
from .pc import basis_size, gauss_rule, generate_expansion
from .region import PointSet, certified_region, reduce_points
from .sdp import LMI_BYTES, SDP
from .solvers import STRUCTURED_MIN_VARIABLES

__all__ = ['Problem', 'pose', 'sample_parameters', 'blocks_info', 'structured_bytes',
           'with_sample_time', 'region_of']

FloatArray = NDArray[np.float64]

#: Points per parameter of the worst-case grid for non-affine dependence, by d.
_GRID = {1: 401, 2: 41, 3: 15, 4: 9}
_GRID_DEFAULT = 5
#: Most points of that grid (fewer per parameter beyond; 2 at least).
GRID_POINTS_MAX = 20_000
#: Most parameters whose support box's 2^d vertices a worst-case design imposes.
MAX_BOX_DIM = 16


@dataclass(frozen=True)
class Problem:
    """Where and in which form a design's LMI is imposed.

    Attributes
    ----------
    method, formulation
        The design method and the LMI form chosen.
    points
        The points of a block-wise form (after any hull reduction); None for the
        coupled and dense forms.
    all_points
        The points before the reduction (the same object without one).
    gal
        The Galerkin model (PC designs), else None.
    info
        What was chosen and why (basis size, commutator, grid), for the result.
    notes
        Warnings for the user (unbounded densities, grids that are not proofs).
    reduction
        The hull reduction's figures, when one was made.
    """

    method: Method
    formulation: Formulation
    points: PointSet | None
    all_points: PointSet | None
    gal: GalerkinModel | None
    info: dict[str, Any] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    reduction: dict[str, Any] | None = None

    @property
    def block_count(self) -> int:
        """Return the point (or Galerkin) blocks as the paper counts them, before reduction."""
        if self.all_points is not None:
            return self.all_points.count
        return self.gal.terms if self.gal is not None else 0


def sample_parameters(model: UncertainModel, samples: int, seed: int) -> FloatArray:
    """Draw ``samples`` values of Δ with ``default_rng(seed)``, one parameter after the other."""
    if samples < 1:
        raise DesignError(f'samples must be >= 1, got {samples}')
    rng = np.random.default_rng(seed)
    return np.column_stack([p.density.sample(rng, samples) for p in model.parameters])


@dataclass(frozen=True)
class _Posed:
    formulation: Formulation
    points: PointSet | None
    gal: GalerkinModel | None
    info: dict[str, Any]
    notes: list[str]


def _pose_pc(model: UncertainModel, order: int, truncation: Truncation, samples: int,
             seed: int, formulation: Formulation, theorem: int) -> _Posed:
    terms = basis_size(model.d, order, truncation)
    need = 8 * terms * terms * max(len(model.structure.terms), 1)
    if need > LMI_BYTES:
        raise SynthesisError(
            f'a {truncation} basis of order {order} in {model.d} parameters has {terms} terms; '
            f'its Galerkin matrices would need about {need / 2**30:.1f} GiB, beyond the '
            f'{LMI_BYTES / 2**30:.0f} GiB budget: lower the order'
            + (' or use total degree' if truncation is Truncation.TENSOR else ''))
    gal = galerkin(model, generate_expansion(order, model.densities, truncation))
    commuting = gal.joint_eigenvalues is not None
    info: dict[str, Any] = {'basis_terms': gal.terms, 'galerkin_commutator': gal.commutator}
    if formulation is Formulation.AUTO:
        formulation = Formulation.SPLIT if commuting else Formulation.COUPLED
        why = (f'the Galerkin matrices commute (|[T_i, T_j]| = {gal.commutator:.1e}): '
               f'exact split into {gal.terms} node blocks' if commuting else
               f'the Galerkin matrices do not commute (|[T_i, T_j]| = '
               f'{gal.commutator:.2g}): coupled LMI')
        if not commuting and model.affine and truncation is Truncation.TOTAL:
            # docs/numerics.md §11: the tensor basis of the same order splits, is faster
            # than a coupled block, and gives a more conservative design.
            why += ("; truncation 'tensor' would split it at the tensor Gauss nodes "
                    '(faster, more conservative)')
        info['choice'] = f'auto: {why}'
    elif formulation is Formulation.SPLIT and not commuting:
        raise DesignError(f"formulation 'split' is exact only when the Galerkin matrices "
                         f'commute; here |[T_i, T_j]| = {gal.commutator:.2g}. Use auto or '
                         'coupled')
    if formulation is Formulation.DENSE and theorem != 3:
        raise DesignError("formulation 'dense' is the paper's Theorem 3 LMI; use theorem 3")
    notes = []
    for p in model.parameters:
        if not p.density.bounded and order > 0:
            nodes = gauss_rule(p.density, order + 1)[0]
            notes.append(
                f'warning: {p.name} ~ {p.density.spec()} has unbounded support; at order '
                f'{order} its Gauss nodes reach [{nodes.min():.3g}, {nodes.max():.3g}] and '
                'spread further with every order, so the design grows more conservative '
                'instead of converging; consider truncated_normal or beta')
    points = None
    if formulation is Formulation.SPLIT:
        delta = gal.block_nodes()
        points = PointSet(gal.joint_eigenvalues, delta,  # type: ignore[arg-type]
                          'gauss_nodes' if delta is not None else 'eigenvalues')
    return _Posed(formulation, points, gal, info, notes)


def _split_only(formulation: Formulation) -> None:
    if formulation not in (Formulation.AUTO, Formulation.SPLIT):
        raise DesignError(f'formulation {formulation.value!r} applies to method pc only')


def _pose_mc(model: UncertainModel, order: int, truncation: Truncation, samples: int,
             seed: int, formulation: Formulation, theorem: int) -> _Posed:
    _split_only(formulation)
    delta = sample_parameters(model, samples, seed)
    g = model.structure.coefficients(delta, model.names)
    return _Posed(Formulation.SPLIT, PointSet(g, delta, 'samples'), None, {}, [])


def _pose_worst_case(model: UncertainModel, order: int, truncation: Truncation, samples: int,
                     seed: int, formulation: Formulation, theorem: int) -> _Posed:
    _split_only(formulation)
    for p in model.parameters:
        if not p.density.bounded:
            raise SynthesisError(
                f'worst_case needs bounded support, but parameter {p.name!r} ~ '
                f'{p.density.spec()} is unbounded; use truncated_normal or beta')
    support = [p.density.support for p in model.parameters]
    notes = []
    if model.affine:
        # Affine in Δ with one common (Y, W): the LMI at the box's vertices holds on
        # the whole box (convexity).
        if model.d > MAX_BOX_DIM:
            raise SynthesisError(
                f'worst_case imposes the LMI at the 2^{model.d} vertices of the support box; '
                f'more than 2^{MAX_BOX_DIM} are beyond the memory budget')
        delta = np.array(list(itertools.product(*support)), dtype=float)
        kind, grid = 'vertices', False
    else:
        per = _GRID.get(model.d, _GRID_DEFAULT)
        per = max(2, min(per, int(round(GRID_POINTS_MAX ** (1.0 / model.d)))))
        delta = np.array(list(itertools.product(*[np.linspace(lo, hi, per)
                                                  for lo, hi in support])))
        kind, grid = 'grid', True
        notes.append('worst case on a grid of the support box: the dependence is not '
                     'affine, so the design is checked on the grid, not proven for the box')
    g = model.structure.coefficients(delta, model.names)
    return _Posed(Formulation.SPLIT, PointSet(g, delta, kind), None, {'grid': grid}, notes)


_POSERS: dict[Method, Callable[..., _Posed]] = {
    Method.PC: _pose_pc, Method.MC: _pose_mc, Method.WORST_CASE: _pose_worst_case}


def pose(model: UncertainModel, method: Method, *, order: int = 5,
         truncation: Truncation = Truncation.TOTAL, samples: int = 200, seed: int = 0,
         formulation: Formulation = Formulation.AUTO, theorem: int = 3,
         reduce: bool = True) -> Problem:
    """Choose the formulation, build the points or the Galerkin model, reduce the points.

    Parameters
    ----------
    model
        The uncertain model.
    method, order, truncation, samples, seed, formulation, theorem
        As for :func:`~pc_robust_ros.core.synthesis.synthesize`.
    reduce
        Keep only the hull vertices of the points (exact for block-wise LMIs).

    Returns
    -------
    Problem

    Raises
    ------
    DesignError
        When the formulation does not apply, naming it.
    SynthesisError
        When the design cannot be posed (worst case on unbounded support).
    """
    posed = _POSERS[method](model, order, truncation, samples, seed, formulation, theorem)
    points, reduction = posed.points, None
    if reduce and points is not None and points.kind == 'vertices':
        # The corners of a box are the vertices of its hull: nothing to reduce (Qhull's
        # hull of the 256 corners of an 8-cube took 5.7 s, for no block less).
        reduction = {'points': points.count, 'hull_vertices': points.count,
                     'reduction': 'the vertices of the support box are its hull vertices'}
    elif reduce and points is not None:
        points, reduction = reduce_points(points)
    _check_size(model, posed, points)
    return Problem(method, posed.formulation, points, posed.points, posed.gal, posed.info,
                   tuple(posed.notes), reduction)


def _check_size(model: UncertainModel, posed: _Posed, points: PointSet | None) -> None:
    """Raise SynthesisError when the LMI's working memory would exceed LMI_BYTES.

    A program of at least ``STRUCTURED_MIN_VARIABLES`` variables is solved on its
    factors (:mod:`~pc_robust_ros.core.conelp`): its memory is the scaling and slack
    matrices of the blocks, the blocks' factors and the Schur complement's operands
    (:func:`structured_bytes`). A smaller one is solved on its dense coefficients: those,
    their conic data and one working copy.
    """
    n, m = model.n, model.m
    nvar = n * (n + 1) + m * n + n * (n + 1) // 2  # Y, Z, W and X (objective trace_p)
    dense = posed.formulation is Formulation.DENSE
    halves = 2 if model.discrete else 1
    if posed.gal is not None and posed.formulation is not Formulation.SPLIT:
        N = posed.gal.terms
        k = halves * N * (n if not dense else 2 * n + m)
        blocks, what = 1, f'one block of {k} ({N} terms)'
    elif points is not None:
        N, k = 1, halves * n
        blocks, what = points.count, f'{points.count} blocks of {k}'
    else:
        return
    program_vars = n * (n + 1) + m * n
    if program_vars >= STRUCTURED_MIN_VARIABLES:
        need = structured_bytes(blocks, k, halves * N, n, 2 * n + m if not dense else n + m,
                                nvar)
    else:
        # The blocks' coefficients, their conic data and one working copy.
        need = 3 * 8 * nvar * blocks * k * k
    if need > LMI_BYTES:
        raise SynthesisError(
            f'the LMI ({what}, {nvar} variables) would need about {need / 2**30:.1f} GiB, '
            f'beyond the {LMI_BYTES / 2**30:.0f} GiB budget: lower the order or the samples')


def structured_bytes(blocks: int, size: int, kron: int, cols: int, rows: int, nvar: int
                     ) -> int:
    """Return the bytes a factored Schur-complement solve of J blocks needs, about.

    ``size`` K of each block, ``kron`` N Kronecker blocks of ``cols`` c columns, ``rows``
    g the stacked rows of the variables (2n + m for Y, W and Z): cvxopt's slack, dual
    and scaling matrices with their working copies (12 K² a block), the factors and
    their scaled copies (3 K N g), the products over the N² index pairs (4 N² c g) and
    the Schur blocks before and after folding (5 (g c)² and 3 nvar²).
    """
    per_block = 12 * size * size + 3 * size * kron * rows + 4 * kron * kron * cols * rows
    return 8 * (blocks * per_block + 5 * (rows * cols) ** 2 + 3 * nvar * nvar)


def blocks_info(sdp: SDP, problem: Problem, model: UncertainModel) -> dict[str, Any]:
    """Describe the LMI: its point (or Galerkin) blocks, the shared blocks, the paper's size."""
    first, rest = sdp.groups[0], sdp.groups[1:]
    n, m = model.n, model.m
    info: dict[str, Any] = {
        'count': first.count,
        'sizes': [first.size] * first.count,
        'shared': {g.label: g.size for g in rest},
        # The LMI as the paper writes it has (N + 1)(2n + m) rows for PC and S(2n + m) for MC.
        'lmi_size': int(problem.block_count) * (2 * n + m),
    }
    if problem.reduction is not None:
        info.update(problem.reduction)
        info['reduced'] = True
    elif problem.points is not None:
        info.update({'points': problem.points.count, 'hull_vertices': None, 'reduced': False,
                     'reduction': 'not requested'})
    else:
        info.update({'points': None, 'hull_vertices': None, 'reduced': False,
                     'reduction': f'not applicable: the {problem.formulation} formulation has '
                                  'no point blocks to reduce'})
    info.update(problem.info)
    return info


def with_sample_time(model: UncertainModel, sample_time: Any) -> UncertainModel:
    """Return the model a design at ``sample_time`` works on (0: the model as it is).

    Raises
    ------
    DesignError
        For a sample time that is not a number >= 0 (:func:`~pc_robust_ros.core.checks.\
check_sample_time`).
    ModelError
        For a discrete model of another period (naming both).
    """
    sample_time = check_sample_time(sample_time, positive=False)
    return model.held(sample_time) if sample_time > 0 else model


def region_of(model: UncertainModel, problem: Problem) -> tuple[dict[str, Any], float | None]:
    """Return the set of Δ a design's certificate covers, and its probability."""
    if problem.all_points is None:
        gal = problem.gal
        if problem.formulation is Formulation.DENSE and gal is not None and \
                gal.joint_eigenvalues is not None:
            pts = PointSet(gal.joint_eigenvalues, gal.block_nodes(), 'gauss_nodes')
            return certified_region(model, pts)
        why = ('the Galerkin matrices do not commute, so the LMI holds for the projected '
               'system, at no set of Δ that a hull argument can name'
               if problem.formulation is Formulation.COUPLED else
               'the dense LMI certifies the Galerkin-projected system')
        return certified_region(model, None, reason=why)
    return certified_region(model, problem.all_points, box=problem.method is Method.WORST_CASE,
                            grid=bool(problem.info.get('grid')))
