"""The typed parts of a result: its blocks, verification, certified region, scenario, coverage.

Each is a :class:`~pc_robust_ros.core.record.Record`: the keys below are typed, any
other key is kept as it was written, and ``from_dict(d).to_dict() == d``. A key an
object lacks reads as None. The keys are those of ``pc-robust synthesize --json``,
of the synthesis node's ``~/report`` and of the run logs that carry it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from .names import Certificate, Lmi, Objective
from .record import (
    Record,
    boolean,
    choice_of,
    integer,
    key,
    mapping,
    number,
    record_of,
    records_of,
    sequence,
    text,
)

__all__ = ['Blocks', 'Verification', 'CertifiedRegion', 'Scenario', 'Coverage', 'FaceCost',
           'ComparedDesign']

_numbers = sequence(number, 'a list of numbers')
_texts = sequence(text, 'a list of strings')
_bounds = sequence(sequence(number, 'a [low, high] pair'), 'a list of [low, high] pairs')


@dataclass(frozen=True, kw_only=True)
class Blocks(Record):
    """The LMI's blocks (:func:`~pc_robust_ros.core.problem.blocks_info`).

    Attributes
    ----------
    count, sizes
        The point (or Galerkin) blocks: how many, and the size of each.
    shared
        The blocks every point shares, label -> size.
    lmi_size
        Rows of the LMI as the paper writes it: (N + 1)(2n + m) for PC, S(2n + m) for MC.
    points, hull_vertices, reduced, reduction
        The points before and after hull reduction, whether it was made, and how (or why not).
    basis_terms
        Terms of the PC basis (a Galerkin formulation).
    choice
        Why ``formulation: auto`` chose the formulation it did.
    """

    count: int | None = key(integer)
    sizes: tuple[int, ...] | None = key(sequence(integer, 'a list of integers'))
    shared: Mapping[str, int] | None = key(mapping(integer))
    lmi_size: int | None = key(integer)
    points: int | None = key(integer)
    hull_vertices: int | None = key(integer)
    reduced: bool | None = key(boolean)
    reduction: str | None = key(text)
    basis_terms: int | None = key(integer)
    choice: str | None = key(text)


@dataclass(frozen=True, kw_only=True)
class Verification(Record):
    """The checks made after a solve (:func:`~pc_robust_ros.core.verify.verify_gain` and more).

    Attributes
    ----------
    max_real_eig, max_spectral_radius
        The closed loop's largest real part of an eigenvalue on the verification set
        (continuous time), or its largest spectral radius (discrete time); the other None.
    argmax_delta
        The Δ where it is largest.
    robustly_stable, unstable_fraction
        Whether every plant of the set is stable, and the fraction that is not.
    verification_set
        The set checked (a grid, Gauss nodes or a seeded sample).
    expected_cost, expected_cost_method
        E[tr P_Δ(K)] and how it was computed.
    lmi_max_eig_on_set, lmi_holds_fraction
        The design's LMI on the verification set: its largest eigenvalue, and where it holds.
    lmi_residual
        Largest eigenvalue of the LMI solved, at the solution.
    bisection_solves, alpha_upper_bound
        Theorem 1: the solves of the bisection on the decay rate, and its upper end.
    certificate_tol, decay_rate_requested, scaling, solver_log, lmi, objective, trace_p
        How the synthesis was solved and what it certifies.
    scenario_beta, scenario_decision_variables
        Monte-Carlo designs: β and ζ of the scenario bound.
    warnings
        Notes of the posing (fallbacks).
    worst_case_reference
        ``computed``, or why the worst-case design was not compared with.
    lower_bound_trace_p, riccati_lmi_residual, gain_fit, ems_stabilising, theorem1_rho
        The PC lower-bound design: tr P̄, the Riccati LMI's residual, how K was fitted,
        and whether Theorem 1 certifies the fitted gain (with its ρ).
    skipped
        The checks that the time budget after the design had no room for
        (:mod:`~pc_robust_ros.core.budget`), each with why: ``verification``,
        ``expected_cost``, ``lmi_on_set``, ``scenario_support``, ``worst_case_reference``.
    design_time_s, certified_region_s, checks_time_s
        The design's time (pose, solve, certificate and certified region), the certified
        region's part of it, and the checks' time after it.
    """

    max_real_eig: float | None = key(number)
    max_spectral_radius: float | None = key(number)
    argmax_delta: tuple[float, ...] | None = key(_numbers)
    robustly_stable: bool | None = key(boolean)
    unstable_fraction: float | None = key(number)
    verification_set: str | None = key(text)
    expected_cost: float | None = key(number)
    expected_cost_method: str | None = key(text)
    lmi_max_eig_on_set: float | None = key(number)
    lmi_holds_fraction: float | None = key(number)
    lmi_residual: float | None = key(number)
    bisection_solves: int | None = key(integer)
    alpha_upper_bound: float | None = key(number)
    certificate_tol: float | None = key(number)
    decay_rate_requested: float | None = key(number)
    scaling: str | None = key(text)
    solver_log: tuple[str, ...] | None = key(_texts)
    lmi: Lmi | None = key(choice_of(Lmi))
    objective: Objective | None = key(choice_of(Objective))
    trace_p: float | None = key(number)
    scenario_beta: float | None = key(number)
    scenario_decision_variables: int | None = key(integer)
    warnings: tuple[str, ...] | None = key(_texts)
    worst_case_reference: str | None = key(text)
    lower_bound_trace_p: float | None = key(number)
    riccati_lmi_residual: float | None = key(number)
    gain_fit: str | None = key(text)
    ems_stabilising: bool | None = key(boolean)
    theorem1_rho: float | None = key(number)
    skipped: dict[str, str] | None = key(mapping(text))
    design_time_s: float | None = key(number)
    certified_region_s: float | None = key(number)
    checks_time_s: float | None = key(number)


@dataclass(frozen=True, kw_only=True)
class CertifiedRegion(Record):
    """Where a certificate holds (:func:`~pc_robust_ros.core.region.certified_region`).

    Attributes
    ----------
    kind
        ``interval``, ``box``, ``hull``, ``nodes`` (the Galerkin system only),
        ``support`` (everywhere) or ``sample`` (measured on a seeded sample).
    description, mass_method
        The set in words, and how its probability (the certified mass) was computed.
    bounds
        ``[low, high]`` per parameter, for an interval or box.
    mass_lower_bound, confidence, samples, robustly_stable_fraction
        A sampled certificate: the Clopper-Pearson lower bound on the mass at
        ``confidence``, the plants sampled, and the fraction of them that is stable.
    box_mass
        A coverage design with a sampled certificate: the mass of the box searched.
    """

    kind: str | None = key(text)
    description: str | None = key(text)
    bounds: tuple[tuple[float, ...], ...] | None = key(_bounds)
    mass_method: str | None = key(text)
    mass_lower_bound: float | None = key(number)
    confidence: float | None = key(number)
    samples: int | None = key(integer)
    robustly_stable_fraction: float | None = key(number)
    box_mass: float | None = key(number)


@dataclass(frozen=True, kw_only=True)
class Scenario(Record):
    """Both scenario bounds of a Monte-Carlo design (:func:`~.scenario.scenario_bounds`).

    Attributes
    ----------
    beta, samples, decision_variables
        The confidence parameter β, the samples S and the decision variables ζ.
    a_priori_epsilon, a_priori
        The a-priori bound (Campi & Garatti 2008), and its rule.
    support_constraints, support_candidates, support_count_exact, support_method
        The support constraints found (None: not counted), of how many candidates,
        whether the count is exact, and how it was made.
    a_posteriori_epsilon, a_posteriori
        The wait-and-judge bound (Campi & Garatti 2018), or why it was not computed.
    """

    beta: float | None = key(number)
    samples: int | None = key(integer)
    decision_variables: int | None = key(integer)
    a_priori_epsilon: float | None = key(number)
    a_priori: str | None = key(text)
    support_constraints: int | None = key(integer)
    support_candidates: int | None = key(integer)
    support_count_exact: bool | None = key(boolean)
    support_method: str | None = key(text)
    a_posteriori_epsilon: float | None = key(number)
    a_posteriori: str | None = key(text)


@dataclass(frozen=True, kw_only=True)
class FaceCost(Record):
    """The cost of one face of a coverage design's box: dJ per unit of tail probability.

    Attributes
    ----------
    parameter, face, position
        The parameter, ``lower`` or ``upper``, and where the face lies.
    tail_mass
        The probability beyond the face.
    d_objective_d_tail
        The objective's derivative with respect to that probability.
    at_support_end
        Whether the face lies at the end of a bounded support.
    """

    parameter: str | None = key(text)
    face: str | None = key(text)
    position: float | None = key(number)
    tail_mass: float | None = key(number)
    d_objective_d_tail: float | None = key(number)
    at_support_end: bool | None = key(boolean)


@dataclass(frozen=True, kw_only=True)
class ComparedDesign(Record):
    """A design a coverage design is compared with: the central box, PC, the worst case.

    Attributes
    ----------
    bounds, mass
        The central box and its probability.
    order, truncation, node_box_mass, node_box
        The PC design: its order and basis, and the box of its extreme Gauss nodes.
    status, certified_mass, how
        How that design ended, what it certifies and how it was solved.
    trace_y, trace_p
        Its objectives.
    reason
        Why there is no such design (then the figures are absent).
    """

    bounds: tuple[tuple[float, ...], ...] | None = key(_bounds)
    mass: float | None = key(number)
    order: int | None = key(integer)
    truncation: str | None = key(text)
    node_box_mass: float | None = key(number)
    node_box: tuple[tuple[float, ...], ...] | None = key(_bounds)
    status: str | None = key(text)
    certified_mass: float | None = key(number)
    how: str | None = key(text)
    trace_y: float | None = key(number)
    trace_p: float | None = key(number)
    reason: str | None = key(text)


@dataclass(frozen=True, kw_only=True)
class Coverage(Record):
    """What a coverage design found (:mod:`~pc_robust_ros.core.coverage`).

    Attributes
    ----------
    requested, confidence, met
        The coverage asked for, the confidence of a sampled mass, and whether it is met.
    certificate, mass_method, mass_lower_bound
        How the certificate covers the box (``vertices``, ``hull`` or ``sample``), how
        its mass was computed, and for a sampled one its lower bound at ``confidence``.
    box, box_mass
        The box found and its probability.
    objective, trace_y, trace_p
        The objective maximised, and both objectives at the box.
    solves, finite_difference_solves, search, box_growths
        The search: its solves, how it went, and how often the box grew.
    face_costs
        Each face's cost (:class:`FaceCost`).
    central_box, pc, worst_case
        The designs compared with (:class:`ComparedDesign`).
    """

    requested: float | None = key(number)
    confidence: float | None = key(number)
    met: bool | None = key(boolean)
    certificate: Certificate | None = key(choice_of(Certificate))
    box: tuple[tuple[float, ...], ...] | None = key(_bounds)
    box_mass: float | None = key(number)
    mass_method: str | None = key(text)
    objective: Objective | None = key(choice_of(Objective))
    trace_y: float | None = key(number)
    trace_p: float | None = key(number)
    solves: int | None = key(integer)
    finite_difference_solves: int | None = key(integer)
    search: str | None = key(text)
    box_growths: int | None = key(integer)
    face_costs: tuple[FaceCost, ...] | None = key(records_of(FaceCost))
    mass_lower_bound: float | None = key(number)
    central_box: ComparedDesign | None = key(record_of(ComparedDesign))
    pc: ComparedDesign | None = key(record_of(ComparedDesign))
    worst_case: ComparedDesign | None = key(record_of(ComparedDesign))
