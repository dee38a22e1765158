"""Searching the boxes of one probability for the best certificate.

Shared by the coverage design (:mod:`~pc_robust_ros.core.coverage`: the best tr Y
among boxes of mass c) and the certificate of a given gain
(:mod:`~pc_robust_ros.core.certify`: the largest box a certificate covers).

**Boxes** B = Π_i [l_i, u_i] of the parameters that A and B depend on (the others
keep their whole support); for independent parameters their mass is exact,
P(Δ ∈ B) = Π_i (F_i(u_i) - F_i(l_i)). A box is written by the tail probabilities
it leaves out at its faces, a_i = F_i(l_i) and b_i = 1 - F_i(u_i), in units of
the excluded mass 1 - c (:class:`BoxSpace`).

**Points.** A box's LMI, affine in the model's coefficients g(Δ) for one common
certificate, is imposed at points of it (:class:`~pc_robust_ros.core.names.Certificate`):

- affine dependence: the 2^d vertices; the LMI then holds on the whole box
  (docs/numerics.md §6): exact;
- polynomial dependence: points in g-space whose hull contains g(B) (:func:`cover`):
  a proof;
- otherwise (non-polynomial entries, every zero-order hold): a grid of B, and the
  caller measures what the certificate covers on a seeded sample.

**Gradients.** Each box's program is min c^T x, whose value J = -c^T x* is to be
maximised. By the envelope theorem dJ/dθ = -Σ_j tr(Z_j ∂F_j/∂θ) with Z_j the dual
multipliers of the point blocks at the optimum; a block is affine in its point
g_j, so ∂F_j/∂g_k is the difference of two block evaluations, exact. With the
chain rule through the points' dependence on the faces and dl/da = 1/f(l), each
face's *cost*, dJ/d(tail mass), follows from one solve. When a backend returns no
duals, the faces' derivatives are taken by solves (forward differences).

**Search.** J falls as the box grows, so the best box of mass >= c has mass c;
its shape is what is searched:

- one parameter: one degree of freedom, the split s of the excluded mass between
  the tails. A safeguarded line search on dJ/ds (secant steps while J rises,
  cubic Hermite steps inside a bracket) from a starting split ends in 3-5 solves
  on the F-16;
- several parameters: SLSQP on the 2d tails under the mass constraint, from the
  central box (equal tails, mass c^(1/d) each).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import SynthesisError
from .model import UncertainModel
from .names import Certificate
from .region import PointSet
from .sdp import BlockGroup

__all__ = ['BoxSpace', 'BoxSolve', 'BoxSolver', 'BoxEval', 'BoxSearch', 'search_boxes',
           'used_parameters', 'certificate_kind', 'box_mass', 'cover', 'bounds_list',
           'TAIL_FLOOR', 'MAX_EVALUATIONS', 'GRID', 'GRID_HULL', 'MAX_BLOCKS']

FloatArray = NDArray[np.float64]

#: Least share of the excluded mass left at a face on an unbounded side (the face
#: cannot go to infinity: the LMI at Δ = ±∞ has no solution).
TAIL_FLOOR = 1e-6
#: Solves of the box search at most.
MAX_EVALUATIONS = 40
#: The line search stops when less than this relative gain is left: ten times tighter
#: than the 1e-6 to which tr Y* is tested (docs/numerics.md §3).
LINE_RTOL = 1e-7
#: The line search stops when its bracket is narrower than this (share of the excluded mass).
LINE_XTOL = 1e-6
#: Points per parameter of the grid of a box for non-polynomial dependence (by d). A held
#: F-16 gave the same tr Y* to 1e-9 with 2, 3, 5 and 9 points (its g(Δ) is nearly
#: straight); with 3, Clarabel solved it, with 5 and 9 it needed cvxopt (0.5 s, 0.75 s).
GRID = {1: 3, 2: 3}
#: Points per parameter of the grid of a polynomial model's cover (by d), at most.
GRID_HULL = {1: 9, 2: 5, 3: 3}
#: Most point blocks of a box's LMI: more go to the solvers' active-subset rounds, whose
#: outcome carries no duals (core/solvers.py).
MAX_BLOCKS = 128
def used_parameters(model: UncertainModel) -> tuple[int, ...]:
    """Return the indices of the parameters that A(Δ) or B(Δ) depend on.

    A held (zero-order-hold) model depends on the parameters of its continuous model.
    """
    s = model.continuous_model().structure
    used: set[int] = set()
    for t in s.terms:
        if t.exponents is not None:
            used |= {k for k, e in enumerate(t.exponents) if e}
        elif t.expr is not None:
            used |= {k for k, name in enumerate(model.names) if name in t.expr.names()}
    return tuple(sorted(used))


def _curved_terms(model: UncertainModel) -> list[int]:
    """Return the terms of a polynomial model that are not multilinear (some power >= 2)."""
    return [k for k, t in enumerate(model.structure.terms)
            if t.exponents is not None and max(t.exponents) >= 2]


def _hull_grid(model: UncertainModel, used: tuple[int, ...]) -> int | None:
    """Return the points per parameter of a polynomial model's cover, or None if too many."""
    d, r = len(used), len(_curved_terms(model))
    for per in range(GRID_HULL.get(d, 2), 1, -1):
        if (per - 1) ** d * 2 ** (d + r) <= MAX_BLOCKS:
            return per
    return None


def certificate_kind(model: UncertainModel) -> Certificate:
    """Return how a box's certificate covers it for this model (module docstring)."""
    s = model.structure
    if s.affine:
        return Certificate.VERTICES
    if s.polynomial and _hull_grid(model, used_parameters(model)) is not None:
        return Certificate.HULL
    return Certificate.SAMPLE


def box_mass(model: UncertainModel, bounds: Any) -> float:
    """Return P(Δ ∈ box) for independent parameters: Π_i (F_i(u_i) - F_i(l_i)).

    ``bounds`` is one ``[l_i, u_i]`` per parameter (infinite ends allowed).
    """
    b = np.asarray(bounds, dtype=float).reshape(model.d, 2)
    mass = 1.0
    for (lo, hi), p in zip(b, model.parameters, strict=True):
        mass *= float(p.density.cdf(hi) - p.density.cdf(lo))
    return mass


def _monomial_range(exponents: tuple[int, ...], lo: FloatArray, hi: FloatArray
                    ) -> tuple[float, float]:
    """Return the exact range of Π_i Δ_i^e_i over the box (each factor ranges independently)."""
    low, high = 1.0, 1.0
    for i, e in enumerate(exponents):
        if not e:
            continue
        a, b = lo[i] ** e, hi[i] ** e
        f_lo, f_hi = min(a, b), max(a, b)
        if e % 2 == 0 and lo[i] < 0 < hi[i]:
            f_lo = 0.0
        prods = (low * f_lo, low * f_hi, high * f_lo, high * f_hi)
        low, high = min(prods), max(prods)
    return low, high


def cover(model: UncertainModel, used: tuple[int, ...], lo: FloatArray, hi: FloatArray
           ) -> FloatArray:
    """Return points in g-space whose convex hull contains g(Δ) for every Δ of the box.

    The box is cut into cells by a grid. On a cell, the multilinear interpolant of
    g_k between the cell's corners is a convex combination of their values, and g_k
    differs from it by at most Σ_i h_i²/8 max|∂²g_k/∂Δ_i²| (the tensor-product
    interpolation bound), exact for monomials from their ranges over the cell. So
    g(cell) lies in the hull of the corners' values widened by that bound, ± in each
    curved term: a proof, as tight as the grid is fine.
    """
    terms = model.structure.terms
    curved = _curved_terms(model)
    per = _hull_grid(model, used)
    assert per is not None
    axes = [np.linspace(lo[i], hi[i], per) for i in used]
    signs = np.array(list(itertools.product((-1.0, 1.0), repeat=len(curved))))
    bits = np.array(list(itertools.product((0, 1), repeat=len(used))))
    out = []
    for cell in itertools.product(range(per - 1), repeat=len(used)):
        clo, chi = model.mean_point(), model.mean_point()
        for k, i in enumerate(used):
            clo[i], chi[i] = axes[k][cell[k]], axes[k][cell[k] + 1]
        corners = np.where(bits.astype(bool), chi[list(used)], clo[list(used)])
        delta = np.tile(model.mean_point(), (len(bits), 1))
        delta[:, used] = corners
        g = model.structure.coefficients(delta, model.names)
        widen = np.zeros(len(terms))
        for k in curved:
            e = terms[k].exponents
            assert e is not None
            for i in used:
                if e[i] >= 2:
                    e2 = tuple(v - 2 if j == i else v for j, v in enumerate(e))
                    f_lo, f_hi = _monomial_range(e2, clo, chi)
                    widen[k] += (chi[i] - clo[i]) ** 2 / 8 * e[i] * (e[i] - 1) * \
                        max(abs(f_lo), abs(f_hi))
        pts = np.repeat(g, len(signs), axis=0)
        pts[:, curved] += np.tile(signs, (len(g), 1)) * widen[curved]
        out.append(pts)
    return np.vstack(out)


@dataclass(frozen=True)
class BoxSpace:
    """Boxes of one mass, written as the tail probabilities they leave out.

    The variables x hold, for each used parameter, the lower and the upper tail in
    units of the excluded mass 1 - c: a_i = (1 - c) x_2i, b_i = (1 - c) x_2i+1.
    """

    model: UncertainModel
    used: tuple[int, ...]
    excluded: float
    kind: Certificate

    @property
    def dims(self) -> int:
        """Return the number of tail variables: two per used parameter."""
        return 2 * len(self.used)

    def faces(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Return the box's lower and upper ends for every parameter."""
        lo = np.array([p.density.support[0] for p in self.model.parameters], dtype=float)
        hi = np.array([p.density.support[1] for p in self.model.parameters], dtype=float)
        for k, i in enumerate(self.used):
            dens = self.model.parameters[i].density
            a, b = self.excluded * x[2 * k], self.excluded * x[2 * k + 1]
            if a > 0:
                lo[i] = float(dens.ppf(a))
            if b > 0:
                hi[i] = float(dens.ppf(1.0 - b))
        return lo, hi

    def mass(self, lo: FloatArray, hi: FloatArray) -> float:
        """Return the box's probability (the unused parameters have their whole support)."""
        mass = 1.0
        for i in self.used:
            dens = self.model.parameters[i].density
            mass *= float(dens.cdf(hi[i]) - dens.cdf(lo[i]))
        return mass

    def lower_bounds(self) -> FloatArray:
        """Return the least x of each tail: 0 at an end of the support, else TAIL_FLOOR."""
        out = np.zeros(self.dims)
        for k, i in enumerate(self.used):
            lo, hi = self.model.parameters[i].density.support
            out[2 * k] = 0.0 if math.isfinite(lo) else TAIL_FLOOR
            out[2 * k + 1] = 0.0 if math.isfinite(hi) else TAIL_FLOOR
        return out

    def central(self) -> FloatArray:
        """Return the central box: equal tails, each parameter's interval of mass c^(1/d)."""
        c = 1.0 - self.excluded
        per = 1.0 - c ** (1.0 / len(self.used))
        return np.full(self.dims, 0.5 * per / self.excluded)

    def points(self, lo: FloatArray, hi: FloatArray) -> PointSet:
        """Return the points of the box at which its LMI is imposed (module docstring)."""
        model, used = self.model, self.used
        names = model.names
        if self.kind is Certificate.HULL:
            return PointSet(cover(model, used, lo, hi), None, 'cover_vertices')
        per = 2 if self.kind is Certificate.VERTICES else GRID.get(len(used), 2)
        axes = [np.linspace(lo[i], hi[i], per) for i in used]
        delta = np.tile(model.mean_point(), (per ** len(used), 1))
        delta[:, used] = np.array(list(itertools.product(*axes)), dtype=float)
        kind = 'box_vertices' if self.kind is Certificate.VERTICES else 'box_grid'
        return PointSet(model.structure.coefficients(delta, names), delta, kind)

    def face_vector(self, lo: FloatArray, hi: FloatArray) -> FloatArray:
        """Return the 2d' moving faces (l_i, u_i of each used parameter) as one vector."""
        return np.array([v for i in self.used for v in (lo[i], hi[i])])

    def with_faces(self, lo: FloatArray, hi: FloatArray, faces: FloatArray
                   ) -> tuple[FloatArray, FloatArray]:
        """Return the box with its moving faces set from a :meth:`face_vector`."""
        lo, hi = lo.copy(), hi.copy()
        for k, i in enumerate(self.used):
            lo[i], hi[i] = faces[2 * k], faces[2 * k + 1]
        return lo, hi

    def face_rates(self, lo: FloatArray, hi: FloatArray) -> FloatArray:
        """Return d(face)/dx: (1 - c)/f(l) for a lower face, -(1 - c)/f(u) for an upper one."""
        out = np.empty(self.dims)
        for k, i in enumerate(self.used):
            dens = self.model.parameters[i].density
            f = np.maximum(np.array([dens.pdf(lo[i]), dens.pdf(hi[i])], dtype=float), 1e-300)
            out[2 * k], out[2 * k + 1] = self.excluded / f[0], -self.excluded / f[1]
        return out




@dataclass(frozen=True)
class BoxSolve:
    """One box's program, solved.

    Attributes
    ----------
    value
        J = -c^T x* (to be maximised); -inf when the solve did not end optimal.
    x
        The solution, or None.
    z
        The dual multipliers of the point blocks (group 0), shape ``(J, k, k)``, or
        None when the backend gave none.
    point_block
        The point blocks at other points, in the same variables and coordinates.
    payload
        What the caller keeps of the solve (the design, its problem, ...).
    """

    value: float
    x: FloatArray | None
    z: FloatArray | None
    point_block: Callable[[PointSet], BlockGroup]
    payload: Any

    @property
    def ok(self) -> bool:
        """Return True when the solve ended optimal."""
        return math.isfinite(self.value)


#: Solves a box's program at the points that stand for it.
BoxSolver = Callable[[PointSet], BoxSolve]


@dataclass
class BoxEval:
    """One box, its program's solution and the gradient of its value."""

    x: FloatArray
    lo: FloatArray
    hi: FloatArray
    mass: float
    points: PointSet
    solve: BoxSolve
    grad: FloatArray | None = None
    face_grad: FloatArray | None = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        """Return True when the box's solve ended optimal."""
        return self.solve.ok

    @property
    def value(self) -> float:
        """Return J of the box (-inf when not solved)."""
        return self.solve.value


@dataclass
class BoxSearch:
    """One search over the boxes of a :class:`BoxSpace`: every box solved, and the best."""

    space: BoxSpace
    solver: BoxSolver
    target: float
    evaluations: list[BoxEval] = field(default_factory=list)
    finite_differences: int = 0

    def evaluate(self, x: FloatArray) -> BoxEval:
        """Return the box of tails ``x``, solved, with dJ/dx (solved once per x)."""
        x = np.asarray(x, dtype=float).copy()
        for e in self.evaluations:
            if e.x.shape == x.shape and np.array_equal(e.x, x):
                return e
        if len(self.evaluations) >= MAX_EVALUATIONS + 2 * self.space.dims:
            raise SynthesisError(f'the box search did not settle in {MAX_EVALUATIONS} solves')
        sp = self.space
        lo, hi = sp.faces(x)
        e = self._solve(x, lo, hi)
        self.evaluations.append(e)
        if e.ok:
            e.face_grad = self._face_gradient(e)
            if e.face_grad is None:
                e.face_grad = self._face_gradient_fd(e)
            e.grad = e.face_grad * sp.face_rates(lo, hi)
        return e

    def solve_box(self, lo: FloatArray, hi: FloatArray) -> BoxEval:
        """Return one box's solve, outside the search."""
        return self._solve(np.full(self.space.dims, math.nan), lo, hi)

    def _solve(self, x: FloatArray, lo: FloatArray, hi: FloatArray) -> BoxEval:
        pts = self.space.points(lo, hi)
        return BoxEval(x, lo, hi, self.space.mass(lo, hi), pts, self.solver(pts))

    def _face_gradient(self, e: BoxEval) -> FloatArray | None:
        """Return dJ/d(faces) from the duals of the point blocks (module docstring)."""
        s, pts = e.solve, e.points
        if s.z is None or s.x is None:
            return None
        base = s.point_block(pts).value(s.x)
        if s.z.shape != base.shape:
            return None
        r = pts.g.shape[1]
        dJ_dg = np.empty((pts.count, r))
        for k in range(r):
            # The block is affine in its point: ∂F_j/∂g_k = F_j(g_j + e_k) - F_j(g_j).
            Fk = s.point_block(PointSet(pts.g + np.eye(r)[k], None, pts.kind)).value(s.x)
            dJ_dg[:, k] = -np.einsum('jab,jba->j', s.z, Fk - base)
        sp = self.space
        faces = sp.face_vector(e.lo, e.hi)
        out = np.empty(faces.size)
        for p in range(faces.size):
            h = 1e-6 * max(1.0, abs(faces[p]))
            up = sp.points(*sp.with_faces(e.lo, e.hi, faces + h * np.eye(faces.size)[p])).g
            down = sp.points(*sp.with_faces(e.lo, e.hi, faces - h * np.eye(faces.size)[p])).g
            out[p] = float(np.sum(dJ_dg * (up - down))) / (2 * h)
        return out

    def _face_gradient_fd(self, e: BoxEval) -> FloatArray:
        """Return dJ/d(faces) by forward differences of solves (a backend without duals)."""
        sp = self.space
        faces = sp.face_vector(e.lo, e.hi)
        out = np.zeros(faces.size)
        for p in range(faces.size):
            h = 1e-4 * max(1.0, abs(faces[p])) * (1 if p % 2 == 0 else -1)  # shrink the box
            lo, hi = sp.with_faces(e.lo, e.hi, faces + h * np.eye(faces.size)[p])
            other = self._solve(e.x, lo, hi)
            self.finite_differences += 1
            if other.ok:
                out[p] = (other.value - e.value) / h
        return out

    def best(self) -> BoxEval | None:
        """Return the best box solved whose mass meets the target."""
        good = [e for e in self.evaluations if e.ok and e.mass >= self.target]
        return max(good, key=lambda e: e.value) if good else None


def search_boxes(search: BoxSearch, start: FloatArray | None = None) -> str:
    """Run the search (module docstring); return what it did, for the report."""
    sp = search.space
    if not sp.used or sp.excluded <= 0:
        search.evaluate(np.zeros(sp.dims))
        return 'none (one box)'
    if len(sp.used) == 1:
        _line_search(search, 0.5 if start is None else float(start[0]))
        return 'line search on the tail split'
    _slsqp(search, sp.central() if start is None else start)
    return 'SLSQP on the tails under the mass constraint'


def bounds_list(lo: FloatArray, hi: FloatArray) -> list[list[float]]:
    """Return a box as ``[[l_1, u_1], ...]``."""
    return [[float(a), float(b)] for a, b in zip(lo, hi, strict=True)]


def _cubic_step(a: tuple[float, float, float], b: tuple[float, float, float]) -> float | None:
    """Return the maximiser of the cubic Hermite interpolant of J through (s, J, J') at a, b."""
    (s0, j0, g0), (s1, j1, g1) = a, b
    if s1 == s0 or not all(math.isfinite(v) for v in (j0, g0, j1, g1)):
        return None
    # Minimise phi = -J (Nocedal and Wright, eq. 3.59).
    p0, p1, d0, d1 = -j0, -j1, -g0, -g1
    t1 = d0 + d1 - 3.0 * (p0 - p1) / (s0 - s1)
    disc = t1 * t1 - d0 * d1
    if disc < 0:
        return None
    t2 = math.copysign(math.sqrt(disc), s1 - s0)
    den = d1 - d0 + 2.0 * t2
    if den == 0:
        return None
    return s1 - (s1 - s0) * (d1 + t2 - t1) / den


def _line_search(search: BoxSearch, start: float) -> None:
    """Maximise J over the split s of the excluded mass (one parameter; module docstring)."""
    floor = search.space.lower_bounds()
    s_min, s_max = floor[0], 1.0 - floor[1]

    def at(s: float) -> tuple[float, float, float]:
        e = search.evaluate(np.array([s, 1.0 - s]))
        if not e.ok or e.grad is None:
            return s, -math.inf, 0.0
        return s, e.value, float(e.grad[0] - e.grad[1])

    here = at(min(max(start, s_min), s_max))
    if not math.isfinite(here[1]) or here[2] == 0:
        return
    up = here[2] > 0
    bound = s_max if up else s_min
    s = here[0] + (0.5 if up else -0.5) * abs(bound - here[0])
    while True:
        there = at(s)
        ascending = there[2] != 0 and (there[2] > 0) == up
        if not (there[1] >= here[1] and ascending):
            break
        if s == bound:
            return  # the optimum is at the end of the support
        # Still rising: a secant step on J' towards its root, at most twice the last step.
        last = abs(there[0] - here[0])
        g0, g1 = abs(here[2]), abs(there[2])
        ahead = last * g1 / (g0 - g1) if g1 < g0 else 2.0 * last
        ahead = min(max(ahead, 1e-3 * last), 2.0 * last, abs(bound - there[0]))
        here, s = there, there[0] + (ahead if up else -ahead)
        s = min(s, s_max) if up else max(s, s_min)
    # A bracket: J rises from `lo` towards `hi` and no longer at `hi`.
    lo, hi = here, there
    while len(search.evaluations) < MAX_EVALUATIONS:
        width = abs(hi[0] - lo[0])
        best = lo if lo[1] >= hi[1] or not math.isfinite(hi[1]) else hi
        # What is left to gain at the best end, for the curvature the bracket shows.
        kappa = abs(lo[2] - hi[2]) / width if width > 0 and math.isfinite(hi[1]) else 0.0
        left = best[2] ** 2 / (2.0 * kappa) if kappa > 0 else math.inf
        if width < LINE_XTOL or left <= LINE_RTOL * abs(best[1]):
            return
        s = _cubic_step(lo, hi)
        inner = min(lo[0], hi[0]) + 0.05 * width, max(lo[0], hi[0]) - 0.05 * width
        if s is None or not inner[0] <= s <= inner[1]:
            s = 0.5 * (lo[0] + hi[0])
        mid = at(s)
        towards_hi = (mid[2] > 0) == (hi[0] > lo[0])
        if math.isfinite(mid[1]) and mid[1] >= lo[1] and towards_hi:
            lo = mid
        else:
            hi = mid


def _slsqp(search: BoxSearch, start: FloatArray) -> None:
    """Maximise J over the tails of several parameters under the mass constraint."""
    sp = search.space
    first = search.evaluate(start)
    if not first.ok or first.grad is None:
        return
    # Scale: the first quasi-Newton step (identity Hessian) moves the tails by about 0.2.
    scale = max(float(np.linalg.norm(first.grad)) / 0.2, 1e-12 * abs(first.value))
    log_c = math.log(search.target)

    def fun(x: FloatArray) -> float:
        e = search.evaluate(x)
        return -(e.value - first.value) / scale if e.ok else 1e6

    def jac(x: FloatArray) -> FloatArray:
        e = search.evaluate(x)
        return -e.grad / scale if e.ok and e.grad is not None else np.zeros_like(x)

    def widths(x: FloatArray) -> FloatArray:
        return 1.0 - sp.excluded * (x[0::2] + x[1::2])

    def mass_con(x: FloatArray) -> float:
        w = widths(x)
        return float(np.sum(np.log(np.maximum(w, 1e-300)))) - log_c if np.all(w > 0) else -1e6

    def mass_jac(x: FloatArray) -> FloatArray:
        w = np.maximum(widths(x), 1e-300)
        return np.repeat(-sp.excluded / w, 2)

    from scipy.optimize import minimize  # where it is used: see core/region.py

    bounds = [(float(f), 1.0) for f in sp.lower_bounds()]
    try:
        minimize(fun, start, jac=jac, method='SLSQP', bounds=bounds,
                 constraints=[{'type': 'ineq', 'fun': mass_con, 'jac': mass_jac}],
                 options={'maxiter': MAX_EVALUATIONS, 'ftol': 1e-10})
    except SynthesisError:
        pass  # out of solves: the best box so far stands
    best = search.best()
    if best is None:
        # Every point SLSQP stopped at lies a rounding error outside the mass: scale the
        # tails of the last one down onto it.
        last = max((e for e in search.evaluations if e.ok), key=lambda e: e.value)
        search.evaluate(_onto_mass(sp, last.x, search.target))


def _onto_mass(sp: BoxSpace, x: FloatArray, target: float) -> FloatArray:
    """Return the tails ``λ x`` (λ <= 1) whose box has mass ``target``."""
    def mass(lam: float) -> float:
        return float(np.prod(1.0 - sp.excluded * lam * (x[0::2] + x[1::2])))
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if mass(mid) >= target else (lo, mid)
    return lo * x
