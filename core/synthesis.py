"""Gain synthesis: Theorems 2 and 3 of the paper, with Monte-Carlo and worst-case variants.

:func:`synthesize` is the general entry point; the verbs of
:mod:`pc_robust_ros.core.lqr` (``pc_lqr``, ``mc_lqr``, ``worst_case_lqr``) are thin
calls of it. The steps:

1. pose the design (:mod:`~pc_robust_ros.core.problem`): the Gauss nodes of the PC
   basis (exact when the Galerkin matrices commute), the Monte-Carlo samples (the
   paper's mc:optimal), the vertices of the support box (worst case), or the
   coupled Galerkin LMI; keep only the hull vertices of the points (exact);
2. solve (:mod:`~pc_robust_ros.core.theorems`) in well-conditioned coordinates
   (:mod:`~pc_robust_ros.core.scaling`), by a chain of solver attempts
   (:mod:`~pc_robust_ros.core.chain`) of which only an optimal answer counts;
3. check the certificate: P = Y^-1 must certify the requested decay rate on the
   blocks it was imposed on;
4. verify the gain over the whole support (:mod:`~pc_robust_ros.core.verify`), name
   the set of Δ the certificate covers and its probability
   (:mod:`~pc_robust_ros.core.region`), and compare with the worst-case design.

Formulations
------------
``split``
    One small LMI per point (node blocks of size n, plus one shared cost block).
``coupled``
    The Galerkin LMI as one block-sparse block of size (N + 1) n, needed when the
    Galerkin matrices do not commute (total-degree bases with d >= 2, non-affine
    dependence).
``dense``
    The paper's Theorem 3 LMI as written, one block of size (N + 1)(2n + m)
    (square-root Schur factors), kept as the reference.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .budget import Budget, BudgetError
from .chain import Attempt
from .checks import check_decay_rate, check_order, check_samples
from .errors import DesignError, SynthesisError
from .galerkin import galerkin_closed_loop
from .lower_bound import lower_bound_design
from .model import UncertainModel
from .names import Formulation, Lmi, Method, Objective, Status, Truncation, choice
from .problem import Problem, blocks_info, pose, region_of, with_sample_time
from .result import SynthesisResult
from .scaling import Scaling, check_stabilizable
from .scenario import scenario_bounds, scenario_epsilon, support_constraints
from .solvers import check_solver
from .theorems import Solved, decay_gain, max_decay_gain, optimal_gain
from .verify import (
    VerificationSet,
    certified_support_box,
    decay_rates,
    sampled_certificate,
    verification_set,
    verify_gain,
)

__all__ = ['synthesize', 'check_design', 'finish', 'worst_case_reference', 'CERTIFICATE_TOL',
           'SINGULAR_Y', 'certified_alpha']

FloatArray = NDArray[np.float64]

#: Largest eigenvalue (scaled coordinates) up to which an LMI counts as holding.
CERTIFICATE_TOL = 1e-7
#: Y_z (z-coordinates, where the nominal LQR has Y_z = I) counts as singular below this
#: ratio of its extreme eigenvalues: P = Y^-1 is then no usable certificate.
SINGULAR_Y = 1e-9
#: Worst-case references kept per (model, objective, decay rate).
_WORST_CASE_CACHE = 64


def certified_alpha(P: FloatArray, Acl: FloatArray, sample_time: float = 0.0) -> float:
    """Return the largest alpha with Acl^T P + P Acl + alpha P ⪯ 0 for every Acl in the batch.

    In discrete time (``sample_time`` T > 0): Acl^T P Acl ⪯ exp(-alpha T) P.
    """
    return float(decay_rates(P, Acl, sample_time).min())


def _certificate_on_set(vset: VerificationSet, sc: Scaling, Yz: FloatArray, Wz: FloatArray,
                        alpha: float, lmi: Lmi, budget: Budget | None = None
                        ) -> tuple[float, float]:
    """Return the largest eigenvalue of the per-Δ LMI on the verification set.

    Also returns the fraction of the set where the LMI holds.
    """
    lams = []
    model = vset.model
    Zc = Yz @ sc.Cz @ sc.Cz.T @ Yz + Wz.T @ Wz if lmi is Lmi.COST else 0.0 * Yz
    for A, B in vset.batches():
        if budget is not None:
            budget.check('the LMI check on the verification set', sum(map(len, lams)),
                         vset.points.shape[0])
        AY = sc.A(A) @ Yz + sc.B(B) @ Wz
        if model.discrete:
            # -[[ρ² Y - Z, (AY + BW)ᵀ], [AY + BW, Y]] ⪯ 0 (blocks module docstring).
            n = Yz.shape[0]
            F = np.zeros((AY.shape[0], 2 * n, 2 * n))
            F[:, :n, :n] = Zc - math.exp(-alpha * model.sample_time) * Yz
            F[:, n:, n:] = -Yz
            F[:, n:, :n] = -AY
            F[:, :n, n:] = -AY.transpose(0, 2, 1)
        else:
            F = AY + AY.transpose(0, 2, 1) + alpha * Yz + Zc
        lams.append(np.linalg.eigvalsh(F).max(axis=1))
    lam = np.concatenate(lams)
    return float(lam.max()), float(np.mean(lam <= CERTIFICATE_TOL))


def _region(model: UncertainModel, problem: Problem, P: FloatArray, K: FloatArray,
            alpha: float) -> tuple[dict[str, Any], float | None]:
    """Return the certified region and mass: by a hull argument, or on a seeded sample.

    A coupled design of an affine model certifies the whole support box when its
    certificate holds at the box's vertices (:func:`certified_support_box`). For
    non-affine dependence the LMI is affine in the coefficients g(Δ), not in Δ:
    a hull of points in g-space covers the curved set {g(Δ)} only where it bulges
    (its mass is near 0 for convex g such as exp or squares), and a coupled PC
    design certifies the projected system only. What such a design certifies is
    then measured on a seeded sample of plants (:func:`sampled_certificate`).
    """
    if model.affine:
        region, mass = region_of(model, problem)
        if region.get('kind') != 'nodes':
            return region, mass
        # A coupled design of an affine model: its certificate is affine in Δ, so it
        # holds on the whole support box where it holds at the box's vertices.
        box = certified_support_box(model, P, K, alpha)
        if box is not None:
            return box, 1.0
        why = region['description']
    else:
        why = 'the dependence on Δ is not affine, so no hull of points covers a set of Δ'

    cert = sampled_certificate(model, P, K, alpha)
    return cert.region(why), cert.fraction


_WORST_CASE: OrderedDict[tuple[str, Objective, float], tuple[float, float] | str] = \
    OrderedDict()


def worst_case_reference(model: UncertainModel, objective: Objective, alpha: float,
                         time_limit: float = math.inf) -> tuple[float, float] | str:
    """Return tr Y and tr P of the worst-case design of a model, or why it was not computed.

    Solved once per (model, objective, decay rate) and kept: every design of a
    bounded model compares itself with it. A reference that does not finish within
    ``time_limit`` seconds is reported as skipped (and not cached: a later call may
    have the time).
    """
    key = (model.hash, objective, alpha)
    if key not in _WORST_CASE:
        started = time.perf_counter()
        try:
            # Only its tr Y and tr P are used: no verification, no certified region (for a
            # zero-order-hold model that is a sampled certificate of 20000 held plants,
            # half the reference's time at T = 0.4 s).
            problem = pose(model, Method.WORST_CASE)
            solved = optimal_gain(model, problem, objective, alpha, 'auto',
                                  time_limit=time_limit - (time.perf_counter() - started))
            r = finish(model, problem, solved, order=0, samples=0, seed=0, theorem=3,
                       scenario_beta=1e-6, verify=False, worst_case_reference=False,
                       certify_region=False)
        except SynthesisError as exc:
            _WORST_CASE[key] = f'not computed: {exc}'
        except MemoryError as exc:
            _WORST_CASE[key] = f'not computed: out of memory ({exc})'
        else:
            if not r.ok and time.perf_counter() - started >= time_limit:
                return (f'skipped: the worst-case design did not end within the '
                        f'{time_limit:.3g} s left of the time budget of the checks')
            _WORST_CASE[key] = ((r.trace_y, float(np.trace(r.P))) if r.ok  # type: ignore
                                else f'not computed: the worst-case design is {r.status}')
        if len(_WORST_CASE) > _WORST_CASE_CACHE:
            _WORST_CASE.popitem(last=False)
    return _WORST_CASE[key]


def _worst_case_gap(model: UncertainModel, objective: Objective, alpha: float, trace_y: float,
                    trace_p: float, time_limit: float = math.inf) -> tuple[float | None, str]:
    """Return how much less conservative than the worst case a design is (>= 0), or why not."""
    wc = worst_case_reference(model, objective, alpha, time_limit)
    if isinstance(wc, str):
        return None, wc
    if objective is Objective.TRACE_Y:
        return (trace_y - wc[0]) / abs(wc[0]), 'computed'
    return (wc[1] - trace_p) / abs(wc[1]), 'computed'


def check_design(model: UncertainModel, method: str = 'pc', *, order: int = 5,
                 truncation: str = 'total', samples: int = 200, theorem: int = 3,
                 objective: str = 'trace_y', decay_rate: float = 0.0,
                 maximize_decay: bool = False, formulation: str = 'auto',
                 solver: str = 'auto', sample_time: float = 0.0, **ignored: Any) -> None:
    """Raise DesignError unless :func:`synthesize` can pose these arguments together.

    The rules between arguments (and between them and the model), checked before any
    work: the node checks a parameter set with it, so that a conflict is refused when
    it is set, not at the next solve. Other keywords of ``synthesize`` are ignored.

    Raises
    ------
    DesignError
        Naming the fields: a value out of its set, theorem 2 without a decay rate,
        ``dense`` or ``pc_lower_bound`` in the wrong time domain, a sample time that a
        discrete model does not have.
    """
    method_ = choice(Method, method, 'method')
    if theorem not in (2, 3):
        raise DesignError(f'theorem must be 2 or 3, got {theorem!r}')
    choice(Objective, objective, 'objective')
    check_decay_rate(decay_rate)
    if theorem == 2 and decay_rate <= 0 and not maximize_decay:
        raise DesignError('theorem 2 needs decay_rate > 0, or maximize_decay')
    check_order(method_, order)
    check_samples(method_, samples)
    check_solver(solver)
    formulation_ = choice(Formulation, formulation, 'formulation')
    choice(Truncation, truncation, 'truncation')
    held = with_sample_time(model, sample_time)  # a ModelError for another period
    if held.discrete and formulation_ is Formulation.DENSE:
        raise DesignError("formulation 'dense' is the continuous-time LMI as written; a "
                          'discrete-time design uses auto, split or coupled')
    if method_ is Method.PC_LOWER_BOUND:
        if not held.discrete:
            raise DesignError('method pc_lower_bound is a discrete-time design: give '
                              'sample_time > 0 or a discrete-time model')
        if theorem != 3 or decay_rate > 0:
            raise DesignError('method pc_lower_bound is the LQR-like design of Theorem 3 '
                              'without a decay rate; use theorem 3 and decay_rate 0')


def synthesize(model: UncertainModel, method: str = 'pc', *, order: int = 5,
               truncation: str = 'total', samples: int = 200, seed: int = 0, theorem: int = 3,
               objective: str = 'trace_y', decay_rate: float = 0.0,
               maximize_decay: bool = False, cost_bound: float = 10.0,
               formulation: str = 'auto', reduce: bool = True, solver: str = 'auto',
               scenario_beta: float = 1e-6, worst_case_reference: bool = True,
               sample_time: float = 0.0, verify: bool = True,
               scenario_support: bool = True) -> SynthesisResult:
    """Design a state-feedback gain u = Kx that is EMS-stabilising for the random plant.

    The sign convention is u = K x (python-control's ``lqr`` returns K for u = -K x).

    Parameters
    ----------
    model
        The uncertain model.
    method
        ``'pc'`` (polynomial chaos, the paper), ``'mc'`` (the LMIs at ``samples``
        plants drawn with ``seed``), ``'worst_case'`` (the vertices of the
        support box; a grid for non-affine dependence), or, in discrete time only,
        ``'pc_lower_bound'`` (the lower-bound design of Tadiparthi and Bhattacharya,
        :mod:`~pc_robust_ros.core.lower_bound`, for comparison: its K carries no
        guarantee, and the result is ``failed`` unless Theorem 1 certifies it).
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
    cost_bound
        See ``maximize_decay``.
    formulation
        ``'auto'``, ``'split'``, ``'coupled'`` or ``'dense'`` (see the module docstring).
    reduce
        Keep only the convex-hull vertices of the points (exact; split formulations).
    solver
        ``'auto'`` (Clarabel, then cvxopt), ``'clarabel'``, ``'cvxopt'``, or
        ``'cvxpy:NAME'``: the same scaled LMI posed in cvxpy and solved by its solver
        NAME (``CLARABEL``, ``CVXOPT``, ``SCS``, ``MOSEK``, ...); only an optimal
        status counts.
    scenario_beta
        Confidence parameter of the scenario bounds reported for ``'mc'``.
    worst_case_reference
        Also solve the worst-case design, to report ``worst_case_gap``.
    sample_time
        0 (default): design for the model's own time (continuous, or discrete at its
        ``sample_time``). T > 0: a discrete-time design for a controller that samples
        every T seconds and holds u = K x_k: a continuous model is discretised by
        zero-order hold (:meth:`UncertainModel.held`); a discrete model must have
        period T. In discrete time ``decay_rate`` alpha makes E[xᵀPx] shrink by
        exp(-alpha T) a step, and the cost is Σ_k x_kᵀQx_k + u_kᵀRu_k.
    verify
        Check the gain over the support afterwards.
    scenario_support
        ``'mc'``: count the support constraints of the solution (one re-solve per
        active hull vertex) for the a-posteriori scenario bound
        (:mod:`~pc_robust_ros.core.scenario`).

    Returns
    -------
    SynthesisResult
        Its ``status`` says whether the solve is ``optimal``; the gain is None otherwise.

    Raises
    ------
    DesignError
        On invalid arguments (naming the field).
    SynthesisError
        When the problem cannot be posed (unstabilizable model, unbounded support
        for ``worst_case``).

    Examples
    --------
    >>> from pc_robust_ros.params import load_model
    >>> r = synthesize(load_model(), 'pc', order=5)   # the F-16 of the paper
    >>> r.status, round(r.trace_y, 3)
    ('optimal', 733.081)
    """
    started = time.perf_counter()
    check_design(model, method, order=order, truncation=truncation, samples=samples,
                 theorem=theorem, objective=objective, decay_rate=decay_rate,
                 maximize_decay=maximize_decay, formulation=formulation, solver=solver,
                 sample_time=sample_time)
    method_ = choice(Method, method, 'method')
    if method_ is Method.COVERAGE:
        raise DesignError('method coverage is asked for by its level: coverage_lqr(model, '
                         'coverage) or design(model, coverage=...)')
    objective_ = choice(Objective, objective, 'objective')
    formulation_ = choice(Formulation, formulation, 'formulation')
    truncation_ = choice(Truncation, truncation, 'truncation')
    model = with_sample_time(model, sample_time)
    A0, B0 = model.nominal()
    check_stabilizable(A0, B0, 'the mean of Δ', discrete=model.discrete)
    if method_ is Method.PC_LOWER_BOUND:
        return lower_bound_design(model, order, truncation_, verify=verify)

    problem = pose(model, method_, order=order, truncation=truncation_, samples=samples,
                   seed=seed, formulation=formulation_, theorem=theorem, reduce=reduce)
    alpha = float(decay_rate)
    if theorem == 2 and maximize_decay:
        solved = max_decay_gain(model, problem, solver, cost_bound)
    elif theorem == 2:
        solved = decay_gain(model, problem, alpha, solver)
    else:
        solved = optimal_gain(model, problem, objective_, alpha, solver)
    resolve = None
    if method_ is Method.MC and scenario_support and not maximize_decay:
        def resolve(p: Problem, time_limit: float) -> Solved:
            if theorem == 2:
                return decay_gain(model, p, alpha, solver)
            return optimal_gain(model, p, solved.objective, alpha, solver, time_limit)
    why = ('scenario_support is false' if not scenario_support else
           'maximize_decay solves a sequence of programs, not one scenario program')
    return finish(model, problem, solved, order=order, samples=samples, seed=seed,
                  theorem=theorem, scenario_beta=scenario_beta, verify=verify,
                  worst_case_reference=worst_case_reference, resolve=resolve,
                  no_support=why, started=started)


def _within(budget: Budget, resolve: Callable[[Problem, float], Solved]
            ) -> Callable[[Problem], Solved]:
    """Return ``resolve`` for the support count, each re-solve within the checks' budget.

    A re-solve that the budget stops is no evidence either way (the count would take it
    for a support constraint), so the count stops with :class:`BudgetError` instead.
    """
    done = 0

    def again(p: Problem) -> Solved:
        nonlocal done
        part = f'the scenario support count ({done} re-solves done)'
        budget.check(part)
        out = resolve(p, budget.left())
        if not out.attempt.ok and budget.left() <= 0:
            budget.check(part)
        done += 1
        return out
    return again


#: A certified region and its mass, from the certificate P, the gain K and the rate alpha.
RegionOf = Callable[[FloatArray, FloatArray, float], tuple[dict[str, Any], float | None]]


def finish(model: UncertainModel, problem: Problem, solved: Solved, *, order: int,
           samples: int, seed: int, theorem: int, scenario_beta: float, verify: bool,
           worst_case_reference: bool, region: RegionOf | None = None,
           resolve: Callable[[Problem, float], Solved] | None = None, no_support: str = '',
           certify_region: bool = True, started: float | None = None) -> SynthesisResult:
    """Check the certificate of a solve, verify the gain, and describe it all.

    ``region``, when given, names the certified region and its mass in place of
    the hull argument of :func:`region_of` (a coverage design knows its box).
    ``resolve`` solves a Monte-Carlo design on other samples, to count its support
    constraints (else ``no_support`` says why they are not counted). With ``started``
    (when the call began), the checks after the design share the time budget of
    :mod:`~pc_robust_ros.core.budget`; what it has no room for is named in
    ``verification['skipped']`` with why. The certified region counts as the design's.
    """
    att, alpha, method = solved.attempt, solved.alpha, problem.method
    notes = list(problem.notes) + list(solved.notes)
    base = dict(sample_time=model.sample_time, method=method,
                order=order if method is Method.PC else None,
                samples=samples if method is Method.MC else None,
                seed=seed if method is Method.MC else None, formulation=problem.formulation,
                solver=att.solver_label(), n_variables=att.program.sdp.nvar,
                blocks=blocks_info(att.program.sdp, problem, model), solve_time_s=att.time_s)
    zeta = model.n * (model.n + 1) // 2 + model.m * model.n + (1 if theorem == 2 else 0)
    eps = scenario_epsilon(zeta, samples, scenario_beta) if method is Method.MC else None
    if not att.ok:
        reason = '; '.join(att.log)
        if att.status is Status.INFEASIBLE:
            what = (f'no gain certifies decay rate {alpha:g}' if alpha > 0 else
                    'no common (Y, W) satisfies the LMI at every block')
            reason = f'infeasible: {what} ({reason})'
        return SynthesisResult.failure(att.status, '; '.join(notes + [reason]),
                                       scenario_epsilon=eps, **base)

    gain = _gain(model, problem, att, alpha)
    if isinstance(gain, str):
        return SynthesisResult.failure(Status.FAILED, '; '.join(notes + [gain, *att.log]),
                                       scenario_epsilon=eps, **base)
    Y, W, P, K, cert_alpha = gain
    # The certified region is part of the design (as with verify=False); the checks
    # after it share the time budget of core/budget.py.
    region_: dict[str, Any]
    mass: float | None = None
    region_started = time.perf_counter()
    if certify_region:
        region_, mass = (region or partial(_region, model, problem))(P, K, alpha)
    else:
        region_ = {'kind': 'none', 'description': 'not computed (a reference design)'}
    budget = Budget(time.perf_counter() - started) if started is not None else \
        Budget.unlimited()
    verification, scenario, gap = _checks(
        model, problem, solved, Y, P, K, budget, verify=verify, theorem=theorem,
        worst_case_reference=worst_case_reference, samples=samples,
        scenario_beta=scenario_beta, zeta=zeta, resolve=resolve, no_support=no_support,
        notes=notes)
    if started is not None:
        verification['design_time_s'] = budget.design_s
        verification['certified_region_s'] = budget.start - region_started
        verification['checks_time_s'] = time.perf_counter() - budget.start
    reason = '; '.join(notes + ([f'after {"; ".join(att.log[:-1])}'] if len(att.log) > 1
                                else []))
    return SynthesisResult(
        K=K, P=P, Y=Y, W=W, trace_y=float(np.trace(Y)), p_norm=float(np.linalg.norm(P, 2)),
        alpha=cert_alpha, status=Status.OPTIMAL, reason=reason, verification=verification,
        worst_case_gap=gap, certified_region=region_, certified_mass=mass,
        scenario_epsilon=eps, scenario=scenario,
        points=None if problem.points is None else problem.points.g, **base)


def _gain(model: UncertainModel, problem: Problem, att: Attempt, alpha: float
          ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, float] | str:
    """Return Y, W, P = Y^-1, K = W P and P's decay rate, or why P is no certificate.

    The rate is the one P certifies on the blocks it was imposed on; it must meet the
    request (and be > 0, EMS stability).
    """
    Y, W = att.scaling.unscale(att.Yz, att.Wz)
    Y = 0.5 * (Y + Y.T)
    if att.singular_y(SINGULAR_Y) or np.linalg.eigvalsh(Y).min() <= 0:
        w = np.linalg.eigvalsh(att.Yz)
        return (f'the optimal Y is singular (eigenvalues of Y_z from {w[0]:.2g} to '
                f'{w[-1]:.2g}): P = Y^-1 is unbounded, so there is no usable certificate')
    P = np.linalg.inv(Y)
    P = 0.5 * (P + P.T)
    K = W @ P
    if problem.points is not None:
        Ab, Bb = model.structure.matrices(problem.points.g)
        cert_alpha = certified_alpha(P, Ab + Bb @ K, model.sample_time)
    else:
        gal = problem.gal
        assert gal is not None
        cert_alpha = certified_alpha(np.kron(np.eye(gal.terms), P),
                                     galerkin_closed_loop(gal, K)[None], model.sample_time)
    if not cert_alpha > max(alpha * (1 - 1e-6), 0.0):
        return (f'the solution certifies decay rate {cert_alpha:.6g}, not the {alpha:g} asked '
                'for: P = Y^-1 is too ill-conditioned to be a certificate')
    return Y, W, P, K, cert_alpha


def _checks(model: UncertainModel, problem: Problem, solved: Solved, Y: FloatArray,
            P: FloatArray, K: FloatArray, budget: Budget, *, verify: bool, theorem: int,
            worst_case_reference: bool, samples: int, scenario_beta: float, zeta: int,
            resolve: Callable[[Problem, float], Solved] | None, no_support: str,
            notes: list[str]) -> tuple[dict[str, Any], dict[str, Any] | None, float | None]:
    """Return the verification of a design, its scenario bounds (MC) and its worst-case gap.

    Verification on the model's set and the LMI there, the scenario support count and
    the worst-case reference, within ``budget``; what it has no room for is named in
    ``verification['skipped']``.
    """
    att, alpha, method = solved.attempt, solved.alpha, problem.method
    sc = att.scaling
    skipped: dict[str, str] = {}
    verification: dict[str, Any] = {}
    if verify:
        vset = verification_set(model)
        try:
            verification = verify_gain(model, K, vset, budget)
            skipped.update(verification.pop('skipped', {}))
            lam, frac = _certificate_on_set(vset, sc, att.Yz, att.Wz, alpha, solved.lmi,
                                            budget)
            verification['lmi_max_eig_on_set'] = lam
            verification['lmi_holds_fraction'] = frac
        except BudgetError as exc:
            skipped['verification' if 'max_real_eig' not in verification else
                    'lmi_on_set'] = str(exc)
    verification['lmi_residual'] = att.program.sdp.max_eig(att.outcome.x)  # type: ignore
    verification['certificate_tol'] = CERTIFICATE_TOL
    verification['decay_rate_requested'] = alpha
    verification['scaling'] = sc.name
    verification['solver_log'] = list(att.log)
    verification['lmi'] = solved.lmi
    verification['objective'] = solved.objective if solved.lmi is Lmi.COST else None
    verification['trace_p'] = float(np.trace(P))
    scenario = None
    if method is Method.MC:
        verification['scenario_beta'] = scenario_beta
        verification['scenario_decision_variables'] = zeta
        support = None
        if resolve is not None:
            try:
                support = support_constraints(problem, solved, _within(budget, resolve))
            except BudgetError as exc:
                skipped['scenario_support'] = str(exc)
                no_support = f'stopped: {exc}'
        scenario = scenario_bounds(zeta, samples, scenario_beta, support, no_support)
    if notes:
        verification['warnings'] = notes

    gap = None
    if not worst_case_reference:
        verification['worst_case_reference'] = 'skipped (worst_case_reference is false)'
    elif method is not Method.WORST_CASE and theorem == 3 and model.bounded:
        if budget.left() <= 0:
            verification['worst_case_reference'] = (
                'skipped: no time was left of the time budget of the checks')
        else:
            gap, verification['worst_case_reference'] = _worst_case_gap(
                model, solved.objective, alpha, float(np.trace(Y)), float(np.trace(P)),
                time_limit=budget.left())
        if verification['worst_case_reference'].startswith('skipped: '):
            skipped['worst_case_reference'] = \
                verification['worst_case_reference'][len('skipped: '):]
    if skipped:
        verification['skipped'] = skipped
    return verification, scenario, gap
