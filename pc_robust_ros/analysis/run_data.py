"""Reading one simulator run back: its gain, report, model, draws and trajectories.

A run of the simulator node holds, for one gain, the trajectories of S sample
plants (``<node>/states``, ``<node>/inputs``, one message per step k = 1..N), the
plants' parameter draws Δ_s (``<node>/samples``), their initial states
(``<node>/initial_state``), the gain received and, when the design node latched
one, its synthesis report (the layout: :mod:`pc_robust_ros.runs.simulation`).
:func:`read_run` reads and checks all of it; what is missing or inconsistent
becomes a warning, and a run cut off by a crash is read up to its damage. The
controller the gain was run as, continuous or sampled with zero-order hold at
period T, is ``run_info['controller_sample_time']`` (absent: continuous).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pc_robust_ros.core.errors import PcRobustError, ResultError
from pc_robust_ros.core.model import UncertainModel
from pc_robust_ros.params import ConfigError, model_from_parameters
from pc_robust_ros.runs import RunLogError, RunReader
from pc_robust_ros.runs.report import SynthesisReport
from pc_robust_ros.runs.schema import (
    FLOAT64,
    FLOAT64_MULTIARRAY,
    GAIN_LABELS,
    INPUT_LABELS,
    METADATA_FILE,
    SAMPLE_LABELS,
    STATE_LABELS,
    STRING,
)
from pc_robust_ros.runs.simulation import report_topic

__all__ = ['CompareError', 'RunData', 'read_run']

FloatArray = NDArray[np.float64]


class CompareError(PcRobustError, ValueError):
    """A path that does not hold a simulator run (missing, not MCAP, no run topics)."""


@dataclass(frozen=True)
class RunData:
    """What one simulator run holds, read and checked; fields are None when it lacks them.

    Attributes
    ----------
    path
        The run directory or ``.mcap`` file given.
    mcap_path
        The MCAP file read (None when the run could not be read at all).
    node
        The simulator's fully qualified name, e.g. ``/f16_sim`` (from its topics).
    info
        The run's ``run_info`` JSON (or the ``run`` metadata record when it is lost).
    report
        The synthesis report logged with the gain, when there is one (read once).
    model
        The model rebuilt from the ``model`` metadata record.
    model_hash
        The model's hash (recorded, or of the rebuilt model).
    K
        The gain, ``m x n``.
    deltas
        The plants' parameter draws, ``(S, d)``.
    x0
        The plants' initial states, ``(S, n)``.
    dt
        The step, in seconds.
    steps
        The steps the run was to take (``run_info['steps']``).
    t
        Times of the rows of ``x``: ``k dt`` from ``t = 0`` (``x0``) on.
    x, u
        States ``(T, S, n)`` and inputs ``(T, S, m)`` at ``t``.
    logged_mean_square
        The simulator's ``mean_square`` topic at ``t[1:]`` (its own length).
    truncated
        Whether the file is cut off or corrupt (then it was read up to the damage).
    warnings
        What reading noticed.
    sample_time
        The controller sample time the run used, in seconds: 0 for ``u = K x(t)``,
        T > 0 for ``u = K x(jT)`` held over ``[jT, (j+1)T)``.
    design_sample_time
        The design's own sample time (its report's ``sample_time``): > 0 for a
        discrete-time design.
    """

    path: Path
    mcap_path: Path | None
    node: str | None
    info: dict[str, Any]
    report: SynthesisReport | None
    model: UncertainModel | None
    model_hash: str | None
    K: FloatArray | None
    deltas: FloatArray | None
    x0: FloatArray | None
    dt: float | None
    steps: int | None
    t: FloatArray | None
    x: FloatArray | None
    u: FloatArray | None
    logged_mean_square: FloatArray | None
    truncated: bool
    warnings: tuple[str, ...]
    sample_time: float = 0.0
    design_sample_time: float = 0.0

    @property
    def samples(self) -> int | None:
        """Return the number of sample plants S, when known."""
        for arr in (self.deltas, self.x0):
            if arr is not None:
                return int(arr.shape[0])
        if self.x is not None:
            return int(self.x.shape[1])
        s = self.info.get('samples')
        return int(s) if isinstance(s, int) else None

    @property
    def steps_read(self) -> int:
        """Return the number of steps whose states were read (k = 1..steps_read)."""
        if self.t is None or self.dt is None or not len(self.t):
            return 0
        return int(round(self.t[-1] / self.dt))


def _open(path: Path) -> RunReader:
    """Open a run; a corrupt file is read up to its damage (the reader says where)."""
    try:
        return RunReader(path, salvage=True)
    except RunLogError as exc:
        raise CompareError(f'not a run: {exc}') from None


def _json_or_text(text: str) -> Any:
    try:
        return json.loads(text)
    except ValueError:
        return text


def _model_from_metadata(record: Mapping[str, str], warnings: list[str]
                         ) -> tuple[UncertainModel | None, str | None]:
    """Rebuild the model of a run from its ``model`` metadata record (JSON values)."""
    recorded = record.get('hash') or None
    params: dict[str, Any] = {}
    for k, v in record.items():
        if k.startswith('model.'):
            # model_metadata() writes strings as they are and everything else as JSON.
            params[k] = v if k == 'model.description' else _json_or_text(v)
    if not params:
        warnings.append('the run has no model record: stability, cost and the certificate '
                        'check need the model')
        return None, recorded
    try:
        model = model_from_parameters(params)
    except ConfigError as exc:
        warnings.append(f'the model record does not build a model ({exc})')
        return None, recorded
    if recorded is not None and model.hash != recorded:
        warnings.append(f'the model record says hash {recorded}, its parameters hash to '
                        f'{model.hash}')
    return model, recorded or model.hash


def _find_node(topics: Mapping[str, Any]) -> str | None:
    """Return the simulator's name: the prefix of its ``run_info`` (or ``states``) topic."""
    for suffix, kind in (('/run_info', STRING), ('/states', FLOAT64_MULTIARRAY)):
        found = sorted(name[:-len(suffix)] for name, t in topics.items()
                       if name.endswith(suffix) and t.type == kind and len(name) > len(suffix))
        for node in found:
            if f'{node}/states' in topics or suffix == '/states':
                return node
        if found:
            return found[0]
    return None


def _series(reader: Any, topic: str, labels: Sequence[str] | None, warnings: list[str]
            ) -> Any:
    if topic not in reader.topics:
        return None
    try:
        s = reader.series(topic, labels=labels)
    except PcRobustError as exc:
        warnings.append(f'topic {topic} is unreadable ({exc})')
        return None
    return s if len(s.log_time_ns) else None


def _matrix(values: Any, name: str, warnings: list[str]) -> FloatArray | None:
    try:
        arr = np.array(values, dtype=float)
    except (TypeError, ValueError):
        warnings.append(f'{name} is not a numeric matrix')
        return None
    if arr.ndim != 2 or not np.all(np.isfinite(arr)):
        warnings.append(f'{name} must be a finite 2-d matrix, got shape {arr.shape}')
        return None
    return arr


def read_run(path: str | os.PathLike[str]) -> RunData:
    """Read one simulator run (a run directory or its ``.mcap`` file).

    A cut-off file is read up to its last complete chunk, a corrupt one up to its
    first bad record; what is missing or inconsistent becomes a warning.

    Parameters
    ----------
    path
        The run directory or ``.mcap`` file.

    Returns
    -------
    RunData

    Raises
    ------
    CompareError
        If the path does not exist, holds no MCAP file, is not MCAP, or holds no
        simulator topics and no run record.
    """
    p = Path(path)
    with _open(p) as reader:
        return _extract(p, reader, [])


def _extract(p: Path, reader: RunReader, warnings: list[str]) -> RunData:
    """Read every part of a run, in order; what is missing or odd is added to ``warnings``."""
    warnings.extend(_reader_notes(reader))
    node = _find_node(reader.topics)
    run_record = reader.metadata.get('run', {})
    if node is None and not run_record:
        raise CompareError(f'not a run: {p} holds no simulator topics (<node>/run_info, '
                           f'<node>/states) and no run record')
    info = _run_info(reader, node, run_record, warnings)
    model, model_hash = _model(reader, info, warnings)
    K, report = _gain_and_report(reader, info, model, warnings)
    deltas, x0 = _draws(reader, node, model, warnings)
    dt = info.get('dt')
    dt = float(dt) if isinstance(dt, (int, float)) and dt > 0 else None
    sample_time, design_sample_time = _sample_times(info, report, warnings)
    steps = info.get('steps') if isinstance(info.get('steps'), int) else None
    traj = _Trajectories(None, None, None, None, x0, False)
    if node is not None:
        traj = _states(reader, node, dt, steps, sample_time, x0, K, model, warnings)
    if reader.reindexed is not None and not traj.cut:
        warnings.append(_reindexed(reader))
    return RunData(p, reader.path, node, info, report, model, model_hash, K, deltas, traj.x0,
                   dt, steps, traj.t, traj.x, traj.u, traj.mean_square,
                   bool(reader.truncated or traj.cut), tuple(dict.fromkeys(warnings)),
                   sample_time, design_sample_time)


def _reader_notes(reader: RunReader) -> list[str]:
    """Return what the reader noticed, as warnings (a reindexing is said with the steps)."""
    out = []
    for note in reader.notes:
        text = note.text
        if note.kind == 'bag_metadata' and text.startswith(METADATA_FILE + ' lists'):
            # The rosbag2 summary is written at the end of a run: a cut-off file holds less.
            text = (f'{METADATA_FILE} lists other topics or message counts than the file holds'
                    + (' (it was written before the file was cut)' if reader.truncated else ''))
        if note.kind != 'reindexed':  # said with the steps the run kept
            out.append(text)
    return out


def _run_info(reader: RunReader, node: str | None, run_record: Mapping[str, str],
              warnings: list[str]) -> dict[str, Any]:
    """Return the run's ``run_info`` JSON, or its ``run`` metadata record when it is lost."""
    info: dict[str, Any] = {}
    s = _series(reader, f'{node}/run_info', None, warnings) if node else None
    if s is not None:
        parsed = _json_or_text(s.values[-1])
        if isinstance(parsed, dict):
            info = parsed
        else:
            warnings.append(f'{node}/run_info is not a JSON object')
    if not info and run_record:
        info = {k: _json_or_text(v) for k, v in run_record.items()}
        warnings.append('run_info is missing; using the run metadata record')
    if node is None:
        warnings.append('no simulator topics in the file: the run holds no trajectories')
    return info


def _model(reader: RunReader, info: Mapping[str, Any], warnings: list[str]
           ) -> tuple[UncertainModel | None, str | None]:
    """Return the model of the run's metadata and its hash, checked against run_info's."""
    model, model_hash = _model_from_metadata(reader.metadata.get('model', {}), warnings)
    if info.get('model_hash') and model_hash and info['model_hash'] != model_hash:
        warnings.append(f'run_info names model {info["model_hash"]}, the model record '
                        f'{model_hash}')
    return model, model_hash or info.get('model_hash')


def _report(reader: RunReader, info: Mapping[str, Any], warnings: list[str]
            ) -> SynthesisReport | None:
    """Return the synthesis report logged on the topic run_info names, read once."""
    gain_topic = info.get('gain_topic')
    rtopic = info.get('report_topic') or (
        report_topic(gain_topic) if isinstance(gain_topic, str) else None)
    report = None
    if isinstance(rtopic, str):
        r = _series(reader, rtopic, None, warnings)
        if r is not None:
            parsed = _json_or_text(r.values[-1])
            if not isinstance(parsed, dict):
                warnings.append(f'{rtopic} is not a JSON object')
            else:
                try:
                    report = SynthesisReport.from_dict(parsed)
                except ResultError as exc:
                    warnings.append(f'{rtopic} is not a synthesis report ({exc}): it is left '
                                    'out')
    if info.get('has_report') and report is None:
        warnings.append('run_info says a synthesis report was logged, but it is not in the '
                        'file')
    return report


def _gain_and_report(reader: RunReader, info: Mapping[str, Any],
                     model: UncertainModel | None, warnings: list[str]
                     ) -> tuple[FloatArray | None, SynthesisReport | None]:
    """Return the gain simulated (the gain topic, else run_info, else the report) and the report."""
    K = None
    gain_topic = info.get('gain_topic')
    if isinstance(gain_topic, str):
        g = _series(reader, gain_topic, GAIN_LABELS, warnings)
        if g is not None:
            K = np.array(g.values[-1], dtype=float)
    if K is None and info.get('gain') is not None:
        K = _matrix(info['gain'], 'run_info gain', warnings)
    report = _report(reader, info, warnings)
    reported = None if report is None else report.result.K
    if K is None and reported is not None:
        K = _matrix(reported, 'report K', warnings)
        warnings.append('the gain is taken from the report (no gain message)')
    if K is None:
        warnings.append('the run holds no gain: stability and cost cannot be recomputed')
    elif reported is not None and (reported.shape != K.shape or not np.allclose(
            reported, K, rtol=1e-12, atol=0.0)):
        warnings.append('the report\'s K differs from the gain simulated: its '
                        'certificate is not the simulated design\'s')
    if model is not None and K is not None and K.shape != (model.m, model.n):
        warnings.append(f'the gain is {K.shape[0]}x{K.shape[1]}, the model needs '
                        f'{model.m}x{model.n}')
        K = None
    return K, report


def _draws(reader: RunReader, node: str | None, model: UncertainModel | None,
           warnings: list[str]) -> tuple[FloatArray | None, FloatArray | None]:
    """Return the plants' Δ draws and initial states, when they fit the model and each other."""
    deltas = x0 = None
    if node is not None:
        d = _series(reader, f'{node}/samples', SAMPLE_LABELS, warnings)
        deltas = np.array(d.values[-1]) if d is not None else None
        x = _series(reader, f'{node}/initial_state', STATE_LABELS, warnings)
        x0 = np.array(x.values[-1]) if x is not None else None
        for what, arr in (('samples (the Δ draws)', deltas), ('initial_state', x0)):
            if arr is None:
                warnings.append(f'{node}/{what.split()[0]} is missing: '
                                + ('stability and the certificate check need the Δ draws'
                                   if arr is deltas else 'trajectories start at k = 1'))
    if model is not None and deltas is not None and deltas.shape[1] != model.d:
        warnings.append(f'the samples have {deltas.shape[1]} parameters, the model {model.d}')
        deltas = None
    if deltas is not None and x0 is not None and deltas.shape[0] != x0.shape[0]:
        warnings.append(f'{deltas.shape[0]} Δ draws but {x0.shape[0]} initial states')
        x0 = None
    return deltas, x0


@dataclass(frozen=True)
class _Trajectories:
    """The states read: times, states, inputs, the logged E‖x‖², x0, and whether cut off."""

    t: FloatArray | None
    x: FloatArray | None
    u: FloatArray | None
    mean_square: FloatArray | None
    x0: FloatArray | None
    cut: bool


def _states(reader: RunReader, node: str, dt: float | None, steps: int | None,
            sample_time: float, x0: FloatArray | None, K: FloatArray | None,
            model: UncertainModel | None, warnings: list[str]) -> _Trajectories:
    """Return the trajectories from t = 0 (x0) on, and whether the run is cut off."""
    states = _series(reader, f'{node}/states', STATE_LABELS, warnings)
    ut = _series(reader, f'{node}/inputs', INPUT_LABELS, warnings)
    mt = _series(reader, f'{node}/mean_square', None, warnings)
    ms_logged = None
    if mt is not None and reader.topics[f'{node}/mean_square'].type == FLOAT64:
        ms_logged = np.asarray(mt.values, dtype=float)
    if states is None:
        warnings.append(f'{node}/states holds no messages: no trajectories')
        return _Trajectories(None, None, None, ms_logged, x0, False)
    if dt is None:
        warnings.append('the run does not record dt: no time axis, no trajectories')
        return _Trajectories(None, None, None, ms_logged, x0, False)
    # A cut-off file (reindexed or not) ends anywhere in a step.
    cut_off = bool(reader.truncated or reader.reindexed)
    hold = max(1, round(sample_time / dt)) if sample_time else 0
    X, U, x0 = _trajectories(states.values, None if ut is None else ut.values, x0, K, model,
                             node, cut_off, warnings, hold)
    k = X.shape[0] - (1 if x0 is not None else 0)
    t = (np.arange(k + 1) if x0 is not None else np.arange(1, k + 1)) * dt
    cut = False
    if steps is not None and k < steps:
        cut = True
        kept = f'{k} of {steps} steps read (t <= {k * dt:g} of {steps * dt:g} s)'
        warnings.append(f'the run is cut off: {kept}' if reader.reindexed is None
                        else f'{_reindexed(reader)}; {kept}')
    return _Trajectories(t, X, U, ms_logged, x0, cut)


def _seconds(value: Any) -> float | None:
    """Return a sample time in seconds (>= 0), or None when it is not one."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value) if math.isfinite(value) and value >= 0 else None


def _sample_times(info: Mapping[str, Any], report: SynthesisReport | None,
                  warnings: list[str]) -> tuple[float, float]:
    """Return the controller sample time the run used and the design's own (0: continuous)."""
    used = 0.0
    if info.get('controller_sample_time') is not None:
        value = _seconds(info['controller_sample_time'])
        if value is None:
            warnings.append(f'run_info controller_sample_time = '
                            f'{info["controller_sample_time"]!r} is not a number of seconds: '
                            'the run is taken as continuous')
        else:
            used = value
    design = 0.0
    if report is not None and report.result.sample_time is not None:
        design = _seconds(report.result.sample_time) or 0.0
    if design > 0 and not math.isclose(used, design, rel_tol=1e-9):
        ran = f'at T = {used:g} s' if used else 'continuously'
        warnings.append(f'the design is discrete-time (T = {design:g} s) but the run applied '
                        f'it {ran}')
    return used, design


def _reindexed(reader: RunReader) -> str:
    return next(n.text for n in reader.notes if n.kind == 'reindexed')


def _trajectories(states: FloatArray, inputs: FloatArray | None, x0: FloatArray | None,
                  K: FloatArray | None, model: UncertainModel | None, node: str,
                  truncated: bool, warnings: list[str], hold: int = 0
                  ) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """Return states and inputs from t = 0 (x0) when known, on their common steps.

    Also returns ``x0``, or None when it does not fit the states. ``hold``: steps per
    sample of a sampled gain (0: continuous), for inputs recomputed from the states.
    """
    X = np.asarray(states, dtype=float)
    if model is not None and X.shape[2] != model.n:
        warnings.append(f'{node}/states has {X.shape[2]} states per plant, the model {model.n}')
    if x0 is not None and x0.shape != X.shape[1:]:
        warnings.append(f'initial_state is {x0.shape}, the states are {X.shape[1:]}: '
                        'trajectories start at k = 1')
        x0 = None
    U = None if inputs is None else np.asarray(inputs, dtype=float)
    if U is not None and (U.ndim != 3 or U.shape[1] != X.shape[1]):
        warnings.append(f'{node}/inputs has shape {U.shape[1:]}, not one row per plant')
        U = None
    if U is None:
        if K is None:
            U = np.zeros((*X.shape[:2], 0))
            warnings.append(f'{node}/inputs is missing and there is no gain: the cost '
                            'leaves out uᵀRu')
        else:
            U = X @ K.T
            warnings.append(f'{node}/inputs is missing: u = K x is recomputed'
                            + (' from the state at each sample' if hold else ''))
            if hold and x0 is not None:
                # Row k is step k + 1; its input is K x at the last sample j <= k + 1.
                full = np.concatenate([x0[None], X])
                U = full[(np.arange(1, X.shape[0] + 1) // hold) * hold] @ K.T
    if U.shape[0] != X.shape[0]:
        k = min(U.shape[0], X.shape[0])
        if not truncated:  # a cut-off file ends anywhere in a step: expected there
            warnings.append(f'{node}/states has {X.shape[0]} steps, {node}/inputs '
                            f'{U.shape[0]}: using the first {k}')
        X, U = X[:k], U[:k]
    if x0 is not None:
        u0 = x0 @ K.T if K is not None and K.shape[1] == x0.shape[1] else \
            np.zeros((x0.shape[0], U.shape[2]))
        X = np.concatenate([x0[None], X])
        U = np.concatenate([u0[None], U])
    return X, U, x0
