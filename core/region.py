"""Where a certificate holds: point sets, exact hull reduction, certified mass.

For block-wise LMIs (PC split, Monte Carlo, worst case) every block is an LMI
in the coefficients ``g = (g_1(Δ), ..., g_r(Δ))`` of the model, affine in ``g``
for one common (Y, W). A constraint that holds at a set of points therefore
holds on their convex hull in g-space (docs/numerics.md §6-7): interior points add
nothing, and only the hull vertices need to be imposed. What the design
certifies is the set of Δ whose coefficients fall in that hull; its
probability under the model's density is the *certified mass*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .model import UncertainModel

if TYPE_CHECKING:
    from scipy.spatial import ConvexHull

__all__ = ['PointSet', 'hull_vertices', 'reduce_points', 'certified_region',
           'MASS_SAMPLES', 'MASS_SEED']

FloatArray = NDArray[np.float64]

#: Sample size and seed of the certified-mass estimate when no exact formula applies.
MASS_SAMPLES = 200_000
MASS_SEED = 0x5EED
_MAX_HULL_DIM = 8
#: Entries of the (test points x facets) products of a hull test held at once.
HULL_TEST_ENTRIES = 1 << 22
#: Most points whose hull is computed, by dimension. Qhull's facets grow fast with
#: it: 2000 points gave 9356 facets in 5-D, 63023 in 6-D, 401506 in 7-D (6.7 s) and
#: 2731496 in 8-D (101 s, 1.7 GB); 500 points 106702 in 7-D, 617426 in 8-D
#: (docs/numerics.md §8).
HULL_POINTS = {5: 50_000, 6: 5_000, 7: 1_000, 8: 300}
#: Test points x facets of the certified-mass hull test at most (fewer samples beyond).
MASS_WORK = 4e9


@dataclass(frozen=True)
class PointSet:
    """The points at which a block-wise LMI is imposed.

    Attributes
    ----------
    g
        Coefficients of every block, shape ``(J, r)``.
    delta
        The same points in Δ, shape ``(J, d)``, when they are points of Δ
        (samples, vertices, grid, Gauss nodes of an affine model); else None.
    kind
        ``gauss_nodes``, ``eigenvalues``, ``samples``, ``vertices`` or ``grid``.
    """

    g: FloatArray
    delta: FloatArray | None
    kind: str

    @property
    def count(self) -> int:
        """Return the number of points."""
        return int(self.g.shape[0])

    def take(self, idx: NDArray[np.intp]) -> PointSet:
        """Return the subset of points ``idx``."""
        return PointSet(self.g[idx], None if self.delta is None else self.delta[idx], self.kind)


def _affine_frame(g: FloatArray) -> tuple[FloatArray, FloatArray, int]:
    """Return the centre, an orthonormal basis (rows) and the rank of the points' affine hull."""
    centre = g.mean(axis=0)
    X = g - centre
    if X.size == 0:
        return centre, np.zeros((0, g.shape[1])), 0
    _, s, Vt = np.linalg.svd(X, full_matrices=False)
    scale = max(float(np.abs(g).max()), 1.0)
    rank = int(np.sum(s > 1e-11 * scale * math.sqrt(g.shape[0])))
    return centre, Vt[:rank], rank


def hull_vertices(g: FloatArray) -> tuple[NDArray[np.intp], str]:
    """Return the indices of the points that are vertices of their convex hull.

    Parameters
    ----------
    g
        Points, shape ``(J, r)``.

    Returns
    -------
    indices, note
        Sorted vertex indices, and how they were found (or why all were kept).
    """
    J = g.shape[0]
    if J <= 1:
        return np.arange(J), 'one point'
    centre, basis, rank = _affine_frame(g)
    if rank == 0:
        return np.array([0]), 'all points coincide'
    z = (g - centre) @ basis.T
    if rank == 1:
        return np.unique([int(np.argmin(z[:, 0])), int(np.argmax(z[:, 0]))]), \
            'end points on a line'
    if rank > _MAX_HULL_DIM:
        return np.arange(J), f'hull in {rank} dimensions not computed; all points kept'
    if not hull_within_budget(rank, J):
        return np.arange(J), (f'hull of {J} points in {rank} dimensions not computed: its '
                              'facets would exceed the memory and time budget; all points kept')
    if J <= rank + 1:
        return np.arange(J), 'points form a simplex'
    # scipy.spatial and scipy.optimize import where they are used: together they take
    # 0.25 s, at the start of every node, worker and command that never needs them.
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(z)
    except QhullError as exc:
        return np.arange(J), f'qhull failed ({str(exc).splitlines()[0]}); all points kept'
    note = 'convex hull vertices'
    if rank < g.shape[1]:
        note += f' (points span {rank} of {g.shape[1]} dimensions)'
    return _drop_flat_vertices(z, np.sort(hull.vertices), hull), note


def hull_within_budget(rank: int, points: int) -> bool:
    """Return True when the hull of ``points`` points of this rank fits the budget."""
    return rank <= 4 or points <= HULL_POINTS.get(rank, 0)


def _drop_flat_vertices(z: FloatArray, idx: NDArray[np.intp],
                        hull: ConvexHull | None = None) -> NDArray[np.intp]:
    """Drop "vertices" that lie on the hull of the others within rounding.

    Qhull keeps a point that sits on an edge of a grid up to rounding error (the
    joint eigenvalues of the Galerkin matrices are exact only to ~1e-16); such a
    point adds a redundant block. Keeping it would still be exact, just slower.

    A vertex is dropped when its l1 distance to the hull of the vertices still
    kept is within rounding: one small linear program per vertex (HiGHS, at a
    feasibility tolerance of 1e-10: its default 1e-7 dropped 2 vertices of the
    zero-order-hold grid that lie 4e-10 off the others' hull), not one hull per
    vertex (which took 256 s for the 256 corners of an 8-cube).

    With the ``hull`` given, a vertex is kept without a program when a direction
    (the mean normal of its facets) shows it beyond every other point by more than
    the tolerance, and a program takes only the vertex's neighbours (those sharing a
    facet with it, a dropped vertex handing its own on): a point within rounding of
    the others' hull lies near a facet of theirs, all of whose vertices are its
    neighbours. Dropping a vertex only moves the others further out, so neither
    shortcut changes what is kept. The 401 points of the F-16's zero-order-hold grid:
    1.0-1.4 s before, 0.2 s with them (``docs/numerics.md`` §11).
    """
    tol = 1e-10 * max(float(np.abs(z).max()), 1.0)
    keep = list(idx)
    r = z.shape[1]
    near: dict[int, set[int]] | None = None
    clear: set[int] = set()
    if hull is not None:
        near = {int(v): set() for v in idx}
        normal = np.zeros((z.shape[0], r))
        for f, eq in zip(hull.simplices, hull.equations, strict=True):
            normal[f] += eq[:r]
            for v in f:
                near[int(v)].update(int(u) for u in f if u != v)
        d = normal[idx] / np.maximum(np.linalg.norm(normal[idx], axis=1), 1e-300)[:, None]
        reach = d @ z.T                                                # (vertices, points)
        own = reach[np.arange(idx.size), idx]
        reach[np.arange(idx.size), idx] = -np.inf
        clear = {int(v) for v, m in zip(idx, own - reach.max(axis=1), strict=True)
                 if m > 10 * tol}
    for v in list(keep):
        if len(keep) <= r + 1:
            break
        if v in clear:
            continue
        rest = [i for i in keep if i != v] if near is None else sorted(near[v] & set(keep))
        if rest and _distance_to_hull(z[rest], z[v]) <= tol:
            keep.remove(v)
            if near is not None:
                for u in near[v]:
                    near[u] |= near[v] - {u}
    return np.array(sorted(keep), dtype=np.intp)


def _distance_to_hull(pts: FloatArray, x: FloatArray) -> float:
    """Return the l1 distance from ``x`` to the convex hull of the rows of ``pts``."""
    k, r = pts.shape
    # variables: weights lam (k), slacks s+ (r), s- (r); pts^T lam + s+ - s- = x, sum lam = 1
    a_eq = np.zeros((r + 1, k + 2 * r))
    a_eq[:r, :k] = pts.T
    a_eq[:r, k:k + r] = np.eye(r)
    a_eq[:r, k + r:] = -np.eye(r)
    a_eq[r, :k] = 1.0
    cost = np.concatenate([np.zeros(k), np.ones(2 * r)])
    from scipy.optimize import linprog

    # HiGHS's default feasibility tolerance (1e-7) is far above the 1e-10 that decides.
    res = linprog(cost, A_eq=a_eq, b_eq=np.append(x, 1.0), bounds=(0, None), method='highs',
                  options={'primal_feasibility_tolerance': 1e-10,
                           'dual_feasibility_tolerance': 1e-10})
    return float(res.fun) if res.status == 0 else math.inf


def reduce_points(points: PointSet) -> tuple[PointSet, dict[str, Any]]:
    """Keep only the hull vertices of a point set (exact for block-wise LMIs)."""
    idx, note = hull_vertices(points.g)
    return points.take(idx), {'points': points.count, 'hull_vertices': int(idx.size),
                              'reduction': note}


@dataclass(frozen=True)
class _Hull:
    """The points' affine frame and, in 2 or more dimensions, their convex hull there."""

    centre: FloatArray
    basis: FloatArray
    rank: int
    hull: ConvexHull | None
    zp: FloatArray

    @classmethod
    def of(cls, g_pts: FloatArray) -> _Hull:
        from scipy.spatial import ConvexHull

        centre, basis, rank = _affine_frame(g_pts)
        zp = (g_pts - centre) @ basis.T
        return cls(centre, basis, rank, ConvexHull(zp) if rank >= 2 else None, zp)

    @property
    def facets(self) -> int:
        return 2 if self.hull is None else int(self.hull.equations.shape[0])


def _inside_hull(g_test: FloatArray, g_pts: FloatArray, frame: _Hull | None = None
                 ) -> NDArray[np.bool_]:
    """Return which test points lie in the convex hull of ``g_pts`` (both in g-space)."""
    h = frame if frame is not None else _Hull.of(g_pts)
    scale = max(float(np.abs(g_pts).max()), 1.0)
    tol = 1e-9 * scale
    resid = (g_test - h.centre) - ((g_test - h.centre) @ h.basis.T) @ h.basis
    on_span = np.linalg.norm(resid, axis=1) <= tol
    if h.rank == 0:
        return on_span
    zt = (g_test - h.centre) @ h.basis.T
    if h.hull is None:
        return on_span & (zt[:, 0] >= h.zp[:, 0].min() - tol) & \
            (zt[:, 0] <= h.zp[:, 0].max() + tol)
    normals, offsets = h.hull.equations[:, :-1], h.hull.equations[:, -1]
    # Test points in chunks: memory stays at HULL_TEST_ENTRIES whatever the number
    # of points and facets (200000 x 10624 facets would be 16 GiB at once).
    inside = np.empty(zt.shape[0], dtype=bool)
    step = max(1, HULL_TEST_ENTRIES // max(len(offsets), 1))
    for i in range(0, zt.shape[0], step):
        inside[i:i + step] = np.all(zt[i:i + step] @ normals.T + offsets <= tol, axis=1)
    return on_span & inside


def certified_region(model: UncertainModel, points: PointSet | None, *, box: bool = False,
                     grid: bool = False, reason: str = '') -> tuple[dict[str, Any], float | None]:
    """Return the set of Δ on which a block-wise certificate holds, and its probability.

    Parameters
    ----------
    model
        The model (its densities give the probability).
    points
        The points the LMI was imposed at (all of them, or their hull vertices);
        None when no hull argument applies.
    box
        The points are the vertices of the support box (worst-case design).
    grid
        The points are a grid of the box for non-affine dependence: the
        certificate holds on the hull of the grid in g-space only.
    reason
        For ``points=None``: why no region can be named.

    Returns
    -------
    region, mass
        ``region`` describes the set and how ``mass`` was computed; ``mass`` is None
        when it cannot be computed within the budget (the region says why).
    """
    if points is None:
        return ({'kind': 'nodes', 'description': reason or 'the certificate holds for the '
                 'Galerkin-projected system only; no set of Δ is certified',
                 'mass_method': 'exact'}, 0.0)
    s = model.structure
    names = model.names
    if box and model.affine:
        bounds = [list(p.density.support) for p in model.parameters]
        return ({'kind': 'box', 'description': 'the whole support box (its vertices imposed; '
                 'the LMI is affine in Δ)', 'bounds': bounds, 'mass_method': 'exact'}, 1.0)
    if not s.terms:
        return ({'kind': 'support', 'description': 'the whole support (A and B do not depend '
                 'on Δ)', 'mass_method': 'exact'}, 1.0)
    used = sorted({t.exponents.index(1) for t in s.terms}) if s.affine else []  # type: ignore
    if s.affine and points.delta is not None:
        # In Δ-coordinates the hull is that of the points; a box when the hull
        # vertices are the corners of the points' bounding box.
        lo = points.delta.min(axis=0)
        hi = points.delta.max(axis=0)
        vidx, _ = hull_vertices(points.delta[:, used])
        corners = {tuple(np.round(v, 12)) for v in points.delta[vidx][:, used]}
        box_corners = {tuple(np.round(np.where(np.array(bits), hi[used], lo[used]), 12))
                       for bits in np.ndindex(*(2,) * len(used))}
        if corners == box_corners:
            mass = 1.0
            bounds = []
            for k, p in enumerate(model.parameters):
                if k in used:
                    mass *= float(p.density.cdf(hi[k]) - p.density.cdf(lo[k]))
                    bounds.append([float(lo[k]), float(hi[k])])
                else:
                    bounds.append(list(p.density.support))
            kind = 'interval' if model.d == 1 else 'box'
            return ({'kind': kind, 'description': f'the {kind} spanned by the {points.count} '
                     f'{points.kind.replace("_", " ")}', 'bounds': bounds,
                     'mass_method': 'exact'}, mass)
    desc = (f'the convex hull (in the coefficients {", ".join(t.label for t in s.terms)}) '
            f'of the {points.count} {points.kind.replace("_", " ")}')
    if grid:
        desc += '; a grid, not a proof for the rest of the box'
    _, _, rank = _affine_frame(points.g)
    if rank > _MAX_HULL_DIM or not hull_within_budget(rank, points.count):
        return ({'kind': 'hull', 'description': desc, 'mass_method': (
            f'not computed: the hull of {points.count} points in {rank} dimensions is beyond '
            'the memory and time budget')}, None)
    frame = _Hull.of(points.g)
    samples = int(min(MASS_SAMPLES, max(20_000, MASS_WORK // frame.facets)))
    rng = np.random.default_rng(MASS_SEED)
    if model.d == 1:
        # Quantile cells: the probability of each is exactly 1/M.
        M = MASS_SAMPLES
        q = (np.arange(M) + 0.5) / M
        test = model.parameters[0].density.ppf(q)[:, None]
        method = f'quadrature ({M} equal-probability cells)'
    else:
        test = np.column_stack([p.density.sample(rng, samples) for p in model.parameters])
        method = f'sample ({samples} draws, seed {MASS_SEED})'
    inside = _inside_hull(s.coefficients(test, names), points.g, frame)
    mass = float(inside.mean())
    region = {'kind': 'hull', 'description': desc, 'mass_method': method}
    if model.d > 1:
        region['mass_std_error'] = math.sqrt(max(mass * (1 - mass), 0.0) / samples)
    return region, mass
