"""Coverage-driven design: the best gain whose certificate covers a given probability.

A user asks for "the best gain certified for 99.9 % of the plants". A PC design
cannot answer it directly: its certificate covers the hull of its Gauss nodes,
whatever mass that hull has (docs/numerics.md §7). The coverage design is

    max over boxes B with P(Δ ∈ B) >= c of  J*(B),

with J*(B) = tr Y* (or -tr P*) of Theorem 3's LMI in one common (Y, W) imposed at
points that stand for B (:mod:`~pc_robust_ros.core.boxes`: the vertices for
affine dependence, exact; a cover of g(B) for polynomial dependence, a proof; a
grid otherwise). The box's shape is searched with the envelope-theorem gradient
of J*, which the duals of the point blocks give, so each face's cost (dJ per unit
of probability moved into its tail) comes with every solve; at the optimum the
free faces cost the same, and a face at the end of a bounded support may cost
more.

When the certificate is sampled (non-polynomial dependence, every zero-order
hold), the mass it covers is measured on a seeded sample of the density with a
Clopper-Pearson lower bound at ``confidence``; while that bound is below c the
box grows (its excluded mass cut by half or more, up to :data:`BOX_RETRIES` times).

The result carries, side by side, the central box of the same mass, the PC design
of the least order whose Gauss-node box has at least that mass, and the worst
case where the support is bounded.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .boxes import (
    BoxEval,
    BoxSearch,
    BoxSolve,
    BoxSolver,
    BoxSpace,
    bounds_list,
    certificate_kind,
    search_boxes,
    used_parameters,
)
from .checks import check_decay_rate, check_level
from .errors import SynthesisError
from .model import UncertainModel
from .names import Certificate, Formulation, Method, Objective, Status, choice
from .pc import gauss_rule
from .problem import Problem, with_sample_time
from .region import PointSet
from .result import SynthesisResult
from .synthesis import finish, synthesize, worst_case_reference
from .theorems import Solved, optimal_gain, theorem3_program
from .verify import CERTIFICATE_SAMPLES, CERTIFICATE_SEED, CONFIDENCE, sampled_certificate

__all__ = ['coverage_design', 'certificate_samples', 'pc_order_for',
           'SAMPLES_MAX', 'BOX_RETRIES']

FloatArray = NDArray[np.float64]

#: Most plants of the sampled certificate (a coverage beyond what they can show fails).
SAMPLES_MAX = 2_000_000
#: Times a sampled certificate's box grows (its excluded mass cut) to reach the coverage.
BOX_RETRIES = 5

_POINTS_NOTE = {
    Certificate.VERTICES: 'the box vertices, every one a hull vertex',
    Certificate.HULL: 'a grid of the box, widened by the interpolation bound',
    Certificate.SAMPLE: 'a grid of the box',
}


def certificate_samples(coverage: float, confidence: float) -> int:
    """Return the plants a sampled certificate needs to show ``coverage`` at ``confidence``.

    With no violation among n plants the Clopper-Pearson bound is (1 - confidence)^(1/n),
    which reaches c for n >= ln(1 - confidence) / ln(c); three times that leaves room for
    a few violations. At least :data:`CERTIFICATE_SAMPLES`, at most :data:`SAMPLES_MAX`.
    """
    if coverage >= 1:
        return SAMPLES_MAX
    need = 3.0 * math.log(1.0 - confidence) / math.log(coverage)
    return int(min(SAMPLES_MAX, max(CERTIFICATE_SAMPLES, math.ceil(need))))


def _theorem3(model: UncertainModel, objective: Objective, alpha: float, solver: str,
              kind: Certificate) -> BoxSolver:
    """Return the solver of a box's Theorem 3 design: J = tr Y* (or -tr P*)."""
    def solve(pts: PointSet) -> BoxSolve:
        problem = Problem(
            Method.COVERAGE, Formulation.SPLIT, pts, pts, None,
            info={'certificate': kind.value},
            reduction={'points': pts.count, 'hull_vertices': pts.count,
                       'reduction': _POINTS_NOTE[kind]})
        solved = optimal_gain(model, problem, objective, alpha, solver)
        att = solved.attempt
        ok = att.ok and solved.objective is objective
        z = att.outcome.z

        def point_block(p: PointSet) -> Any:
            return theorem3_program(model, replace(problem, points=p), att.scaling,
                                    solved.objective, solved.alpha).sdp.groups[0]

        return BoxSolve(-float(att.outcome.objective) if ok else -math.inf, att.outcome.x,
                        z[0] if ok and z is not None else None, point_block,
                        (problem, solved))
    return solve


def _design(e: BoxEval) -> tuple[Problem, Solved]:
    return e.solve.payload  # type: ignore[no-any-return]


def _traces(e: BoxEval) -> tuple[float | None, float | None]:
    """Return tr Y and tr P of a box's design."""
    att = _design(e)[1].attempt
    if not att.ok:
        return None, None
    Y, _ = att.scaling.unscale(att.Yz, att.Wz)
    return float(np.trace(Y)), att.trace_p()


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
                 solver: str, search: BoxSearch, used: tuple[int, ...]) -> dict[str, Any]:
    """Return the central box, the PC design of the nearest order and the worst case."""
    out: dict[str, Any] = {}
    first = search.evaluations[0] if search.evaluations else None
    if first is not None and first.ok:
        ty, tp = _traces(first)
        out['central_box'] = {'bounds': bounds_list(first.lo, first.hi), 'mass': first.mass,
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
        ty, tp = _traces(e)
        out['pc'] = {'order': order, 'truncation': 'tensor', 'node_box_mass': mass,
                     'status': _design(e)[1].attempt.status.value,
                     'certified_mass': e.mass,
                     'trace_y': ty, 'trace_p': tp, 'node_box': bounds_list(lo, hi),
                     'how': 'the vertex design on the box of the extreme Gauss nodes, which '
                            'the tensor PC design of that order is'}
    if not model.bounded:
        out['worst_case'] = {'reason': 'not defined: the support is unbounded'}
    else:
        wc = worst_case_reference(model, objective, alpha)
        out['worst_case'] = ({'reason': wc} if isinstance(wc, str) else
                             {'trace_y': wc[0], 'trace_p': wc[1]})
    return out


def _face_costs(model: UncertainModel, sp: BoxSpace, e: BoxEval) -> list[dict[str, Any]]:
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
    DesignError
        For a coverage, confidence or decay rate out of range (naming it).
    SynthesisError
        For coverage 1 on unbounded support, or an unstabilisable model.

    Examples
    --------
    >>> from pc_robust_ros.params import load_model
    >>> r = coverage_design(load_model(), 0.99)   # the F-16, d ~ U(-1, 1)
    >>> r.status, r.certified_mass >= 0.99, r.coverage.certificate
    ('optimal', True, 'vertices')
    """
    c = check_level(coverage, 'coverage', allow_one=True)
    conf = check_level(confidence, 'confidence')
    objective_ = choice(Objective, objective, 'objective')
    check_decay_rate(decay_rate)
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
        space = BoxSpace(model, used, 1.0 - target, kind)
        search = BoxSearch(space, _theorem3(model, objective_, float(decay_rate), solver, kind), c)
        how = search_boxes(search)
        best = search.best()
        if best is None:
            return _failure(model, search, c, conf, kind, objective_)
        region, mass, met = _box_region(model, kind, best, c, conf)
        if met or kind is not Certificate.SAMPLE or retries >= BOX_RETRIES:
            break
        # The sampled certificate covers less than asked: a larger box. Its excluded mass
        # is cut by the factor the uncovered mass must shrink by, (1 - c) / (1 - bound),
        # less 20 %; by half at least and by a tenth at most.
        retries += 1
        excluded = 1.0 - c - margin
        lower = region['mass_lower_bound']
        shrink = min(0.5, max(0.1, 0.8 * (1.0 - c) / max(1.0 - lower, 1e-300)))
        margin = 1.0 - c - shrink * excluded
    problem, solved = _design(best)
    result = finish(model, problem, solved, order=0, samples=0, seed=0, theorem=3,
                    scenario_beta=1e-6, verify=verify,
                    worst_case_reference=worst_case_reference,
                    region=lambda P, K, alpha: (region, mass))
    if not result.ok:
        return result
    ty, tp = _traces(best)
    info: dict[str, Any] = {
        'requested': c, 'confidence': conf, 'met': met, 'certificate': kind.value,
        'box': bounds_list(best.lo, best.hi), 'box_mass': best.mass,
        'mass_method': region['mass_method'], 'objective': objective_.value,
        'trace_y': ty, 'trace_p': tp, 'solves': len(search.evaluations),
        'finite_difference_solves': search.finite_differences,
        'search': how,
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


def _box_region(model: UncertainModel, kind: Certificate, e: BoxEval, c: float, conf: float
                ) -> tuple[dict[str, Any], float, bool]:
    """Return the certified region of the best box, its mass, and whether it meets c."""
    bounds = bounds_list(e.lo, e.hi)
    label = 'interval' if model.d == 1 else 'box'
    if kind is Certificate.VERTICES:
        return ({'kind': label, 'description': f'the {label} whose vertices the LMI is imposed '
                 'at (the LMI is affine in Δ, so it holds on the whole box)', 'bounds': bounds,
                 'mass_method': 'exact, the product of the cdf differences'}, e.mass,
                e.mass >= c)
    if kind is Certificate.HULL:
        return ({'kind': label, 'description': f'the {label}: the LMI holds on a polytope in '
                 'the coefficients that contains their values over it (a grid widened by '
                 'the interpolation error bound of each cell)', 'bounds': bounds,
                 'mass_method': 'exact, the product of the cdf differences (the certified set is '
                                'larger)'}, e.mass, e.mass >= c)
    solved = _design(e)[1]
    att = solved.attempt
    Y, W = att.scaling.unscale(att.Yz, att.Wz)
    P = np.linalg.inv(0.5 * (Y + Y.T))
    P = 0.5 * (P + P.T)
    # The LMI the box's points carry (the cost bound with the decay rate), as for a
    # vertex certificate: not the decay alone, which holds far beyond the box.
    cert = sampled_certificate(model, P, W @ P, solved.alpha,
                               samples=certificate_samples(c, conf), seed=CERTIFICATE_SEED,
                               confidence=conf, cost=True)
    region = cert.region('the dependence on Δ is not polynomial, so no hull of points is a '
                         f'proof; the LMI is imposed on a grid of the {label} {bounds}')
    region['bounds'] = bounds
    region['box_mass'] = e.mass
    return region, cert.fraction, cert.lower_bound >= c


def _failure(model: UncertainModel, search: BoxSearch, c: float, conf: float,
             kind: Certificate, objective: Objective) -> SynthesisResult:
    """Return the result of a search in which no box of the mass could be certified."""
    last = search.evaluations[-1]
    problem, solved = _design(last)
    att = solved.attempt
    why = '; '.join(att.log) or 'no solve'
    if solved.objective is not objective and att.ok:
        why = (f'the optimum of every box tried has a singular Y (the objective switched to '
               f'{solved.objective}); {why}')
    return SynthesisResult.failure(
        att.status if not att.ok else Status.FAILED,
        f'no box of probability {c:g} has a certificate: {why}',
        solver=att.solver_label(),
        solve_time_s=sum(_design(e)[1].attempt.time_s for e in search.evaluations),
        n_variables=att.program.sdp.nvar, blocks={'count': problem.block_count},
        method=Method.COVERAGE, order=None, samples=None, seed=None,
        formulation=Formulation.SPLIT, sample_time=model.sample_time,
        coverage={'requested': c, 'confidence': conf, 'met': False, 'certificate': kind.value,
                  'solves': len(search.evaluations)})
