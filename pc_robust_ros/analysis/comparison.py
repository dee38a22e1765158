"""Compare the simulated runs of several designs: stability, E‖x‖² and its bound, cost.

Per design, :func:`compare` reports

- the fraction of sample plants whose closed loop ``A(Δ_s) + B(Δ_s) K`` is
  stable, recomputed from the model in the run's metadata, the logged Δ_s and the
  gain (not taken from the simulator), and the fraction that diverged in the
  simulation (a diverged plant's state is frozen by the simulator);
- ``E‖x‖²`` over time (the mean over the plants, ``x0`` at ``t = 0``) with the
  bound ``κ(P) E‖x0‖² e^(−αt)`` of the certificate
  (:mod:`~pc_robust_ros.analysis.certificate`);
- the cost ``∫ xᵀQx + uᵀRu dt`` of every plant over the logged horizon
  (trapezoid rule), its mean and quantiles, against the infinite-horizon cost of
  the same plants from their Lyapunov equations (``x0ᵀ P_Δ x0``) and the report's
  ``E[tr P_Δ(K)]``;
- the decay rate of ``E‖x‖²`` fitted by least squares on ``log E‖x‖²`` over the
  last part of the horizon, against the certified α;
- the synthesis figures of the report (method, tr Y, ‖P‖, solve time, LMI size,
  certified mass, scenario ε, worst-case gap).

Each run is judged as the controller it ran: ``continuous`` (``u = K x(t)``) or
sampled with zero-order hold at period T (``ZOH T=0.4 s``, from the run's
``controller_sample_time``). For a sampled run, stability is that of the sampled
loop, ``ln ρ(Φ_T + Γ_T K) / T < 0``; the infinite-horizon cost is the sampled
loop's; the certificate is checked on the sampled loop at the samples. So a
continuous design run at a slow sample time shows what sampling does to it, beside
the discrete design for that period.

A run that is cut off or corrupt gives partial results and warnings; a path that
holds no run raises :class:`~pc_robust_ros.analysis.run_data.CompareError`.

Examples
--------
>>> comp = compare(['runs/2025_01_01-12_00_00_pc_order5',
...                 'runs/2025_01_01-12_00_05_mc_S200_seed0'])
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pc_robust_ros.core.cost import cost_integral
from pc_robust_ros.core.errors import PcRobustError
from pc_robust_ros.core.record import to_jsonable
from pc_robust_ros.core.result import design_name
from pc_robust_ros.params import SIM_SETTINGS
from pc_robust_ros.runs.report import SynthesisReport
from pc_robust_ros.runs.simulation import controller_label

from .certificate import check_certificate
from .metrics import (
    DEFAULT_TAIL,
    diverged_plants,
    fit_decay_rate,
    loop_exponents,
    lyapunov_costs,
    quantile,
    sampled_lyapunov_costs,
    stats,
)
from .run_data import CompareError, RunData, read_run
from .summary import (
    CertificateCheck,
    Controller,
    CostSummary,
    DecayFit,
    DesignSummary,
    MeanSquare,
    Stability,
    SynthesisFigures,
)

__all__ = ['DesignResult', 'Comparison', 'analyze_run', 'compare', 'design_label']

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


#: The simulator's divergence threshold (a multiple of ‖x0‖) when the run does not say.
DEFAULT_DIVERGENCE = next(s.default for s in SIM_SETTINGS if s.name == 'divergence')


#: Largest relative difference tolerated between E‖x‖² recomputed and the logged one.
MEAN_SQUARE_RTOL = 1e-9


def design_label(info: Mapping[str, Any], report: SynthesisReport | None,
                 fallback: str = 'design') -> str:
    """Return a design's display name: from the report, else ``run_info['design']``."""
    name = design_name(None if report is None else report.result)
    if name is not None:
        return name
    design = info.get('design')
    return str(design) if design else fallback


@dataclass(frozen=True)
class DesignResult:
    """The comparison figures of one design (one run) and the arrays behind the plots.

    Attributes
    ----------
    label
        The design's display name.
    data
        The run as read.
    t, mean_square
        Times and ``E‖x‖²`` (mean over the plants) at them.
    bound
        ``κ(P) E‖x0‖² e^(−αt)`` at ``t``, when the report holds P and α.
    cost
        Each plant's ``∫ xᵀQx + uᵀRu dt`` over the logged horizon (inf: diverged).
    max_real_eig
        Each plant's ``max Re eig(A(Δ_s) + B(Δ_s)K)``; for a sampled run, the
        sampled loop's ``ln ρ(Φ_T + Γ_T K) / T``.
    diverged
        Which plants diverged in the simulation.
    in_region
        Which plants' Δ lie in the report's certified region (None: unknown).
    covered
        Which plants satisfy the decay inequality of the certificate (P, α).
    summary
        Everything found, typed (:class:`~.summary.DesignSummary`; as JSON values in
        :meth:`Comparison.to_dict`).
    """

    label: str
    data: RunData
    t: FloatArray | None
    mean_square: FloatArray | None
    bound: FloatArray | None
    cost: FloatArray | None
    max_real_eig: FloatArray | None
    diverged: BoolArray | None
    in_region: BoolArray | None
    covered: BoolArray | None
    summary: DesignSummary

    @property
    def warnings(self) -> tuple[str, ...]:
        """Return the design's warnings (reading and analysis)."""
        return self.summary.warnings or ()


def analyze_run(data: RunData, *, tail: float = DEFAULT_TAIL, label: str | None = None
                ) -> DesignResult:
    """Compute the comparison figures of one run (see the module docstring).

    Parameters
    ----------
    data
        The run, from :func:`read_run`.
    tail
        Fraction of the horizon (its end) on which the decay rate is fitted.
    label
        Display name; default :func:`design_label`.

    Returns
    -------
    DesignResult
    """
    warnings = list(data.warnings)
    label = label or design_label(data.info, data.report, data.path.name)
    mre = _loop_exponents(data, warnings)
    diverged, div_step = _diverged(data)
    stability = _stability(data.sample_time, mre, diverged, div_step)
    ms, mean_square = _mean_square(data, warnings)
    cert, bound, in_region, covered = _certificate(data, ms, warnings)
    decay = _decay(data.t, ms, tail, cert, mre)
    synthesis = SynthesisFigures.of(data.report)
    cost, cost_summary = _cost(data, diverged, synthesis, warnings)
    summary = DesignSummary(
        **_run_summary(data, label), stability=stability, mean_square=mean_square,
        certificate=cert, decay=decay, cost=cost_summary, synthesis=synthesis,
        warnings=tuple(dict.fromkeys(warnings)))
    return DesignResult(label, data, data.t, ms, bound, cost, mre, diverged, in_region, covered,
                        summary)


def _run_summary(data: RunData, label: str) -> dict[str, Any]:
    """Return what the run is: its names, sizes, steps, gain and controller."""
    return {
        'label': label, 'design': data.info.get('design'), 'run_id': data.info.get('run_id'),
        'path': str(data.path), 'mcap': str(data.mcap_path) if data.mcap_path else None,
        'node': data.node, 'model_hash': data.model_hash, 'samples': data.samples,
        'dt': data.dt, 'steps_expected': data.steps, 'steps_read': data.steps_read,
        'horizon_s': float(data.t[-1]) if data.t is not None and len(data.t) else None,
        'truncated': data.truncated, 'x0_mode': data.info.get('x0_mode'),
        'seed': data.info.get('seed'), 'gain_topic': data.info.get('gain_topic'),
        'report_topic': data.info.get('report_topic'), 'has_report': data.report is not None,
        'K': data.K,
        'controller': Controller(label=controller_label(data.sample_time),
                                 sample_time=data.sample_time,
                                 design_sample_time=data.design_sample_time,
                                 design='discrete' if data.design_sample_time else 'continuous'),
    }


def _loop_exponents(data: RunData, warnings: list[str]) -> FloatArray | None:
    """Return each plant's loop exponent, from the model, the logged Δ and the gain.

    Theorem-free ground truth: ``max Re eig(A(Δ_s) + B(Δ_s) K)``, or for a sampled
    run ``ln ρ(Φ_T + Γ_T K) / T``.
    """
    if data.model is None or data.K is None or data.deltas is None:
        return None
    try:
        return loop_exponents(data.model, data.K, data.deltas, data.sample_time)
    except PcRobustError as exc:
        warnings.append(f'the closed loops cannot be formed: {exc}')
        return None


def _diverged(data: RunData) -> tuple[BoolArray | None, Any]:
    """Return which plants diverged in the simulation, and the step each did (-1: never)."""
    if data.x is None:
        return None, None
    factor = data.info.get('divergence')
    if isinstance(factor, bool) or not isinstance(factor, (int, float)) or factor <= 1:
        factor = DEFAULT_DIVERGENCE
    return diverged_plants(data.x, data.x0, float(factor))


def _stability(T: float, mre: FloatArray | None, diverged: BoolArray | None, div_step: Any
               ) -> Stability:
    """Return the stable and diverged fractions and the spread of the loop exponents."""
    return Stability(
        stable_fraction=float(np.mean(mre < 0)) if mre is not None else None,
        stable_count=int(np.sum(mre < 0)) if mre is not None else None,
        diverged_fraction=float(diverged.mean()) if diverged is not None else None,
        diverged_count=int(diverged.sum()) if diverged is not None else None,
        first_divergence_step=(int(div_step[div_step >= 0].min())
                               if div_step is not None and (div_step >= 0).any() else None),
        max_real_eig=mre,
        max_real_eig_max=float(mre.max()) if mre is not None else None,
        max_real_eig_min=float(mre.min()) if mre is not None else None,
        max_real_eig_p50=quantile(mre, 0.5) if mre is not None else None,
        method=('max Re eig(A(Δ_s) + B(Δ_s) K) < 0' if not T else
                f'ln ρ(Φ_T + Γ_T K) / T < 0, the loop sampled with zero-order hold at '
                f'T = {T:g} s') + ', from the model record, the logged Δ draws and the gain')


def _mean_square(data: RunData, warnings: list[str]
                 ) -> tuple[FloatArray | None, MeanSquare | None]:
    """Return E‖x‖² over time, checked against the simulator's own mean_square topic."""
    X, X0 = data.x, data.x0
    if X is None:
        return None, None
    ms = np.einsum('tsi,tsi->t', X, X) / X.shape[1]
    logged = data.logged_mean_square
    diff = None
    if logged is not None:
        own = ms[1:] if X0 is not None else ms
        k = min(len(own), len(logged))
        if k:
            diff = float(np.max(np.abs(own[:k] - logged[:k])
                                / np.maximum(np.abs(logged[:k]), 1e-300)))
            if diff > MEAN_SQUARE_RTOL:
                warnings.append(f'E‖x‖² from the states differs from the logged '
                                f'mean_square by {diff:.3g} (relative)')
    return ms, MeanSquare(t=data.t, value=ms,
                          initial=float(ms[0]) if X0 is not None else None,
                          final=float(ms[-1]), logged_max_rel_diff=diff,
                          logged_count=None if logged is None else len(logged))


def _certificate(data: RunData, ms: FloatArray | None, warnings: list[str]
                 ) -> tuple[CertificateCheck | None, FloatArray | None, BoolArray | None,
                            BoolArray | None]:
    """Return the certificate's figures, its bound κ(P) E‖x0‖² e^(−αt), and the plants it covers."""
    report = data.report
    if report is None:
        return None, None, None, None
    if report.result.P is None or report.result.alpha is None:
        warnings.append('the report holds no P and α (the synthesis failed?): no bound')
        return None, None, None, None
    try:
        return check_certificate(data, report.result, data.t, ms, warnings)
    except (ValueError, TypeError, KeyError, np.linalg.LinAlgError) as exc:
        warnings.append(f'the report\'s certificate is malformed ({exc}): no bound')
        return None, None, None, None


def _decay(t: FloatArray | None, ms: FloatArray | None, tail: float,
           cert: CertificateCheck | None, mre: FloatArray | None) -> DecayFit | None:
    """Return the decay rate of E‖x‖² fitted on the tail, against the certified α."""
    if ms is None or t is None:
        return None
    fit = fit_decay_rate(t, ms, tail)
    if cert is not None and fit['rate'] is not None:
        fit['certified_alpha'] = cert.alpha
        fit['exceeds_alpha'] = bool(fit['rate'] >= cert.alpha)
    if mre is not None:
        # As t -> infinity the mean is dominated by the slowest plant: rate 2 |max Re λ|.
        fit['slowest_plant_rate'] = float(-2 * mre.max())
    return DecayFit.from_dict(fit)


def _cost(data: RunData, diverged: BoolArray | None, synthesis: SynthesisFigures | None,
          warnings: list[str]) -> tuple[FloatArray | None, CostSummary | None]:
    """Return each plant's cost over the logged horizon, and its summary and references."""
    model, K, D, X0, X, t, T = (data.model, data.K, data.deltas, data.x0, data.x, data.t,
                                data.sample_time)
    cost = None
    if X is not None and model is not None and len(t) > 1 and X.shape[2] == model.n:
        if data.u is not None and data.u.shape[2] == model.m:
            cost = cost_integral(t, X, data.u, model.Q, model.R, diverged=diverged,
                                 held=T > 0)
        else:
            warnings.append('the inputs do not match the model: no cost')
    if cost is None:
        return None, None
    out: dict[str, Any] = {'horizon_s': float(t[-1]), 'from_t0': X0 is not None,
                           **stats(cost), 'per_plant': cost}
    if X0 is None:
        warnings.append('initial states missing: the cost integral starts at k = 1')
    if model is not None and K is not None and D is not None and X0 is not None:
        try:
            lyap = (sampled_lyapunov_costs(model, K, D, X0, T) if T else
                    lyapunov_costs(model, K, D, X0))
        except (PcRobustError, np.linalg.LinAlgError) as exc:
            warnings.append(f'no infinite-horizon cost: {exc}')
        else:
            out['lyapunov_mean'] = float(lyap.mean()) if np.isfinite(lyap).all() else math.inf
            out['lyapunov_per_plant'] = lyap
    out['expected_cost_report'] = None if synthesis is None else synthesis.expected_cost
    out['note'] = (
        'cost: trapezoid rule over the logged steps'
        + ('; the held input\'s part exact (left rectangles)' if T else '')
        + '; lyapunov_mean: the mean of x0ᵀP_Δx0 '
        'over the same plants (the infinite-horizon cost'
        + (f' of the loop sampled at T = {T:g} s, input held' if T else '') + '); '
        'expected_cost_report: E[tr P_Δ(K)] of the report, equal to E[x0ᵀP_Δx0] when '
        'E[x0x0ᵀ] = I')
    return cost, CostSummary.from_dict(out)


@dataclass(frozen=True)
class Comparison:
    """The designs compared, and what holds across them.

    Attributes
    ----------
    designs
        One :class:`DesignResult` per run, in the order given.
    common_random_numbers
        Whether every run simulated the same model on the same Δ draws and initial
        states (None when a run lacks them).
    model_hashes
        The distinct model hashes of the runs.
    warnings
        Comparison-wide warnings (per-design ones are in each design's summary).
    tail
        The fraction of the horizon the decay rates are fitted on.
    """

    designs: tuple[DesignResult, ...]
    common_random_numbers: bool | None
    model_hashes: tuple[str, ...]
    warnings: tuple[str, ...]
    tail: float

    def all_warnings(self) -> list[str]:
        """Return every warning, the per-design ones prefixed with the design's label."""
        out = list(self.warnings)
        for d in self.designs:
            out.extend(f'{d.label}: {w}' for w in d.warnings)
        return out

    def to_dict(self) -> dict[str, Any]:
        """Return the whole comparison as plain JSON values (non-finite numbers: None).

        Keys: ``model_hashes``, ``common_random_numbers``, ``tail``, ``warnings`` (all,
        prefixed), ``designs`` (per design: ``label``, ``design``, ``run_id``, ``path``,
        ``mcap``, ``node``, ``model_hash``, ``samples``, ``dt``, ``steps_expected``,
        ``steps_read``, ``horizon_s``, ``truncated``, ``x0_mode``, ``seed``, ``K``,
        ``controller`` (``label``, ``sample_time``, ``design_sample_time``, ``design``),
        ``stability``, ``mean_square``, ``certificate`` (with ``bound``), ``decay``,
        ``cost``, ``synthesis``, ``warnings``).
        """
        designs = []
        for d in self.designs:
            s = d.summary.to_dict()
            if d.summary.certificate is not None:
                s['certificate'] = {**s['certificate'], 'bound': d.bound}
            designs.append(s)
        return to_jsonable({
            'model_hashes': list(self.model_hashes),
            'common_random_numbers': self.common_random_numbers,
            'tail': self.tail,
            'warnings': self.all_warnings(),
            'designs': designs,
        })


def compare(paths: Iterable[str | os.PathLike[str]], *, tail: float = DEFAULT_TAIL
            ) -> Comparison:
    """Read and compare the runs of several designs (one run per design).

    Parameters
    ----------
    paths
        Run directories or ``.mcap`` files.
    tail
        Fraction of the horizon (its end) on which each decay rate is fitted.

    Returns
    -------
    Comparison

    Raises
    ------
    CompareError
        If a path holds no run (see :func:`read_run`) or none is given.
    ValueError
        If ``tail`` is not in (0, 1].
    """
    if not 0 < tail <= 1:
        raise CompareError(f'--tail must be in (0, 1], got {tail!r}')
    runs = [read_run(p) for p in paths]
    if not runs:
        raise CompareError('no runs given')
    labels = [design_label(r.info, r.report, r.path.name) for r in runs]
    # A continuous design run as a sampled controller is named as such (the controller
    # column gives its period).
    labels = [f'{lab} sampled'
              if r.sample_time and not r.design_sample_time else lab
              for lab, r in zip(labels, runs, strict=True)]
    # The same design twice (two runs of one gain): number them in the order given.
    count: dict[str, int] = {}
    for lab in labels:
        count[lab] = count.get(lab, 0) + 1
    nth: dict[str, int] = {}
    for i, lab in enumerate(labels):
        if count[lab] > 1:
            nth[lab] = nth.get(lab, 0) + 1
            labels[i] = f'{lab} #{nth[lab]}'
    designs = tuple(analyze_run(r, tail=tail, label=lab)
                    for r, lab in zip(runs, labels, strict=True))
    warnings: list[str] = []
    hashes = tuple(dict.fromkeys(r.model_hash for r in runs if r.model_hash))
    crn: bool | None = True
    if len(hashes) > 1:
        warnings.append(f'the runs simulate different models ({", ".join(hashes)}): the '
                        'comparison is not on common random numbers')
        crn = False
    ref = runs[0]
    for r, lab in zip(runs[1:], labels[1:], strict=True):
        if r.deltas is None or r.x0 is None or ref.deltas is None or ref.x0 is None:
            crn = None if crn else crn
            continue
        if r.deltas.shape != ref.deltas.shape or not np.array_equal(r.deltas, ref.deltas):
            warnings.append(f'{lab} has other plant draws (Δ) than {labels[0]}: the comparison '
                            'is not on common random numbers')
            crn = False
        elif r.x0.shape != ref.x0.shape or not np.array_equal(r.x0, ref.x0):
            warnings.append(f'{lab} starts from other initial states than {labels[0]}: the '
                            'comparison is not on common random numbers')
            crn = False
    if len(runs) < 2:
        crn = None
    horizons = {round(d.summary.horizon_s, 9) for d in designs
                if d.summary.horizon_s is not None}
    if len(horizons) > 1:
        warnings.append(f'the horizons differ ({", ".join(f"{h:g} s" for h in sorted(horizons))})'
                        ': the costs are over different times')
    dts = {r.dt for r in runs if r.dt is not None}
    if len(dts) > 1:
        warnings.append(f'the steps differ ({", ".join(f"{h:g}" for h in sorted(dts))} s)')
    return Comparison(designs, crn, hashes, tuple(warnings), tail)
