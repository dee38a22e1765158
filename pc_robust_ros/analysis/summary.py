"""The summary of one design's run, as typed records: what ``compare.json`` holds per design.

:func:`~pc_robust_ros.analysis.comparison.analyze_run` computes each section and types it
once; the tables, the report and the plots read the attributes. Each section is a
:class:`~pc_robust_ros.core.record.Record`, so it writes the keys of ``compare.json`` in
their order (a key that a run does not give stays absent) and reads them back.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pc_robust_ros.core.names import Formulation, Method, Status
from pc_robust_ros.core.record import (
    Record,
    array,
    boolean,
    choice_of,
    integer,
    json_value,
    key,
    matrix,
    number,
    record_of,
    sequence,
    text,
)
from pc_robust_ros.core.result_parts import CertifiedRegion
from pc_robust_ros.runs.report import SynthesisReport

__all__ = ['Controller', 'Stability', 'MeanSquare', 'CertificateCheck', 'DecayFit',
           'CostSummary', 'SynthesisFigures', 'DesignSummary']


@dataclass(frozen=True, kw_only=True)
class Controller(Record):
    """How the gain ran.

    Attributes
    ----------
    label
        ``continuous``, or ``ZOH T=0.4 s`` for a gain sampled with zero-order hold.
    sample_time, design_sample_time
        The period it ran at (0: continuous), and its design's own (0: a continuous design).
    design
        ``continuous`` or ``discrete``: the kind of design.
    """

    label: str | None = key(text)
    sample_time: float | None = key(number)
    design_sample_time: float | None = key(number)
    design: str | None = key(text)


@dataclass(frozen=True, kw_only=True)
class Stability(Record):
    """The plants' stability, recomputed from the model, the logged Δ and the gain.

    Attributes
    ----------
    stable_fraction, stable_count
        The plants whose loop is stable.
    diverged_fraction, diverged_count, first_divergence_step
        The plants that diverged in the simulation, and the first step one did.
    max_real_eig
        Each plant's loop exponent (``max Re λ``, or ``ln ρ / T`` for a sampled loop).
    max_real_eig_max, max_real_eig_min, max_real_eig_p50
        Their spread.
    method
        How stability was judged.
    """

    stable_fraction: float | None = key(number)
    stable_count: int | None = key(integer)
    diverged_fraction: float | None = key(number)
    diverged_count: int | None = key(integer)
    first_divergence_step: int | None = key(integer)
    max_real_eig: np.ndarray | None = key(array)
    max_real_eig_max: float | None = key(number)
    max_real_eig_min: float | None = key(number)
    max_real_eig_p50: float | None = key(number)
    method: str | None = key(text)


@dataclass(frozen=True, kw_only=True)
class MeanSquare(Record):
    """E‖x‖² over time, against the simulator's own ``mean_square`` topic.

    Attributes
    ----------
    t, value
        Times and E‖x‖² at them.
    initial, final
        E‖x0‖² (None without the initial states) and the last value.
    logged_max_rel_diff, logged_count
        The largest relative difference to the logged topic, and its length.
    """

    t: np.ndarray | None = key(array)
    value: np.ndarray | None = key(array)
    initial: float | None = key(number)
    final: float | None = key(number)
    logged_max_rel_diff: float | None = key(number)
    logged_count: int | None = key(integer)


@dataclass(frozen=True, kw_only=True)
class CertificateCheck(Record):
    """The report's certificate checked on the plants of the run (:mod:`.certificate`).

    Attributes
    ----------
    alpha, certified_region, certified_mass
        The certificate's decay rate, region and mass, from the report.
    kappa, p_eig_min, p_eig_max
        κ(P) = λ_max(P)/λ_min(P) and its eigenvalues.
    sample_time
        The period the loop was checked at (0: continuous).
    bound_max_ratio_all, bound_holds_all
        The largest E‖x‖²/bound over all plants, and whether the bound holds for them.
    plant_decay_rate_min, covered_fraction
        The slowest plant's decay rate under P, and the plants that satisfy the inequality.
    in_region_from, in_region_fraction
        How membership in the region was decided, and the plants in it.
    bound_max_ratio_covered, bound_holds_covered
        The same bound over the covered plants only.
    statement
        All of it in one sentence.
    """

    alpha: float | None = key(number)
    certified_region: CertifiedRegion | None = key(record_of(CertifiedRegion))
    certified_mass: float | None = key(number)
    kappa: float | None = key(number)
    p_eig_min: float | None = key(number)
    p_eig_max: float | None = key(number)
    sample_time: float | None = key(number)
    bound_max_ratio_all: float | None = key(number)
    bound_holds_all: bool | None = key(boolean)
    plant_decay_rate_min: float | None = key(number)
    covered_fraction: float | None = key(number)
    in_region_from: str | None = key(text)
    in_region_fraction: float | None = key(number)
    bound_max_ratio_covered: float | None = key(number)
    bound_holds_covered: bool | None = key(boolean)
    statement: str | None = key(text)


@dataclass(frozen=True, kw_only=True)
class DecayFit(Record):
    """The decay rate of E‖x‖² fitted on the tail of the horizon (:func:`.fit_decay_rate`).

    Attributes
    ----------
    rate, intercept, rms_residual
        ``log E‖x‖² ≈ intercept − rate t`` by least squares (rate None: too few points).
    t_start, t_end, points, tail
        The window fitted.
    certified_alpha, exceeds_alpha
        The certificate's α, and whether the fitted rate reaches it.
    slowest_plant_rate
        2 |max Re λ| of the slowest plant, the rate the mean tends to.
    """

    rate: float | None = key(number)
    intercept: float | None = key(number)
    t_start: float | None = key(number)
    t_end: float | None = key(number)
    points: int | None = key(integer)
    rms_residual: float | None = key(number)
    tail: float | None = key(number)
    certified_alpha: float | None = key(number)
    exceeds_alpha: bool | None = key(boolean)
    slowest_plant_rate: float | None = key(number)


@dataclass(frozen=True, kw_only=True)
class CostSummary(Record):
    """The plants' cost over the logged horizon, and its infinite-horizon references.

    Attributes
    ----------
    horizon_s, from_t0
        The horizon, and whether the integral starts at t = 0.
    mean, std, mean_finite, p50, p95, p99, worst, worst_plant, infinite_count
        The spread of the per-plant costs (:func:`.stats`).
    per_plant
        Each plant's cost (inf: diverged).
    lyapunov_mean, lyapunov_per_plant
        The infinite-horizon cost x0ᵀP_Δx0 of the same plants.
    expected_cost_report
        The report's E[tr P_Δ(K)].
    note
        How each figure was computed.
    """

    horizon_s: float | None = key(number)
    from_t0: bool | None = key(boolean)
    mean: float | None = key(number)
    std: float | None = key(number)
    mean_finite: float | None = key(number)
    p50: float | None = key(number)
    p95: float | None = key(number)
    p99: float | None = key(number)
    worst: float | None = key(number)
    worst_plant: int | None = key(integer)
    infinite_count: int | None = key(integer)
    per_plant: np.ndarray | None = key(array)
    lyapunov_mean: float | None = key(number)
    lyapunov_per_plant: np.ndarray | None = key(array)
    expected_cost_report: float | None = key(number)
    note: str | None = key(text)


@dataclass(frozen=True, kw_only=True)
class SynthesisFigures(Record):
    """The synthesis figures of a run's report: one row of the Synthesis table.

    The one flattening of a report into figures: ``compare.json`` writes it as a
    design's ``synthesis``, the tables and plots read its attributes.

    Attributes
    ----------
    method, order, samples, seed, status, solver, formulation
        How the design was posed and solved.
    trace_y, p_norm, alpha, solve_time_s, wall_time_s, n_variables
        Its figures (``wall_time_s``: the node's).
    lmi_size, block_count, points, hull_vertices
        The LMI: rows as the paper writes it, blocks, points before and after reduction.
    certified_mass, certified_region, scenario_epsilon, worst_case_gap
        What it certifies.
    expected_cost, expected_cost_method, robustly_stable, verified_max_real_eig,
    verification_set
        Its verification.
    node, model_hash, sample_time, rho
        Where it came from, and for a discrete-time design its period and decay factor.
    """

    method: Method | None = key(choice_of(Method))
    order: int | None = key(integer)
    samples: int | None = key(integer)
    seed: int | None = key(integer)
    status: Status | None = key(choice_of(Status))
    solver: str | None = key(text)
    formulation: Formulation | None = key(choice_of(Formulation))
    trace_y: float | None = key(number)
    p_norm: float | None = key(number)
    alpha: float | None = key(number)
    solve_time_s: float | None = key(number)
    wall_time_s: float | None = key(number)
    n_variables: int | None = key(integer)
    lmi_size: int | None = key(integer)
    block_count: int | None = key(integer)
    points: int | None = key(integer)
    hull_vertices: int | None = key(integer)
    certified_mass: float | None = key(number)
    certified_region: CertifiedRegion | None = key(record_of(CertifiedRegion))
    scenario_epsilon: float | None = key(number)
    worst_case_gap: float | None = key(number)
    expected_cost: float | None = key(number)
    expected_cost_method: str | None = key(text)
    robustly_stable: bool | None = key(boolean)
    verified_max_real_eig: float | None = key(number)
    verification_set: str | None = key(text)
    node: str | None = key(text)
    model_hash: str | None = key(text)
    sample_time: float | None = key(number)
    rho: float | None = key(number)

    @classmethod
    def of(cls, report: SynthesisReport | None) -> SynthesisFigures | None:
        """Return the figures of a report, or None when there is no report (or it is empty)."""
        if not report:
            return None
        r = report.result
        b, v = r.blocks, r.verification
        return cls(
            method=r.method, order=r.order, samples=r.samples, seed=r.seed, status=r.status,
            solver=r.solver, formulation=r.formulation, trace_y=r.trace_y, p_norm=r.p_norm,
            alpha=r.alpha, solve_time_s=r.solve_time_s, wall_time_s=report.wall_time_s,
            n_variables=r.n_variables, lmi_size=b.lmi_size, block_count=b.count,
            points=b.points, hull_vertices=b.hull_vertices, certified_mass=r.certified_mass,
            certified_region=r.certified_region if 'certified_region' in r.written_keys()
            else None,
            scenario_epsilon=r.scenario_epsilon, worst_case_gap=r.worst_case_gap,
            expected_cost=v.expected_cost, expected_cost_method=v.expected_cost_method,
            robustly_stable=v.robustly_stable, verified_max_real_eig=v.max_real_eig,
            verification_set=v.verification_set, node=report.node,
            model_hash=report.model_hash, sample_time=r.sample_time, rho=r.rho)


@dataclass(frozen=True, kw_only=True)
class DesignSummary(Record):
    """Everything ``pc-robust compare`` finds for one design's run.

    Attributes
    ----------
    label, design, run_id, path, mcap, node, model_hash
        The design's display name, the run's names, and where it was read from.
    samples, dt, steps_expected, steps_read, horizon_s, truncated
        The run's size, and whether it is cut off.
    x0_mode, seed, gain_topic, report_topic, has_report
        From the run's ``run_info``.
    K
        The gain simulated.
    controller, stability, mean_square, certificate, decay, cost, synthesis
        The sections (None where the run lacks what a section needs).
    warnings
        What reading and analysis noticed.
    """

    label: str | None = key(text)
    design: Any = key(json_value)
    run_id: Any = key(json_value)
    path: str | None = key(text)
    mcap: str | None = key(text)
    node: str | None = key(text)
    model_hash: Any = key(json_value)
    samples: int | None = key(integer)
    dt: float | None = key(number)
    steps_expected: int | None = key(integer)
    steps_read: int | None = key(integer)
    horizon_s: float | None = key(number)
    truncated: bool | None = key(boolean)
    x0_mode: Any = key(json_value)
    seed: Any = key(json_value)
    gain_topic: Any = key(json_value)
    report_topic: Any = key(json_value)
    has_report: bool | None = key(boolean)
    K: np.ndarray | None = key(matrix)
    controller: Controller | None = key(record_of(Controller))
    stability: Stability | None = key(record_of(Stability))
    mean_square: MeanSquare | None = key(record_of(MeanSquare))
    certificate: CertificateCheck | None = key(record_of(CertificateCheck))
    decay: DecayFit | None = key(record_of(DecayFit))
    cost: CostSummary | None = key(record_of(CostSummary))
    synthesis: SynthesisFigures | None = key(record_of(SynthesisFigures))
    warnings: tuple[str, ...] | None = key(sequence(text, 'a list of strings'))
