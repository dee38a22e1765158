"""Coverage-driven design: the best gain whose certificate covers a given probability.

A user asks for "the best gain certified for 99.9 % of the plants". A PC design
cannot answer it directly: its certificate covers the hull of its Gauss nodes,
whatever mass that hull has (docs/numerics.md §7). This module searches the
regions instead.

**Regions are boxes** B = Π_i [l_i, u_i] of the parameters that A and B depend on.
For independent parameters their mass is exact, P(Δ ∈ B) = Π_i (F_i(u_i) - F_i(l_i)).

**The certificate of a box** is Theorem 3's LMI in one common (Y, W) imposed at
points of it (:class:`~pc_robust_ros.core.names.Certificate`):

- affine dependence: at the 2^d vertices. The LMI is affine in Δ, so it then holds
  on the whole box (docs/numerics.md §6): exact;
- polynomial dependence: at points in g-space whose hull contains g(B): the
  coefficients g_k(Δ) at a grid of B, widened by the interpolation error bound of
  each cell (:func:`_cover`). The LMI is affine in g, so it holds on that hull and
  so on B: a proof, a little more conservative than vertices are for affine models;
- otherwise (non-polynomial entries, every zero-order hold): on a grid of B, and
  the covered mass is measured on a seeded sample of the density with a
  Clopper-Pearson lower bound at ``confidence``; the box grows until the bound
  reaches the coverage asked for.

**The search.** J(B) = tr Y* (or -tr P*) of the box's design falls as B grows,
so the best box has mass exactly c. Its shape is parametrised by the tail
probabilities it leaves out at each face, a_i = F_i(l_i) and b_i = 1 - F_i(u_i),
in units of the excluded mass 1 - c. By the envelope theorem the derivative of J
with respect to any data θ of the LMI is ``-Σ_j tr(Z_j ∂F_j/∂θ)`` with Z_j the
dual multipliers of the blocks at the optimum; a block is affine in its point g_j,
so ∂F_j/∂g_k is the difference of two block evaluations, exact. With the chain
rule through the points' dependence on the faces and dl/da = 1/f(l), each face's
*cost*, dJ/d(tail mass), follows from one solve. At the optimum the costs of the
faces that are free to move are equal (the multiplier of the mass constraint);
a face at the end of a bounded support may cost more.

- One parameter: one degree of freedom, the split s of the excluded mass between
  the tails. A safeguarded line search on dJ/ds (cubic Hermite steps inside a
  bracket) starts at the central box (equal tails) and ends in 3-5 solves.
- Several parameters: SLSQP on the 2d tail probabilities with the mass
  constraint, from the central box (equal tails, mass c^(1/d) each).

Parameters that A and B do not depend on keep their whole support.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize

from .errors import SynthesisError
from .model import UncertainModel
from .names import Certificate, Formulation, Method, Objective, Status, choice
from .pc import gauss_rule
from .problem import Problem
from .region import PointSet
from .result import SynthesisResult
from .synthesis import finish, synthesize, with_sample_time, worst_case_reference
from .theorems import Solved, optimal_gain, theorem3_program
from .verify import CERTIFICATE_SAMPLES, CERTIFICATE_SEED, CONFIDENCE, sampled_certificate

__all__ = ['coverage_design', 'box_mass', 'used_parameters', 'certificate_kind',
           'certificate_samples', 'pc_order_for', 'TAIL_FLOOR', 'MAX_EVALUATIONS',
           'SAMPLES_MAX', 'BOX_RETRIES', 'GRID']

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
#: Most plants of the sampled certificate (a coverage beyond what they can show fails).
SAMPLES_MAX = 2_000_000
#: Times a sampled certificate's box grows (its excluded mass halved) to reach the coverage.
BOX_RETRIES = 5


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


def certificate_samples(coverage: float, confidence: float) -> int:
    """Return the plants a sampled certificate needs to show ``coverage`` at ``confidence``.

    With no violation among n plants the Clopper-Pearson bound is (1 - confidence)^(1/n),
    which reaches c for n >= ln(1 - confidence) / ln(c); three times that leaves room for
    a few violations. At least :data:`CERTIFICATE_SAMPLES`, at most :data:`SAMPLES_MAX`.
    """
    need = 3.0 * math.log(1.0 - confidence) / math.log(coverage) if coverage < 1 else math.inf
    return int(min(SAMPLES_MAX, max(CERTIFICATE_SAMPLES, math.ceil(need))))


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


def _cover(model: UncertainModel, used: tuple[int, ...], lo: FloatArray, hi: FloatArray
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
class _Space:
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
            return PointSet(_cover(model, used, lo, hi), None, 'cover_vertices')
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


@dataclass
class _Eval:
    """One box and its design."""

    x: FloatArray
    lo: FloatArray
    hi: FloatArray
    mass: float
    problem: Problem
    solved: Solved
    value: float
    grad: FloatArray | None = None
    face_grad: FloatArray | None = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        return math.isfinite(self.value)

    def traces(self) -> tuple[float | None, float | None]:
        """Return tr Y and tr P of the box's design."""
        att = self.solved.attempt
        if not att.ok:
            return None, None
        sc = att.scaling
        Y, _ = sc.unscale(att.Yz, att.Wz)
        return float(np.trace(Y)), att.trace_p()


@dataclass
class _Search:
    """The state of one coverage search: the model, the request, every box solved."""

    model: UncertainModel
    objective: Objective
    alpha: float
    solver: str
    space: _Space
    target: float
    evaluations: list[_Eval] = field(default_factory=list)
    finite_differences: int = 0

    def evaluate(self, x: FloatArray) -> _Eval:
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

    def solve_box(self, lo: FloatArray, hi: FloatArray) -> _Eval:
        """Return the design of one box, outside the search."""
        return self._solve(np.full(self.space.dims, math.nan), lo, hi)

    def _solve(self, x: FloatArray, lo: FloatArray, hi: FloatArray) -> _Eval:
        sp = self.space
        pts = sp.points(lo, hi)
        problem = Problem(
            Method.COVERAGE, Formulation.SPLIT, pts, pts, None,
            info={'certificate': sp.kind.value},
            reduction={'points': pts.count, 'hull_vertices': pts.count,
                       'reduction': _POINTS_NOTE[sp.kind]})
        solved = optimal_gain(self.model, problem, self.objective, self.alpha, self.solver)
        att = solved.attempt
        ok = att.ok and solved.objective is self.objective
        value = -float(att.outcome.objective) if ok else -math.inf
        return _Eval(x, lo, hi, sp.mass(lo, hi), problem, solved, value)

    def _face_gradient(self, e: _Eval) -> FloatArray | None:
        """Return dJ/d(faces) from the duals of the point blocks (module docstring)."""
        att = e.solved.attempt
        z, x = att.outcome.z, att.outcome.x
        pts = e.problem.points
        assert pts is not None and x is not None
        base = att.program.sdp.groups[0].value(x)
        if z is None or z[0].shape != base.shape:
            return None
        r = pts.g.shape[1]
        dJ_dg = np.empty((pts.count, r))
        for k in range(r):
            # The block is affine in its point: ∂F_j/∂g_k = F_j(g_j + e_k) - F_j(g_j).
            shifted = replace(e.problem, points=PointSet(pts.g + np.eye(r)[k], None, pts.kind))
            Fk = theorem3_program(self.model, shifted, att.scaling, e.solved.objective,
                                  e.solved.alpha).sdp.groups[0].value(x)
            dJ_dg[:, k] = -np.einsum('jab,jba->j', z[0], Fk - base)
        sp = self.space
        faces = sp.face_vector(e.lo, e.hi)
        out = np.empty(faces.size)
        for p in range(faces.size):
            h = 1e-6 * max(1.0, abs(faces[p]))
            up = sp.points(*sp.with_faces(e.lo, e.hi, faces + h * np.eye(faces.size)[p])).g
            down = sp.points(*sp.with_faces(e.lo, e.hi, faces - h * np.eye(faces.size)[p])).g
            out[p] = float(np.sum(dJ_dg * (up - down))) / (2 * h)
        return out

    def _face_gradient_fd(self, e: _Eval) -> FloatArray:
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

    def best(self) -> _Eval | None:
        """Return the best box solved whose mass meets the target."""
        good = [e for e in self.evaluations if e.ok and e.mass >= self.target]
        return max(good, key=lambda e: e.value) if good else None


_POINTS_NOTE = {
    Certificate.VERTICES: 'the box vertices, every one a hull vertex',
    Certificate.HULL: 'a grid of the box, widened by the interpolation bound',
    Certificate.SAMPLE: 'a grid of the box',
}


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


def _line_search(search: _Search) -> None:
    """Maximise J over the split s of the excluded mass (one parameter; module docstring)."""
    floor = search.space.lower_bounds()
    s_min, s_max = floor[0], 1.0 - floor[1]

    def at(s: float) -> tuple[float, float, float]:
        e = search.evaluate(np.array([s, 1.0 - s]))
        if not e.ok or e.grad is None:
            return s, -math.inf, 0.0
        return s, e.value, float(e.grad[0] - e.grad[1])

    here = at(0.5)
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


def _slsqp(search: _Search, start: FloatArray) -> None:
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


def _onto_mass(sp: _Space, x: FloatArray, target: float) -> FloatArray:
    """Return the tails ``λ x`` (λ <= 1) whose box has mass ``target``."""
    def mass(lam: float) -> float:
        return float(np.prod(1.0 - sp.excluded * lam * (x[0::2] + x[1::2])))
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if mass(mid) >= target else (lo, mid)
    return lo * x


def pc_order_for(model: UncertainModel, coverage: float, max_order: int = 60
                 ) -> tuple[int, float] | None:
    """Return the least PC order whose Gauss-node box has mass >= coverage, and that mass.

    The box spans the extreme Gauss nodes of each parameter that A and B depend on
    (for affine dependence, the region a PC design certifies; several parameters
    use a tensor basis). None when no order up to ``max_order`` reaches it.
    """
    used = used_parameters(model)

    def mass(order: int) -> float:
        out = 1.0
        for i in used:
            dens = model.parameters[i].density
            nodes = gauss_rule(dens, order + 1)[0]
            out *= float(dens.cdf(nodes[-1]) - dens.cdf(nodes[0]))
        return out

    # The extreme Gauss nodes move outwards with the order (the nodes of successive
    # orthogonal polynomials interlace), so the mass grows with it: bisect.
    if mass(max_order) < coverage:
        return None
    lo, hi = 0, max_order
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if mass(mid) < coverage else (lo, mid)
    return hi, mass(hi)


def _comparisons(model: UncertainModel, coverage: float, objective: Objective, alpha: float,
                 solver: str, search: _Search, used: tuple[int, ...]) -> dict[str, Any]:
    """Return the central box, the PC design of the nearest order and the worst case."""
    out: dict[str, Any] = {}
    first = search.evaluations[0] if search.evaluations else None
    if first is not None and first.ok:
        ty, tp = first.traces()
        out['central_box'] = {'bounds': _bounds(first.lo, first.hi), 'mass': first.mass,
                              'trace_y': ty, 'trace_p': tp}
    found = pc_order_for(model, coverage) if search.space.kind is Certificate.VERTICES else None
    if search.space.kind is not Certificate.VERTICES:
        out['pc'] = {'reason': 'no PC order has a hull mass here: for dependence that is not '
                               'affine the PC LMI is coupled and certifies the Galerkin system'}
    elif found is None:
        out['pc'] = {'reason': f'no PC order up to 60 has a Gauss-node box of mass >= '
                               f'{coverage:g}'}
    elif len(used) == 1:
        order, mass = found
        try:
            r = synthesize(model, 'pc', order=order, objective=objective, decay_rate=alpha,
                           solver=solver, worst_case_reference=False, verify=False)
        except SynthesisError as exc:
            out['pc'] = {'order': order, 'node_box_mass': mass, 'reason': str(exc)}
        else:
            out['pc'] = {'order': order, 'node_box_mass': mass, 'status': r.status.value,
                         'certified_mass': r.certified_mass, 'trace_y': r.trace_y,
                         'trace_p': None if r.P is None else float(np.trace(r.P)),
                         'how': 'pc_lqr at that order'}
    else:
        # A tensor PC design of an affine model is the vertex design on the box of its
        # extreme Gauss nodes (docs/numerics.md §1, §7): solved as such, since posing
        # (p + 1)^d nodes would cost more than the whole search.
        order, mass = found
        lo, hi = search.space.faces(np.zeros(search.space.dims))
        for i in used:
            nodes = gauss_rule(model.parameters[i].density, order + 1)[0]
            lo[i], hi[i] = nodes[0], nodes[-1]
        e = search.solve_box(lo, hi)
        ty, tp = e.traces()
        out['pc'] = {'order': order, 'truncation': 'tensor', 'node_box_mass': mass,
                     'status': e.solved.attempt.status.value, 'certified_mass': e.mass,
                     'trace_y': ty, 'trace_p': tp, 'node_box': _bounds(lo, hi),
                     'how': 'the vertex design on the box of the extreme Gauss nodes, which '
                            'the tensor PC design of that order is'}
    if not model.bounded:
        out['worst_case'] = {'reason': 'not defined: the support is unbounded'}
    else:
        wc = worst_case_reference(model, objective, alpha)
        out['worst_case'] = ({'reason': wc} if isinstance(wc, str) else
                             {'trace_y': wc[0], 'trace_p': wc[1]})
    return out


def _bounds(lo: FloatArray, hi: FloatArray) -> list[list[float]]:
    return [[float(a), float(b)] for a, b in zip(lo, hi, strict=True)]


def _face_costs(model: UncertainModel, sp: _Space, e: _Eval) -> list[dict[str, Any]]:
    """Return each face's cost: dJ per unit of probability moved into its tail.

    dJ/da = (dJ/dl) / f(l) at a lower face, dJ/db = -(dJ/du) / f(u) at an upper one.
    """
    out = []
    assert e.face_grad is not None
    for k, i in enumerate(sp.used):
        p = model.parameters[i]
        for side, j in (('lower', 2 * k), ('upper', 2 * k + 1)):
            where = float(e.lo[i] if side == 'lower' else e.hi[i])
            tail = float(p.density.cdf(where) if side == 'lower' else 1 - p.density.cdf(where))
            density = max(float(p.density.pdf(where)), 1e-300)
            out.append({'parameter': p.name, 'face': side, 'position': where,
                        'tail_mass': tail,
                        'd_objective_d_tail': float(e.face_grad[j] / density
                                                    * (1 if side == 'lower' else -1)),
                        'at_support_end': where == p.density.support[0 if side == 'lower'
                                                                     else 1]})
    return out


def coverage_design(model: UncertainModel, coverage: float, *, confidence: float = CONFIDENCE,
                    objective: str = 'trace_y', decay_rate: float = 0.0, solver: str = 'auto',
                    sample_time: float = 0.0, verify: bool = True,
                    worst_case_reference: bool = True, compare: bool = True
                    ) -> SynthesisResult:
    """Design the best gain whose certificate covers a box of probability >= ``coverage``.

    Parameters
    ----------
    model
        The uncertain model (independent parameters).
    coverage
        c in (0, 1]: the probability the certified box must have. 1 needs bounded
        support and gives the worst-case design.
    confidence
        Of the Clopper-Pearson bound when the certificate is sampled (non-polynomial
        dependence, every zero-order hold).
    objective
        ``'trace_y'`` (maximise tr Y) or ``'trace_p'`` (minimise tr P).
    decay_rate
        A certified decay rate alpha to impose, as for :func:`synthesize`.
    solver
        As for :func:`synthesize`.
    sample_time
        0: the model's own time; T > 0: a discrete-time design for a controller of
        period T (a continuous model is held by zero-order hold).
    verify, worst_case_reference
        As for :func:`synthesize`.
    compare
        Also solve the central box of the same mass and the PC design of the least
        order whose Gauss-node box has at least that mass (``coverage['central_box']``
        and ``coverage['pc']``), and report the worst case.

    Returns
    -------
    SynthesisResult
        ``method`` ``coverage``; ``certified_region`` the box and how its mass was
        obtained; ``coverage`` the request, the box, its certificate kind, each
        face's cost and the comparisons. Status ``failed`` (no gain) when no box of
        that mass can be certified.

    Raises
    ------
    ValueError
        For a coverage or confidence out of range (naming it).
    SynthesisError
        For coverage 1 on unbounded support, or an unstabilisable model.

    Examples
    --------
    >>> from pc_robust_ros.params import load_model
    >>> r = coverage_design(load_model(), 0.99)   # the F-16, d ~ U(-1, 1)
    >>> r.status, r.certified_mass >= 0.99, r.coverage['certificate']
    ('optimal', True, 'vertices')
    """
    c = _check_level(coverage, 'coverage', allow_one=True)
    conf = _check_level(confidence, 'confidence')
    objective_ = choice(Objective, objective, 'objective')
    if not math.isfinite(decay_rate) or decay_rate < 0:
        raise ValueError(f'decay_rate must be >= 0, got {decay_rate!r}')
    model = with_sample_time(model, sample_time)
    used = used_parameters(model)
    kind = certificate_kind(model)
    if c == 1.0 and not model.bounded:
        names = ', '.join(p.name for p in model.parameters if not p.density.bounded)
        raise SynthesisError(f'coverage 1 asks for the whole support, but {names} has '
                             'unbounded support; ask for a coverage below 1')
    if not used:
        # A and B do not depend on Δ: one design covers every plant.
        kind = Certificate.VERTICES
    excluded = 1.0 - c
    # Aim a hair above c, so that the box's mass, recomputed, is never below it.
    margin = min(max(excluded * 1e-9, 4e-16), 0.5 * excluded)
    retries = 0
    while True:
        target = c + margin
        space = _Space(model, used, 1.0 - target, kind)
        search = _Search(model, objective_, float(decay_rate), solver, space, c)
        if not used or space.excluded <= 0:
            search.evaluate(np.zeros(space.dims))
        elif len(used) == 1:
            _line_search(search)
        else:
            _slsqp(search, space.central())
        best = search.best()
        if best is None:
            return _failure(model, search, c, conf, kind)
        region, mass, met = _box_region(model, kind, best, c, conf)
        if met or kind is not Certificate.SAMPLE or retries >= BOX_RETRIES:
            break
        # The sampled certificate covers less than asked: a larger box, the same shape.
        retries += 1
        margin = 0.5 * (1.0 - c - margin) + margin
    result = finish(model, best.problem, best.solved, order=0, samples=0, seed=0, theorem=3,
                    scenario_beta=1e-6, verify=verify,
                    worst_case_reference=worst_case_reference,
                    region=lambda P, K, alpha: (region, mass))
    if not result.ok:
        return result
    ty, tp = best.traces()
    info: dict[str, Any] = {
        'requested': c, 'confidence': conf, 'met': met, 'certificate': kind.value,
        'box': _bounds(best.lo, best.hi), 'box_mass': best.mass,
        'mass_method': region['mass_method'], 'objective': objective_.value,
        'trace_y': ty, 'trace_p': tp, 'solves': len(search.evaluations),
        'finite_difference_solves': search.finite_differences,
        'search': ('none (one box)' if not used or space.excluded <= 0 else
                   'line search on the tail split' if len(used) == 1 else
                   'SLSQP on the tails under the mass constraint'),
        'box_growths': retries,
        'face_costs': _face_costs(model, space, best) if best.face_grad is not None else [],
    }
    if kind is Certificate.SAMPLE:
        info['mass_lower_bound'] = region['mass_lower_bound']
    if compare:
        info.update(_comparisons(model, c, objective_, float(decay_rate), solver, search, used))
    if not met:
        return SynthesisResult.failure(
            Status.FAILED, f'the sampled certificate covers {mass:.6g} (>= '
            f'{region["mass_lower_bound"]:.6g} at {conf:g} confidence) after {retries} box '
            f'growths, less than the coverage {c:g} asked for', **_posing(result),
            certified_region=region, certified_mass=mass, coverage=info)
    return replace(result, coverage=info)


def _posing(r: SynthesisResult) -> dict[str, Any]:
    return dict(solver=r.solver, solve_time_s=r.solve_time_s, n_variables=r.n_variables,
                blocks=r.blocks, method=r.method, order=None, samples=None, seed=None,
                formulation=r.formulation, sample_time=r.sample_time)


def _box_region(model: UncertainModel, kind: Certificate, e: _Eval, c: float, conf: float
                ) -> tuple[dict[str, Any], float, bool]:
    """Return the certified region of the best box, its mass, and whether it meets c."""
    bounds = _bounds(e.lo, e.hi)
    label = 'interval' if model.d == 1 else 'box'
    if kind is Certificate.VERTICES:
        return ({'kind': label, 'description': f'the {label} whose vertices the LMI is imposed '
                 'at (the LMI is affine in Δ, so it holds on the whole box)', 'bounds': bounds,
                 'mass_method': 'exact (product of the cdf differences)'}, e.mass,
                e.mass >= c)
    if kind is Certificate.HULL:
        return ({'kind': label, 'description': f'the {label}: the LMI holds on a polytope in '
                 'the coefficients that contains their values over it (a grid widened by '
                 'the interpolation error bound of each cell)', 'bounds': bounds,
                 'mass_method': 'exact (product of the cdf differences; the certified set is '
                                'larger)'}, e.mass, e.mass >= c)
    att = e.solved.attempt
    Y, W = att.scaling.unscale(att.Yz, att.Wz)
    P = np.linalg.inv(0.5 * (Y + Y.T))
    P = 0.5 * (P + P.T)
    cert = sampled_certificate(model, P, W @ P, e.solved.alpha,
                               samples=certificate_samples(c, conf), seed=CERTIFICATE_SEED,
                               confidence=conf)
    region = cert.region('the dependence on Δ is not polynomial, so no hull of points is a '
                         f'proof; the LMI is imposed on a grid of the {label} {bounds}')
    region['bounds'] = bounds
    region['box_mass'] = e.mass
    return region, cert.fraction, cert.lower_bound >= c


def _failure(model: UncertainModel, search: _Search, c: float, conf: float,
             kind: Certificate) -> SynthesisResult:
    """Return the result of a search in which no box of the mass could be certified."""
    last = search.evaluations[-1]
    att = last.solved.attempt
    why = '; '.join(att.log) or 'no solve'
    if last.solved.objective is not search.objective and att.ok:
        why = (f'the optimum of every box tried has a singular Y (the objective switched to '
               f'{last.solved.objective}); {why}')
    return SynthesisResult.failure(
        att.status if not att.ok else Status.FAILED,
        f'no box of probability {c:g} has a certificate: {why}',
        solver=att.solver_label(), solve_time_s=sum(e.solved.attempt.time_s
                                                    for e in search.evaluations),
        n_variables=att.program.sdp.nvar, blocks={'count': last.problem.block_count},
        method=Method.COVERAGE, order=None, samples=None, seed=None,
        formulation=Formulation.SPLIT, sample_time=model.sample_time,
        coverage={'requested': c, 'confidence': conf, 'met': False, 'certificate': kind.value,
                  'solves': len(search.evaluations)})


def _check_level(value: Any, name: str, allow_one: bool = False) -> float:
    ok = (not isinstance(value, bool) and isinstance(value, (int, float, np.floating))
          and math.isfinite(value) and 0 < value and (value <= 1 if allow_one else value < 1))
    if not ok:
        rng = '(0, 1]' if allow_one else '(0, 1)'
        raise ValueError(f'{name} must be a probability in {rng}, got {value!r}')
    return float(value)

