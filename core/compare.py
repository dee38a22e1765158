"""Compare the simulated runs of several designs: stability, E‖x‖² and its bound, cost.

A run of the simulator node holds, for one gain, the trajectories of S sample
plants (``<node>/states``, ``<node>/inputs``, one message per step k = 1..N), the
plants' parameter draws Δ_s (``<node>/samples``), their initial states
(``<node>/initial_state``), the gain received and, when the design node latched
one, its synthesis report. Nothing here needs ROS: the runs are read with
:mod:`pc_robust_ros.core.runlog`, and matplotlib is imported by the plotting
function only.

Per design, :func:`compare` reports

- the fraction of sample plants whose closed loop ``A(Δ_s) + B(Δ_s) K`` is
  stable, recomputed from the model in the run's metadata, the logged Δ_s and the
  gain (not taken from the simulator), and the fraction that diverged in the
  simulation (a diverged plant's state is frozen by the simulator);
- ``E‖x‖²`` over time (the mean over the plants, ``x0`` at ``t = 0``) with the
  bound ``κ(P) E‖x0‖² e^(−αt)`` of the seed paper's EMS stability (its Section 2,
  from ``λ_min(P) E‖x‖² ≤ E[xᵀPx] ≤ E[x0ᵀPx0] e^(−αt)``). The certificate holds for
  the Δ of the report's certified region only (NUMERICS.md §7: the convex hull of
  the nodes or samples); the bound is guaranteed for the mean over the plants whose
  closed loop satisfies ``AᵀP + PA + αP ⪯ 0``, which this module checks plant by
  plant;
- the cost ``∫ xᵀQx + uᵀRu dt`` of every plant over the logged horizon
  (trapezoid rule), its mean and quantiles, against the infinite-horizon cost of
  the same plants from their Lyapunov equations (``x0ᵀ P_Δ x0``) and the report's
  ``E[tr P_Δ(K)]``;
- the decay rate of ``E‖x‖²`` fitted by least squares on ``log E‖x‖²`` over the
  last part of the horizon, against the certified α;
- the synthesis figures of the report (method, tr Y, ‖P‖, solve time, LMI size,
  certified mass, scenario ε, worst-case gap).

A run that is cut off or corrupt gives partial results and warnings; a path that
holds no run raises :class:`CompareError`.

Examples
--------
>>> comp = compare(['runs/2025_01_01-12_00_00_pc_order5',
...                 'runs/2025_01_01-12_00_05_mc_S200_seed0'])
>>> print(format_tables(comp))
>>> files, warnings = write_outputs(comp, 'runs/compare')
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .config import ConfigError, model_from_parameters
from .result import design_name, to_jsonable
from .runlog import (
    FLOAT64,
    FLOAT64_MULTIARRAY,
    GAIN_LABELS,
    INPUT_LABELS,
    METADATA_FILE,
    STATE_LABELS,
    STRING,
    RunLogError,
    RunReader,
)
from .settings import SIM_SETTINGS
from .simulate import closed_loop, cost_integral

if TYPE_CHECKING:
    from .model import UncertainModel

__all__ = [
    'CSV_COLUMNS',
    'CSV_NAME',
    'DEFAULT_TAIL',
    'JSON_NAME',
    'PLOT_NAMES',
    'REPORT_NAME',
    'CompareError',
    'Comparison',
    'DesignResult',
    'RunData',
    'analyze_run',
    'compare',
    'csv_rows',
    'design_label',
    'fit_decay_rate',
    'format_tables',
    'lyapunov_costs',
    'plant_decay_rates',
    'plot_comparison',
    'quantile',
    'read_run',
    'write_outputs',
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

JSON_NAME = 'compare.json'
CSV_NAME = 'compare.csv'
REPORT_NAME = 'report.md'
#: The PNG files of :func:`plot_comparison`, by plot.
PLOT_NAMES = {
    'mean_square': 'mean_square.png',
    'cost': 'cost.png',
    'eigenvalues': 'eigenvalues.png',
    'certified_mass': 'certified_mass.png',
}
#: Fraction of the horizon (its end) on which the decay rate of E‖x‖² is fitted.
DEFAULT_TAIL = 0.5
#: The simulator's divergence threshold (a multiple of ‖x0‖) when the run does not say.
DEFAULT_DIVERGENCE = next(s.default for s in SIM_SETTINGS if s.name == 'divergence')
SAMPLE_LABELS = ('samples', 'parameters')
#: A plant satisfies the certificate when its decay rate under P is >= α (1 - this).
CERTIFICATE_RTOL = 1e-6
#: Relative slack of the bound check (rounding of the logged states).
BOUND_RTOL = 1e-9
#: Largest relative difference tolerated between E‖x‖² recomputed and the logged one.
MEAN_SQUARE_RTOL = 1e-9
_QUANTILES = (0.5, 0.95, 0.99)
#: Width of the terminal output.
TEXT_WIDTH = 100


class CompareError(ValueError):
    """A path that does not hold a simulator run (missing, not MCAP, no run topics)."""


# -- reading ----------------------------------------------------------------------------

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
        The synthesis report logged with the gain, when there is one.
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
    """

    path: Path
    mcap_path: Path | None
    node: str | None
    info: dict[str, Any]
    report: dict[str, Any] | None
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


def _reader_or_salvage(path: Path) -> tuple[Any, list[str], Any]:
    """Open a run; a corrupt file is read up to its first bad record.

    Returns the reader (or None), warnings, and a temporary directory to clean up.
    """
    try:
        return RunReader(path), [], None
    except RunLogError as exc:
        reason = exc.reason
        if not reason.startswith('corrupt MCAP file') or 'bad magic' in reason:
            raise CompareError(f'not a run: {exc}') from None
        where = re.search(r'\(record at byte (\d+)\)', reason)
        warning = f'{Path(exc.path).name} is corrupt ({reason.split(": ", 1)[-1]})'
        if where is None:
            return None, [warning + '; nothing could be read'], None
        pos = int(where.group(1))
        tmp = tempfile.TemporaryDirectory(prefix='pc_robust_compare_')
        cut = Path(tmp.name) / Path(exc.path).name
        with open(exc.path, 'rb') as src:
            cut.write_bytes(src.read(pos))
        try:
            reader = RunReader(cut)
        except RunLogError as exc2:
            tmp.cleanup()
            return None, [warning + f'; nothing could be read ({exc2.reason})'], None
        reader.truncated = True
        return reader, [warning + f'; read the {pos} bytes before the damage'], tmp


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
    except (ConfigError, ValueError) as exc:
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


def _report_topic(gain_topic: str) -> str:
    # The simulator's rule: the report sits beside the gain (``.../gain`` -> ``.../report``).
    head, _, last = gain_topic.rpartition('/')
    return f'{head}/report' if last == 'gain' else f'{gain_topic}_report'


def _series(reader: Any, topic: str, labels: Sequence[str] | None, warnings: list[str]
            ) -> Any:
    if topic not in reader.topics:
        return None
    try:
        s = reader.series(topic, labels=labels)
    except (RunLogError, ValueError) as exc:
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
    reader, warnings, tmp = _reader_or_salvage(p)
    try:
        if reader is None:
            return RunData(p, None, None, {}, None, None, None, None, None, None, None, None,
                           None, None, None, None, True, tuple(warnings))
        with reader:
            return _extract(p, reader, warnings)
    finally:
        if tmp is not None:
            tmp.cleanup()


def _extract(p: Path, reader: Any, warnings: list[str]) -> RunData:
    for w in reader.warnings:
        if w.startswith(f'{METADATA_FILE} lists '):
            # The rosbag2 summary is written at the end of a run: a cut-off file holds less.
            w = (f'{METADATA_FILE} lists other topics or message counts than the file holds'
                 + (' (it was written before the file was cut)' if reader.truncated else ''))
        warnings.append(w)
    cut = False
    node = _find_node(reader.topics)
    run_record = reader.metadata.get('run', {})
    if node is None and not run_record:
        raise CompareError(f'not a run: {p} holds no simulator topics (<node>/run_info, '
                           f'<node>/states) and no run record')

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

    model, model_hash = _model_from_metadata(reader.metadata.get('model', {}), warnings)
    if info.get('model_hash') and model_hash and info['model_hash'] != model_hash:
        warnings.append(f'run_info names model {info["model_hash"]}, the model record '
                        f'{model_hash}')
    model_hash = model_hash or info.get('model_hash')

    # The gain and the report: on the topics run_info names.
    K = None
    gain_topic = info.get('gain_topic')
    if isinstance(gain_topic, str):
        g = _series(reader, gain_topic, GAIN_LABELS, warnings)
        if g is not None:
            K = np.array(g.values[-1], dtype=float)
    if K is None and info.get('gain') is not None:
        K = _matrix(info['gain'], 'run_info gain', warnings)
    report = None
    report_topic = info.get('report_topic') or (
        _report_topic(gain_topic) if isinstance(gain_topic, str) else None)
    if isinstance(report_topic, str):
        r = _series(reader, report_topic, None, warnings)
        if r is not None:
            parsed = _json_or_text(r.values[-1])
            if isinstance(parsed, dict):
                report = parsed
            else:
                warnings.append(f'{report_topic} is not a JSON object')
    if info.get('has_report') and report is None:
        warnings.append('run_info says a synthesis report was logged, but it is not in the '
                        'file')
    if K is None and report is not None and report.get('K') is not None:
        K = _matrix(report['K'], 'report K', warnings)
        warnings.append('the gain is taken from the report (no gain message)')
    if K is None:
        warnings.append('the run holds no gain: stability and cost cannot be recomputed')
    elif report is not None and report.get('K') is not None:
        rk = np.array(report['K'], dtype=float)
        if rk.shape != K.shape or not np.allclose(rk, K, rtol=1e-12, atol=0.0):
            warnings.append('the report\'s K differs from the gain simulated: its '
                            'certificate is not the simulated design\'s')
    if model is not None and K is not None and K.shape != (model.m, model.n):
        warnings.append(f'the gain is {K.shape[0]}x{K.shape[1]}, the model needs '
                        f'{model.m}x{model.n}')
        K = None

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

    dt = info.get('dt')
    dt = float(dt) if isinstance(dt, (int, float)) and dt > 0 else None
    steps = info.get('steps') if isinstance(info.get('steps'), int) else None
    t = X = U = ms_logged = None
    if node is not None:
        st = _series(reader, f'{node}/states', STATE_LABELS, warnings)
        ut = _series(reader, f'{node}/inputs', INPUT_LABELS, warnings)
        mt = _series(reader, f'{node}/mean_square', None, warnings)
        if mt is not None and reader.topics[f'{node}/mean_square'].type == FLOAT64:
            ms_logged = np.asarray(mt.values, dtype=float)
        if st is None:
            warnings.append(f'{node}/states holds no messages: no trajectories')
        elif dt is None:
            warnings.append('the run does not record dt: no time axis, no trajectories')
        else:
            X, U, x0 = _trajectories(st.values, None if ut is None else ut.values, x0, K,
                                     model, node, bool(reader.truncated), warnings)
            k = X.shape[0] - (1 if x0 is not None else 0)
            t = (np.arange(k + 1) if x0 is not None else np.arange(1, k + 1)) * dt
            if steps is not None and k < steps:
                cut = True
                warnings.append(f'the run is cut off: {k} of {steps} steps read '
                                f'(t <= {k * dt:g} of {steps * dt:g} s)')
    # The file read may be a salvaged copy in a temporary directory: name the original.
    mcap_path = p if p.is_file() else p / reader.path.name
    return RunData(p, mcap_path, node, info, report, model, model_hash, K, deltas, x0, dt,
                   steps, t, X, U, ms_logged, bool(reader.truncated or cut),
                   tuple(dict.fromkeys(warnings)))


def _trajectories(states: FloatArray, inputs: FloatArray | None, x0: FloatArray | None,
                  K: FloatArray | None, model: UncertainModel | None, node: str,
                  truncated: bool, warnings: list[str]
                  ) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """Return states and inputs from t = 0 (x0) when known, on their common steps.

    Also returns ``x0``, or None when it does not fit the states.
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
            warnings.append(f'{node}/inputs is missing: u = K x is recomputed')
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


# -- analysis ---------------------------------------------------------------------------

def quantile(values: Any, q: float) -> float:
    """Return the ``q``-quantile with linear interpolation (numpy's default), inf-safe.

    Infinite values (diverged plants) sort last; a quantile that interpolates
    towards one is infinite, where numpy would return NaN.
    """
    v = np.sort(np.asarray(values, dtype=float).ravel())
    if not v.size:
        return math.nan
    h = (v.size - 1) * q
    lo = int(math.floor(h))
    hi = min(lo + 1, v.size - 1)
    frac = h - lo
    if frac == 0.0 or v[lo] == v[hi]:
        return float(v[lo])
    if not math.isfinite(v[hi]):
        return math.inf
    return float(v[lo] + frac * (v[hi] - v[lo]))


def _stats(values: FloatArray) -> dict[str, Any]:
    finite = np.isfinite(values)
    out: dict[str, Any] = {
        'mean': float(values.mean()) if finite.all() else math.inf,
        'std': float(values.std(ddof=1)) if finite.all() and values.size > 1 else None,
        'mean_finite': float(values[finite].mean()) if finite.any() else None,
    }
    for q in _QUANTILES:
        out[f'p{round(100 * q)}'] = quantile(values, q)
    i = int(np.argmax(np.where(finite, values, np.inf)))
    out['worst'] = float(values[i])
    out['worst_plant'] = i
    out['infinite_count'] = int((~finite).sum())
    return out


def fit_decay_rate(t: Any, mean_square: Any, tail: float = DEFAULT_TAIL) -> dict[str, Any]:
    """Fit ``log E‖x‖² ≈ c − r t`` by least squares over the last ``tail`` of the horizon.

    Parameters
    ----------
    t, mean_square
        Times ``(T,)`` and ``E‖x‖²`` at them.
    tail
        Fraction of the horizon ``[t_0, t_end]`` fitted: ``t >= t_end − tail (t_end − t_0)``.

    Returns
    -------
    dict
        ``rate`` (r, 1/s; > 0 is decay), ``intercept`` (c), ``t_start``, ``t_end``,
        ``points`` and ``rms_residual`` (in log units); ``rate`` is None when fewer than
        three positive values fall in the window.
    """
    if not 0 < tail <= 1:
        raise ValueError(f'tail must be in (0, 1], got {tail!r}')
    tt = np.asarray(t, dtype=float)
    ms = np.asarray(mean_square, dtype=float)
    out: dict[str, Any] = {'rate': None, 'intercept': None, 't_start': None, 't_end': None,
                           'points': 0, 'rms_residual': None, 'tail': tail}
    if tt.size < 2:
        return out
    t_start = tt[-1] - tail * (tt[-1] - tt[0])
    sel = (tt >= t_start - 1e-12 * max(abs(tt[-1]), 1.0)) & np.isfinite(ms) & (ms > 0)
    out.update({'t_start': float(t_start), 't_end': float(tt[-1]), 'points': int(sel.sum())})
    if sel.sum() < 3:
        return out
    A = np.column_stack([np.ones(int(sel.sum())), tt[sel]])
    coef, *_ = np.linalg.lstsq(A, np.log(ms[sel]), rcond=None)
    resid = np.log(ms[sel]) - A @ coef
    out.update({'rate': float(-coef[1]), 'intercept': float(coef[0]),
                'rms_residual': float(np.sqrt(np.mean(resid ** 2)))})
    return out


def plant_decay_rates(model: UncertainModel, K: Any, deltas: Any, P: Any) -> FloatArray:
    """Return, per plant, the largest α with ``AᵀP + PA + αP ⪯ 0`` (``A = A(Δ_s) + B(Δ_s)K``).

    ``V = xᵀPx`` decays at least at this rate along plant ``s``; the certificate of a
    design covers the plants where it is at least the certified α.
    """
    Acl = closed_loop(model, K, deltas)
    Pm = np.asarray(P, dtype=float)
    w, V = np.linalg.eigh(0.5 * (Pm + Pm.T))
    Ph = (V / np.sqrt(w)) @ V.T
    L = Acl.transpose(0, 2, 1) @ Pm + Pm @ Acl
    M = Ph @ L @ Ph
    return -np.linalg.eigvalsh(0.5 * (M + M.transpose(0, 2, 1))).max(axis=1)


def lyapunov_costs(model: UncertainModel, K: Any, deltas: Any, x0: Any) -> FloatArray:
    """Return each plant's infinite-horizon cost ``x0ᵀ P_Δ x0`` (inf when unstable).

    ``P_Δ`` solves ``AᵀP + PA + Q + KᵀRK = 0`` for ``A = A(Δ_s) + B(Δ_s) K``: the
    limit of the horizon cost ``∫₀ᵀ xᵀQx + uᵀRu dt`` as ``T → ∞``.
    """
    Kc = np.asarray(K, dtype=float)
    Acl = closed_loop(model, Kc, deltas)
    X0 = np.asarray(x0, dtype=float)
    S, n, _ = Acl.shape
    QK = model.Q + Kc.T @ model.R @ Kc
    out = np.full(S, math.inf)
    stable = np.linalg.eigvals(Acl).real.max(axis=1) < 0
    if not stable.any():
        return out
    As = Acl[stable]
    eye = np.eye(n)
    At = As.transpose(0, 2, 1)
    # vec(AᵀP + PA) = (I ⊗ Aᵀ + Aᵀ ⊗ I) vec(P) in row-major vec, batched over plants.
    L = (np.einsum('ij,qkl->qikjl', eye, At) + np.einsum('qij,kl->qikjl', At, eye)
         ).reshape(-1, n * n, n * n)
    rhs = np.broadcast_to(-QK.reshape(n * n), (As.shape[0], n * n))
    P = np.linalg.solve(L, rhs[..., None])[..., 0].reshape(-1, n, n)
    out[stable] = np.einsum('si,sij,sj->s', X0[stable], P, X0[stable])
    return out


def _diverged(X: FloatArray, x0: FloatArray | None, factor: float
              ) -> tuple[BoolArray, NDArray[np.int64]]:
    """Return which plants diverged and at which step (-1: never), from the logged states.

    The simulator keeps the first state past ``factor * max(‖x0‖, 1e-12)`` (or, when
    that state is not finite, the last one) and freezes it from then on. A state past
    the threshold marks the step; so does a repeated non-zero state (the non-finite
    case, and the case where the run used another threshold than ``factor``, which
    the run does not record: the step may then be one late).
    """
    sq = np.einsum('tsi,tsi->ts', X, X)
    if x0 is not None:
        past = ~(sq <= (factor * np.maximum(np.linalg.norm(x0, axis=1), 1e-12)) ** 2)
    else:
        past = ~np.isfinite(sq)
    frozen = np.zeros_like(past)
    frozen[1:] = np.all(X[1:] == X[:-1], axis=2) & (sq[1:] > 0)
    flag = past | frozen
    hit = flag.any(axis=0)
    # Row 0 is t = 0 when x0 is known, else step 1.
    first = np.where(hit, np.argmax(flag, axis=0) + (0 if x0 is not None else 1), -1)
    return hit, first.astype(np.int64)


def design_label(info: Mapping[str, Any], report: Mapping[str, Any] | None,
                 fallback: str = 'design') -> str:
    """Return a design's display name: from the report, else ``run_info['design']``."""
    name = design_name(report)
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
        Each plant's ``max Re eig(A(Δ_s) + B(Δ_s)K)``.
    diverged
        Which plants diverged in the simulation.
    in_region
        Which plants' Δ lie in the report's certified region (None: unknown).
    covered
        Which plants satisfy the decay inequality of the certificate (P, α).
    summary
        Everything as plain JSON values (see :meth:`Comparison.to_dict`).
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
    summary: dict[str, Any]

    @property
    def warnings(self) -> tuple[str, ...]:
        """Return the design's warnings (reading and analysis)."""
        return tuple(self.summary['warnings'])


def _in_region(region: Mapping[str, Any], deltas: FloatArray) -> BoolArray | None:
    kind = region.get('kind')
    if kind == 'support':
        return np.ones(deltas.shape[0], dtype=bool)
    if kind == 'nodes':
        return np.zeros(deltas.shape[0], dtype=bool)
    bounds = region.get('bounds')
    if bounds is None:
        return None  # a hull in coefficient space: decided by the decay check instead
    b = np.array(bounds, dtype=float)
    if b.shape != (deltas.shape[1], 2):
        return None
    tol = 1e-12 * np.maximum(np.abs(b).max(axis=1), 1.0)
    return np.all((deltas >= b[:, 0] - tol) & (deltas <= b[:, 1] + tol), axis=1)


def _synthesis(report: Mapping[str, Any] | None) -> dict[str, Any] | None:
    if not report:
        return None
    blocks = report.get('blocks')
    blocks = blocks if isinstance(blocks, Mapping) else {}
    ver = report.get('verification')
    ver = ver if isinstance(ver, Mapping) else {}
    return {
        'method': report.get('method'), 'order': report.get('order'),
        'samples': report.get('samples'), 'seed': report.get('seed'),
        'status': report.get('status'), 'solver': report.get('solver'),
        'formulation': report.get('formulation'),
        'trace_y': report.get('trace_y'), 'p_norm': report.get('p_norm'),
        'alpha': report.get('alpha'), 'solve_time_s': report.get('solve_time_s'),
        'wall_time_s': report.get('wall_time_s'), 'n_variables': report.get('n_variables'),
        'lmi_size': blocks.get('lmi_size'), 'block_count': blocks.get('count'),
        'points': blocks.get('points'), 'hull_vertices': blocks.get('hull_vertices'),
        'certified_mass': report.get('certified_mass'),
        'certified_region': report.get('certified_region'),
        'scenario_epsilon': report.get('scenario_epsilon'),
        'worst_case_gap': report.get('worst_case_gap'),
        'expected_cost': ver.get('expected_cost'),
        'expected_cost_method': ver.get('expected_cost_method'),
        'robustly_stable': ver.get('robustly_stable'),
        'verified_max_real_eig': ver.get('max_real_eig'),
        'verification_set': ver.get('verification_set'),
        'node': report.get('node'), 'model_hash': report.get('model_hash'),
    }


def _region_text(region: Mapping[str, Any]) -> str:
    text = str(region.get('description') or region.get('kind') or 'an unnamed set')
    bounds = region.get('bounds')
    if bounds:
        text += ' ' + ' x '.join(f'[{lo:.4g}, {hi:.4g}]' for lo, hi in bounds)
    return text


def _certificate(data: RunData, rep: Mapping[str, Any], t: FloatArray | None,
                 ms: FloatArray | None, warnings: list[str]
                 ) -> tuple[dict[str, Any] | None, FloatArray | None, BoolArray | None,
                            BoolArray | None]:
    """Return the certificate's figures, its bound on E‖x‖², and the plants it covers.

    Seed paper, Section 2: ``E[V] ≤ E[V0] e^(−αt)`` with ``V = xᵀPx`` and
    ``λ_min(P)‖x‖² ≤ V ≤ λ_max(P)‖x‖²`` give ``E‖x‖² ≤ κ(P) E‖x0‖² e^(−αt)``.
    """
    model, K, D, X0, X = data.model, data.K, data.deltas, data.x0, data.x
    alpha = float(rep['alpha'])
    region = rep.get('certified_region')
    region = dict(region) if isinstance(region, Mapping) else {}
    mass = rep.get('certified_mass')
    cert: dict[str, Any] = {'alpha': alpha, 'certified_region': region or None,
                            'certified_mass': float(mass) if isinstance(mass, (int, float))
                            else None}
    P = np.array(rep['P'], dtype=float)
    square = P.ndim == 2 and P.shape[0] == P.shape[1] and np.all(np.isfinite(P))
    w = np.linalg.eigvalsh(0.5 * (P + P.T)) if square else np.array([-1.0])
    if w[0] <= 0 or (model is not None and P.shape != (model.n, model.n)):
        warnings.append('the report\'s P is not a positive definite n x n matrix: no bound')
        return None, None, None, None
    kappa = float(w[-1] / w[0])
    cert['kappa'] = kappa
    cert['p_eig_min'], cert['p_eig_max'] = float(w[0]), float(w[-1])
    bound = in_region = covered = None
    with np.errstate(divide='ignore', invalid='ignore'):
        if X is not None and X0 is not None and ms is not None and t is not None:
            bound = kappa * ms[0] * np.exp(-alpha * t)
            ratio = float(np.nanmax(ms / bound)) if ms[0] > 0 else 0.0
            cert['bound_max_ratio_all'] = ratio
            cert['bound_holds_all'] = bool(ratio <= 1 + BOUND_RTOL)
        if D is not None:
            in_region = _in_region(region, D)
        if model is not None and K is not None and D is not None:
            rates = plant_decay_rates(model, K, D, P)
            covered = rates >= alpha * (1 - CERTIFICATE_RTOL)
            cert['plant_decay_rate_min'] = float(rates.min())
            cert['covered_fraction'] = float(covered.mean())
            if in_region is None:
                in_region = covered
                cert['in_region_from'] = 'the decay inequality (the region has no bounds)'
            elif (in_region & ~covered).any():
                warnings.append(f'{int((in_region & ~covered).sum())} plants inside the '
                                'certified region violate the decay inequality of P')
        cert['in_region_fraction'] = (float(in_region.mean()) if in_region is not None
                                      else None)
        if covered is not None and covered.any() and X is not None and X0 is not None:
            ms_c = np.einsum('tsi,tsi->t', X[:, covered], X[:, covered]) / covered.sum()
            b_c = kappa * ms_c[0] * np.exp(-alpha * t)
            r_c = float(np.nanmax(ms_c / b_c)) if ms_c[0] > 0 else 0.0
            cert['bound_max_ratio_covered'] = r_c
            cert['bound_holds_covered'] = bool(r_c <= 1 + BOUND_RTOL)
            if not cert['bound_holds_covered']:
                warnings.append(f'the certified bound fails on the plants it covers (max '
                                f'E‖x‖²/bound = {r_c:.3g}): the certificate is wrong')
    cert['statement'] = _certificate_statement(cert, region, data.samples)
    return cert, bound, in_region, covered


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
    model, K, D, X0, X = data.model, data.K, data.deltas, data.x0, data.x
    label = label or design_label(data.info, data.report, data.path.name)
    S = data.samples
    summary: dict[str, Any] = {
        'label': label, 'design': data.info.get('design'), 'run_id': data.info.get('run_id'),
        'path': str(data.path), 'mcap': str(data.mcap_path) if data.mcap_path else None,
        'node': data.node, 'model_hash': data.model_hash, 'samples': S, 'dt': data.dt,
        'steps_expected': data.steps, 'steps_read': data.steps_read,
        'horizon_s': float(data.t[-1]) if data.t is not None and len(data.t) else None,
        'truncated': data.truncated, 'x0_mode': data.info.get('x0_mode'),
        'seed': data.info.get('seed'), 'gain_topic': data.info.get('gain_topic'),
        'report_topic': data.info.get('report_topic'), 'has_report': data.report is not None,
        'K': K,
    }

    # Stability, from the model, the logged Δ and the gain (Theorem-free ground truth).
    mre = None
    if model is not None and K is not None and D is not None:
        try:
            mre = np.linalg.eigvals(closed_loop(model, K, D)).real.max(axis=1)
        except ValueError as exc:
            warnings.append(f'the closed loops cannot be formed: {exc}')
    diverged = None
    div_step = None
    if X is not None:
        factor = data.info.get('divergence')
        if isinstance(factor, bool) or not isinstance(factor, (int, float)) or factor <= 1:
            factor = DEFAULT_DIVERGENCE
        diverged, div_step = _diverged(X, X0, float(factor))
    summary['stability'] = {
        'stable_fraction': float(np.mean(mre < 0)) if mre is not None else None,
        'stable_count': int(np.sum(mre < 0)) if mre is not None else None,
        'diverged_fraction': float(diverged.mean()) if diverged is not None else None,
        'diverged_count': int(diverged.sum()) if diverged is not None else None,
        'first_divergence_step': (int(div_step[div_step >= 0].min())
                                  if div_step is not None and (div_step >= 0).any() else None),
        'max_real_eig': mre,
        'max_real_eig_max': float(mre.max()) if mre is not None else None,
        'max_real_eig_min': float(mre.min()) if mre is not None else None,
        'max_real_eig_p50': quantile(mre, 0.5) if mre is not None else None,
        'method': 'max Re eig(A(Δ_s) + B(Δ_s) K) < 0, from the model record, the logged Δ '
                  'draws and the gain',
    }

    # E‖x‖² over time, against the simulator's own mean_square topic.
    ms = None
    t = data.t
    if X is not None:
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
        summary['mean_square'] = {
            't': t, 'value': ms, 'initial': float(ms[0]) if X0 is not None else None,
            'final': float(ms[-1]), 'logged_max_rel_diff': diff,
            'logged_count': None if logged is None else len(logged)}
    else:
        summary['mean_square'] = None

    # The certificate: bound κ(P) E‖x0‖² e^(−αt) and the plants it covers.
    bound = in_region = covered = cert = None
    rep = data.report
    if rep is not None and rep.get('P') is not None and rep.get('alpha') is not None:
        try:
            cert, bound, in_region, covered = _certificate(data, rep, t, ms, warnings)
        except (ValueError, TypeError, KeyError, np.linalg.LinAlgError) as exc:
            warnings.append(f'the report\'s certificate is malformed ({exc}): no bound')
    elif rep is not None:
        warnings.append('the report holds no P and α (the synthesis failed?): no bound')
    summary['certificate'] = cert

    # The fitted decay rate of E‖x‖² against α.
    fit = None
    if ms is not None and t is not None:
        fit = fit_decay_rate(t, ms, tail)
        if cert is not None and fit['rate'] is not None:
            fit['certified_alpha'] = cert['alpha']
            fit['exceeds_alpha'] = bool(fit['rate'] >= cert['alpha'])
        if mre is not None:
            # As t -> infinity the mean is dominated by the slowest plant: rate 2 |max Re λ|.
            fit['slowest_plant_rate'] = float(-2 * mre.max())
    summary['decay'] = fit

    summary_synthesis = _synthesis(rep)

    # Cost over the logged horizon, and the infinite-horizon references.
    cost = None
    cost_summary: dict[str, Any] | None = None
    if X is not None and model is not None and len(t) > 1 and X.shape[2] == model.n:
        if data.u is not None and data.u.shape[2] == model.m:
            cost = cost_integral(t, X, data.u, model.Q, model.R, diverged=diverged)
        else:
            warnings.append('the inputs do not match the model: no cost')
    if cost is not None:
        cost_summary = {'horizon_s': float(t[-1]), 'from_t0': X0 is not None,
                        **_stats(cost), 'per_plant': cost}
        if X0 is None:
            warnings.append('initial states missing: the cost integral starts at k = 1')
        if model is not None and K is not None and D is not None and X0 is not None:
            lyap = lyapunov_costs(model, K, D, X0)
            cost_summary['lyapunov_mean'] = float(lyap.mean()) if np.isfinite(
                lyap).all() else math.inf
            cost_summary['lyapunov_per_plant'] = lyap
        cost_summary['expected_cost_report'] = (summary_synthesis or {}).get('expected_cost')
        cost_summary['note'] = (
            'cost: trapezoid rule over the logged steps; lyapunov_mean: the mean of x0ᵀP_Δx0 '
            'over the same plants (the infinite-horizon cost); expected_cost_report: '
            'E[tr P_Δ(K)] of the report, equal to E[x0ᵀP_Δx0] when E[x0x0ᵀ] = I')
    summary['cost'] = cost_summary
    summary['synthesis'] = summary_synthesis
    summary['warnings'] = list(dict.fromkeys(warnings))
    return DesignResult(label, data, t, ms, bound, cost, mre, diverged, in_region, covered,
                        summary)


def _certificate_statement(cert: Mapping[str, Any], region: Mapping[str, Any],
                           S: int | None) -> str:
    parts = [f'The certificate (P, α = {cert["alpha"]:.4g}, κ(P) = {cert["kappa"]:.3g}) '
             f'covers the Δ in {_region_text(region)}']
    if cert.get('certified_mass') is not None:
        parts[0] += f', of probability {cert["certified_mass"]:.4g}'
    if cert.get('in_region_fraction') is not None:
        parts.append(f'{100 * cert["in_region_fraction"]:.1f}% of the {S} plants of this run '
                     f'lie in it')
    if cert.get('covered_fraction') is not None:
        parts.append(f'{100 * cert["covered_fraction"]:.1f}% satisfy AᵀP + PA + αP ⪯ 0')
    if cert.get('bound_holds_covered') is not None:
        parts.append('the bound holds for the mean over those plants' if
                     cert['bound_holds_covered'] else 'the bound FAILS on those plants')
    if cert.get('bound_holds_all') is not None:
        parts.append(('over all plants it holds' if cert['bound_holds_all'] else
                      'over all plants it does not hold') +
                     f' (max E‖x‖²/bound = {cert["bound_max_ratio_all"]:.3g})')
    return '; '.join(parts) + '.'


# -- the comparison ------------------------------------------------------------------------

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
        ``stability``, ``mean_square``, ``certificate`` (with ``bound``), ``decay``,
        ``cost``, ``synthesis``, ``warnings``).
        """
        designs = []
        for d in self.designs:
            s = dict(d.summary)
            if s.get('certificate') is not None:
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
        raise ValueError(f'--tail must be in (0, 1], got {tail!r}')
    runs = [read_run(p) for p in paths]
    if not runs:
        raise CompareError('no runs given')
    labels = [design_label(r.info, r.report, r.path.name) for r in runs]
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
    horizons = {round(d.summary['horizon_s'], 9) for d in designs
                if d.summary['horizon_s'] is not None}
    if len(horizons) > 1:
        warnings.append(f'the horizons differ ({", ".join(f"{h:g} s" for h in sorted(horizons))})'
                        ': the costs are over different times')
    dts = {r.dt for r in runs if r.dt is not None}
    if len(dts) > 1:
        warnings.append(f'the steps differ ({", ".join(f"{h:g}" for h in sorted(dts))} s)')
    return Comparison(designs, crn, hashes, tuple(warnings), tail)


# -- tables ----------------------------------------------------------------------------------

def _g(v: Any, fmt: str = '.4g', width: int = 0) -> str:
    if v is None:
        s = '-'
    elif isinstance(v, float) and math.isinf(v):
        s = 'inf' if v > 0 else '-inf'
    elif isinstance(v, float) and math.isnan(v):
        s = 'nan'
    else:
        try:
            s = format(v, fmt)
        except (TypeError, ValueError):  # a malformed report: show what it holds
            s = str(v)
    return s.rjust(width)


def _pct(v: float | None) -> str:
    return '-' if v is None else f'{100 * v:.1f}%'


def _name(label: str, width: int = 18) -> str:
    return label if len(label) <= width else label[:width - 1] + '…'


def _rows_simulation(comp: Comparison) -> tuple[list[str], list[list[str]]]:
    head = ['design', 'plants', 'stable', 'diverged', 'steps', 'E|x0|^2', 'E|x(T)|^2',
            'fit rate', 'cert α']
    rows = []
    for d in comp.designs:
        s = d.summary
        st, ms, fit, cert = s['stability'], s['mean_square'], s['decay'], s['certificate']
        steps = f'{s["steps_read"]}/{s["steps_expected"] if s["steps_expected"] else "?"}'
        if s['truncated']:
            steps += '!'
        rows.append([_name(d.label), _g(s['samples'], 'd'), _pct(st['stable_fraction']),
                     _pct(st['diverged_fraction']), steps, _g(ms and ms['initial']),
                     _g(ms and ms['final'], '.3e'), _g(fit and fit['rate'], '.4f'),
                     _g(cert and cert['alpha'], '.4f')])
    return head, rows


def _rows_cost(comp: Comparison) -> tuple[list[str], list[list[str]]]:
    head = ['design', 'mean', 'p50', 'p95', 'p99', 'worst', "x0'P x0", 'E[tr P]']
    rows = []
    for d in comp.designs:
        c = d.summary['cost'] or {}
        rows.append([_name(d.label), *(_g(c.get(k)) for k in ('mean', 'p50', 'p95', 'p99',
                                                               'worst', 'lyapunov_mean',
                                                               'expected_cost_report'))])
    return head, rows


def _rows_synthesis(comp: Comparison) -> tuple[list[str], list[list[str]]]:
    head = ['design', 'status', 'tr Y', '||P||', 'solve ms', 'LMI size', 'cert mass',
            'scen. ε', 'wc gap']
    rows = []
    for d in comp.designs:
        y = d.summary['synthesis']
        if y is None:
            rows.append([_name(d.label), 'no report'] + ['-'] * 7)
            continue
        ms = None if y['solve_time_s'] is None else 1e3 * y['solve_time_s']
        rows.append([_name(d.label), str(y['status'] or '-')[:12],
                     _g(y['trace_y'], '.2f'), _g(y['p_norm'], '.1f'), _g(ms, '.1f'),
                     _g(y['lmi_size'], 'd'), _g(y['certified_mass'], '.4f'),
                     _g(y['scenario_epsilon'], '.3f'), _g(y['worst_case_gap'], '.2e')])
    return head, rows


def _text_table(head: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h)
              for i, h in enumerate(head)]
    lines = ['  '.join(h.ljust(w) if i == 0 else h.rjust(w)
                       for i, (h, w) in enumerate(zip(head, widths, strict=True)))]
    lines.append('  '.join('-' * w for w in widths))
    for r in rows:
        lines.append('  '.join(c.ljust(w) if i == 0 else c.rjust(w)
                               for i, (c, w) in enumerate(zip(r, widths, strict=True))))
    return '\n'.join(lines)


def _md_table(head: list[str], rows: list[list[str]]) -> str:
    esc = [h.replace('|', '\\|') for h in head]
    lines = ['| ' + ' | '.join(esc) + ' |',
             '|' + '|'.join(':---' if i == 0 else '---:' for i in range(len(head))) + '|']
    for r in rows:
        lines.append('| ' + ' | '.join(c.strip().replace('|', '\\|') for c in r) + ' |')
    return '\n'.join(lines)


def _tables(comp: Comparison) -> list[tuple[str, str, list[str], list[list[str]]]]:
    """Return (heading, caption, header, rows) of the three tables."""
    horizon = {d.summary['horizon_s'] for d in comp.designs if d.summary['horizon_s']}
    T = f'T = {max(horizon):g} s' if len(horizon) == 1 else 'T = each run\'s horizon'
    crn = {True: 'common Δ and x0', False: 'NOT common random numbers',
           None: 'common random numbers unknown'}[comp.common_random_numbers]
    return [
        ('Simulation', f'Simulation ({crn}; stable: max Re eig(A(Δ)+B(Δ)K) < 0; fit rate: '
         f'decay of E|x|^2 on the last {100 * comp.tail:g}% of the horizon, 1/s; '
         '"!" = cut off)', *_rows_simulation(comp)),
        ('Cost', f'Cost per plant, ∫ x\'Qx + u\'Ru dt over {T}; x0\'P x0: mean '
         'infinite-horizon cost of the same plants; E[tr P]: the report\'s expected cost',
         *_rows_cost(comp)),
        ('Synthesis', 'Synthesis (from the report; LMI size: rows as the paper writes it)',
         *_rows_synthesis(comp)),
    ]


def format_tables(comp: Comparison) -> str:
    """Return the comparison as plain-text tables (one row per design, within 100 columns)."""
    import textwrap

    out = []
    hashes = ', '.join(comp.model_hashes) or 'unknown'
    out.append(f'Design comparison, model {hashes}: {len(comp.designs)} runs')
    width = max(len(d.label) for d in comp.designs)
    for d in comp.designs:
        path = str(d.data.path)
        room = TEXT_WIDTH - width - 4
        if len(path) > room:
            path = '…' + path[-(room - 1):]
        out.append(f'  {d.label.ljust(width)}  {path}')
    for _, title, head, rows in _tables(comp):
        out.append('')
        out.extend(textwrap.wrap(title, TEXT_WIDTH))
        out.append(_text_table(head, rows))
    certs = [(d.label, d.summary['certificate']) for d in comp.designs
             if d.summary['certificate']]
    if certs:
        out.append('')
        out.append('Certificates:')
        for lab, c in certs:
            out.extend(textwrap.wrap(f'{lab}: {c["statement"]}', TEXT_WIDTH,
                                     initial_indent='  ', subsequent_indent='    '))
    return '\n'.join(out)


CSV_COLUMNS = (
    'label', 'design', 'run_id', 'path', 'model_hash', 'samples', 'dt', 'steps_read',
    'steps_expected', 'truncated', 'horizon_s', 'stable_fraction', 'diverged_fraction',
    'max_real_eig_max', 'mean_square_initial', 'mean_square_final', 'fitted_decay_rate',
    'fit_t_start', 'fit_t_end', 'slowest_plant_rate', 'certified_alpha', 'kappa_p',
    'in_region_fraction', 'covered_fraction', 'bound_holds_covered', 'bound_holds_all',
    'bound_max_ratio_all', 'cost_mean', 'cost_std', 'cost_p50', 'cost_p95', 'cost_p99',
    'cost_worst', 'cost_infinite_count', 'lyapunov_cost_mean', 'expected_cost', 'method',
    'order', 'mc_samples', 'mc_seed', 'status', 'trace_y', 'p_norm', 'solve_time_s',
    'lmi_size', 'certified_mass', 'scenario_epsilon', 'worst_case_gap', 'warnings',
)


def csv_rows(comp: Comparison) -> list[dict[str, Any]]:
    """Return one flat row per design, with the keys :data:`CSV_COLUMNS`."""
    rows = []
    for d in comp.designs:
        s = d.summary
        st, ms, fit = s['stability'], s['mean_square'] or {}, s['decay'] or {}
        cert, cost, y = s['certificate'] or {}, s['cost'] or {}, s['synthesis'] or {}
        row = {
            'label': d.label, 'design': s['design'], 'run_id': s['run_id'], 'path': s['path'],
            'model_hash': s['model_hash'], 'samples': s['samples'], 'dt': s['dt'],
            'steps_read': s['steps_read'], 'steps_expected': s['steps_expected'],
            'truncated': s['truncated'], 'horizon_s': s['horizon_s'],
            'stable_fraction': st['stable_fraction'],
            'diverged_fraction': st['diverged_fraction'],
            'max_real_eig_max': st['max_real_eig_max'],
            'mean_square_initial': ms.get('initial'), 'mean_square_final': ms.get('final'),
            'fitted_decay_rate': fit.get('rate'), 'fit_t_start': fit.get('t_start'),
            'fit_t_end': fit.get('t_end'), 'slowest_plant_rate': fit.get('slowest_plant_rate'),
            'certified_alpha': cert.get('alpha'), 'kappa_p': cert.get('kappa'),
            'in_region_fraction': cert.get('in_region_fraction'),
            'covered_fraction': cert.get('covered_fraction'),
            'bound_holds_covered': cert.get('bound_holds_covered'),
            'bound_holds_all': cert.get('bound_holds_all'),
            'bound_max_ratio_all': cert.get('bound_max_ratio_all'),
            'cost_mean': cost.get('mean'), 'cost_std': cost.get('std'),
            'cost_p50': cost.get('p50'), 'cost_p95': cost.get('p95'),
            'cost_p99': cost.get('p99'), 'cost_worst': cost.get('worst'),
            'cost_infinite_count': cost.get('infinite_count'),
            'lyapunov_cost_mean': cost.get('lyapunov_mean'),
            'expected_cost': y.get('expected_cost'), 'method': y.get('method'),
            'order': y.get('order'), 'mc_samples': y.get('samples'), 'mc_seed': y.get('seed'),
            'status': y.get('status'), 'trace_y': y.get('trace_y'), 'p_norm': y.get('p_norm'),
            'solve_time_s': y.get('solve_time_s'), 'lmi_size': y.get('lmi_size'),
            'certified_mass': y.get('certified_mass'),
            'scenario_epsilon': y.get('scenario_epsilon'),
            'worst_case_gap': y.get('worst_case_gap'),
            'warnings': ' | '.join(s['warnings']),
        }
        rows.append(row)
    return rows


# -- plots -------------------------------------------------------------------------------------

_METHOD_COLORS = {'pc': 'tab:blue', 'mc': 'tab:orange', 'worst_case': '0.15'}
_OTHER_COLORS = ('tab:red', 'tab:green', 'tab:purple', 'tab:brown', 'tab:pink', 'tab:olive',
                 'tab:cyan', 'tab:gray')


def _colors(designs: Sequence[DesignResult]) -> list[str]:
    used: set[str] = set()
    out = []
    others = iter(_OTHER_COLORS * (1 + len(designs) // len(_OTHER_COLORS)))
    for d in designs:
        method = (d.summary['synthesis'] or {}).get('method')
        c = _METHOD_COLORS.get(str(method))
        if c is None or c in used:
            c = next(x for x in others if x not in used)
        used.add(c)
        out.append(c)
    return out


def _save(fig: Any, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    tmp = path.with_name(path.name + '.tmp')
    fig.savefig(tmp, format='png', dpi=110)
    os.replace(tmp, path)
    return path


def _title(comp: Comparison, what: str) -> str:
    hashes = ', '.join(comp.model_hashes) or 'unknown'
    return f'{what}: model {hashes}'


def _plot_mean_square(comp: Comparison, colors: list[str], path: Path) -> Path | None:
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    drawn = [(d, c) for d, c in zip(comp.designs, colors, strict=True)
             if d.t is not None and d.mean_square is not None]
    if not drawn:
        return None
    fig = Figure(figsize=(13, 6.2), layout='constrained')
    ax = fig.add_subplot()
    handles = []
    for i, (d, c) in enumerate(drawn):
        # Later curves thinner, so that designs that coincide still show every colour.
        lw = max(3.0 - 0.5 * i, 1.2)
        ax.plot(d.t, d.mean_square, color=c, lw=lw)
        text = [f'{d.label} ({d.data.samples} plants'
                + (', cut off)' if d.data.truncated else ')')]
        fit = d.summary['decay']
        if fit and fit['rate'] is not None:
            tt = np.linspace(fit['t_start'], fit['t_end'], 20)
            ax.plot(tt, np.exp(fit['intercept'] - fit['rate'] * tt), color=c, ls=':', lw=2.5)
            text.append(f'fitted rate {fit["rate"]:.3g} /s')
        if d.bound is not None:
            cert = d.summary['certificate']
            ax.plot(d.t, d.bound, color=c, ls='--', lw=1.4)
            text.append(f'α = {cert["alpha"]:.3g} /s, κ(P) = {cert["kappa"]:.2g}')
        handles.append(Line2D([], [], color=c, lw=lw, label='\n   '.join(text)))
    ax.set_yscale('log')
    ax.set_xlabel('time t [s]')
    ax.set_ylabel('E‖x‖², mean over the sample plants [squared state units]')
    ax.grid(True, which='both', alpha=0.3)
    styles = [Line2D([], [], color='0.4', lw=2, label='E‖x‖² of the run'),
              Line2D([], [], color='0.4', lw=1.4, ls='--',
                     label='bound κ(P) E‖x0‖² e^(−αt)\n(report\'s P and α)'),
              Line2D([], [], color='0.4', lw=2.5, ls=':',
                     label=f'least-squares fit of log E‖x‖²\n(last {100 * comp.tail:g}% '
                           'of the horizon)')]
    blank = Line2D([], [], color='none', label=' ')
    # One legend (constrained layout makes room for one): the designs, then the line styles.
    ax.legend(handles=[*handles, blank, *styles], fontsize=8, loc='upper left',
              bbox_to_anchor=(1.01, 1), title='design (colour) and curve (style)',
              title_fontsize=9, labelspacing=0.8)
    fig.suptitle(_title(comp, 'Mean-square state and its EMS bound'))
    ax.set_title('A bound holds for the plants whose Δ lies in its design\'s certified region '
                 '(see report.md), not necessarily for every plant.', fontsize=8, color='0.3')
    return _save(fig, path)


def _cost_panel(ax: Any, drawn: list[tuple[DesignResult, str]], title: str) -> None:
    vals = np.concatenate([d.cost[np.isfinite(d.cost) & (d.cost > 0)] for d, _ in drawn])
    lo, hi = float(vals.min()), float(vals.max())
    if hi <= lo:
        lo, hi = lo / 1.5, hi * 1.5
    bins = np.geomspace(lo, hi, 50)
    for d, c in drawn:
        fin = d.cost[np.isfinite(d.cost)]
        n_inf = int((~np.isfinite(d.cost)).sum())
        extra = f', {n_inf} diverged (inf) not shown' if n_inf else ''
        mean = d.summary['cost']['mean']
        mean_txt = f', mean {mean:.4g}' if mean is not None and math.isfinite(mean) else ''
        ax.hist(fin, bins=bins, histtype='step', lw=1.8, color=c,
                label=f'{d.label} ({fin.size} plants{extra}{mean_txt})')
        if mean_txt:
            ax.axvline(mean, color=c, ls='--', lw=1.2)
    ax.set_xscale('log')
    ax.set_ylabel('number of plants')
    ax.grid(True, which='both', alpha=0.3)
    ax.set_title(title, fontsize=10)


def _plot_cost(comp: Comparison, colors: list[str], path: Path) -> Path | None:
    from matplotlib.figure import Figure

    drawn = [(d, c) for d, c in zip(comp.designs, colors, strict=True) if d.cost is not None
             and np.any(np.isfinite(d.cost) & (d.cost > 0))]
    if not drawn:
        return None
    # A destabilising gain costs orders of magnitude more and would squeeze the others
    # into a few bins: they get a second panel of their own.
    med = {d.label: quantile(d.cost, 0.5) for d, _ in drawn}
    best = min(med.values())
    near = [(d, c) for d, c in drawn if med[d.label] <= 10 * best]
    zoom = len(near) < len(drawn)
    fig = Figure(figsize=(13, 9 if zoom else 5.5), layout='constrained')
    axes = fig.subplots(2 if zoom else 1, 1, squeeze=False)[:, 0]
    T = {round(d.summary['horizon_s'], 9) for d, _ in drawn}
    horizon = f'T = {T.pop():g} s' if len(T) == 1 else 'T = each run\'s horizon'
    _cost_panel(axes[0], drawn, 'All designs (dashed: mean)')
    if zoom:
        _cost_panel(axes[1], near, 'The designs within 10x of the lowest median cost')
    for ax in axes:
        ax.set_xlabel(f'cost per plant ∫₀ᵀ xᵀQx + uᵀRu dt ({horizon}) [cost units]')
        ax.legend(fontsize=8, loc='upper left', bbox_to_anchor=(1.01, 1))
    fig.suptitle(_title(comp, 'Empirical cost of the sample plants'))
    return _save(fig, path)


def _plot_eigenvalues(comp: Comparison, colors: list[str], path: Path) -> Path | None:
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    drawn = [(d, c) for d, c in zip(comp.designs, colors, strict=True)
             if d.max_real_eig is not None]
    if not drawn:
        return None
    # One row per design, each on its own scale: the designs' margins differ by far
    # less than a destabilising gain's distance from them.
    one_d = all(d.data.deltas is not None and d.data.deltas.shape[1] == 1 for d, _ in drawn)
    cols = 2 if one_d else 1
    fig = Figure(figsize=(12 if one_d else 8, 1.3 + 2.1 * len(drawn)), layout='constrained')
    axes = fig.subplots(len(drawn), cols, squeeze=False)
    name = next((d.data.model.names[0] for d, _ in drawn if d.data.model is not None), 'Δ')
    for i, (d, c) in enumerate(drawn):
        mre = d.max_real_eig
        st = d.summary['stability']
        ax = axes[i, 0]
        ax.hist(mre, bins=30, color=c, alpha=0.75)
        ax.xaxis.set_major_locator(MaxNLocator(7))
        lo, hi = float(mre.min()), float(mre.max())
        pad = max(0.05 * (hi - lo), 1e-6 * max(abs(lo), abs(hi), 1.0))
        if lo - 3 * pad <= 0 <= hi + 3 * pad:
            ax.axvline(0, color='k', ls='--', lw=1, label='stability boundary')
            ax.legend(fontsize=7, loc='upper left')
        ax.set_title(f'{d.label}: {100 * st["stable_fraction"]:.1f}% of {mre.size} plants '
                     f'stable; max Re λ in [{lo:.4g}, {hi:.4g}]', fontsize=9, color=c)
        ax.set_ylabel('plants')
        ax.grid(True, alpha=0.3)
        if i == len(drawn) - 1:
            ax.set_xlabel('max Re λ(A(Δ_s) + B(Δ_s)K) of a plant [1/s]')
        if one_d:
            ax2 = axes[i, 1]
            delta = d.data.deltas[:, 0]
            order = np.argsort(delta)
            ax2.plot(delta[order], mre[order], color=c, lw=1.5, marker='.', ms=3)
            region = (d.summary['certificate'] or {}).get('certified_region') or {}
            try:
                blo, bhi = (float(b) for b in region['bounds'][0])
            except (KeyError, TypeError, ValueError, IndexError):
                pass
            else:
                ax2.axvspan(blo, bhi, color=c, alpha=0.08, label='certified interval')
                ax2.legend(fontsize=7, loc='best')
            if lo - 3 * pad <= 0 <= hi + 3 * pad:
                ax2.axhline(0, color='k', ls='--', lw=1)
            ax2.set_ylabel('max Re λ [1/s]')
            ax2.grid(True, alpha=0.3)
            ax2.set_title(f'{d.label}: against the plant\'s parameter {name}', fontsize=9,
                          color=c)
            if i == len(drawn) - 1:
                ax2.set_xlabel(f'parameter {name} of the plant')
    fig.suptitle(_title(comp, 'Largest real part of the closed-loop eigenvalues (< 0: stable)'))
    return _save(fig, path)


def _mass_references(model: UncertainModel) -> list[tuple[str, FloatArray, FloatArray, str]]:
    """Return reference curves of the certified mass for one affine parameter (NUMERICS.md §7).

    PC order N certifies the interval of its extreme Gauss nodes; MC with S samples
    certifies [min, max] of the samples, of expected mass (S − 1)/(S + 1).
    """
    if model.d != 1 or not model.affine:
        return []
    from .pc import gauss_rule

    dens = model.parameters[0].density
    rows = 2 * model.n + model.m
    orders = np.arange(1, 41)
    mass = []
    for N in orders:
        nodes, _ = gauss_rule(dens, int(N) + 1)
        mass.append(float(dens.cdf(nodes[-1]) - dens.cdf(nodes[0])))
    S = np.unique(np.geomspace(2, 5000, 60).astype(int))
    return [('PC of order N: mass of [λ_min, λ_max]', (orders + 1) * rows, np.array(mass),
             'tab:blue'),
            ('MC with S samples: expected mass (S−1)/(S+1)', S * rows, (S - 1) / (S + 1),
             'tab:orange')]


def _plot_mass(comp: Comparison, colors: list[str], path: Path) -> Path | None:
    from matplotlib.figure import Figure

    def number(v: Any) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

    drawn = [(d, c) for d, c in zip(comp.designs, colors, strict=True)
             if d.summary['synthesis'] and number(d.summary['synthesis']['certified_mass'])
             and number(d.summary['synthesis']['lmi_size'])
             and d.summary['synthesis']['lmi_size'] > 0]
    if not drawn:
        return None
    fig = Figure(figsize=(9, 5.5), layout='constrained')
    ax = fig.add_subplot()
    model = next((d.data.model for d, _ in drawn if d.data.model is not None), None)
    if model is not None:
        for lab, x, y, c in _mass_references(model):
            ax.plot(x, y, color=c, lw=1, alpha=0.45, label=lab)
    markers = {'pc': 'o', 'mc': 's', 'worst_case': 'D'}
    names: dict[tuple[int, float], tuple[list[str], str]] = {}
    for d, c in drawn:
        y = d.summary['synthesis']
        ax.scatter([y['lmi_size']], [y['certified_mass']], s=70, color=c, zorder=3,
                   marker=markers.get(y['method'], '^'), edgecolors='k',
                   label=f'{d.label}: mass {y["certified_mass"]:.4f}, {y["lmi_size"]} rows')
        key = (int(y['lmi_size']), round(float(y['certified_mass']), 9))
        names.setdefault(key, ([], c))[0].append(d.label)
    for (x, y), (labels, c) in names.items():  # one annotation per point
        ax.annotate(', '.join(labels), (x, y), xytext=(6, -12), textcoords='offset points',
                    fontsize=8, color=c)
    ax.set_xscale('log')
    ax.set_xlabel('problem size: LMI rows as the paper writes it: (N+1)(2n+m) for PC of order '
                  'N, S(2n+m) for MC,\n(number of box vertices)(2n+m) for the worst case')
    ax.set_ylabel('certified mass: P(Δ in the certified region)')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8, loc='lower right')
    ax.set_title(_title(comp, 'Certified mass against problem size'))
    return _save(fig, path)


def plot_comparison(comp: Comparison, out_dir: str | os.PathLike[str]) -> dict[str, Path]:
    """Draw the comparison's plots as PNG files in ``out_dir`` (see :data:`PLOT_NAMES`).

    ``E‖x‖²`` against t (log scale, bounds dashed in the design's colour, fits dotted),
    the cost histogram, the distribution of the largest closed-loop real part per
    design, and the certified mass against problem size for the designs with a
    report. A plot without data is skipped.

    Returns
    -------
    dict
        Plot name -> the PNG written.

    Raises
    ------
    ImportError
        If matplotlib is not installed.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    colors = _colors(comp.designs)
    files = {}
    for key, fn in (('mean_square', _plot_mean_square), ('cost', _plot_cost),
                    ('eigenvalues', _plot_eigenvalues), ('certified_mass', _plot_mass)):
        p = fn(comp, colors, out / PLOT_NAMES[key])
        if p is not None:
            files[key] = p
    return files


# -- outputs ---------------------------------------------------------------------------------

def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text(text)
    os.replace(tmp, path)


def _csv_text(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, lineterminator='\n')
    w.writeheader()
    for r in rows:
        w.writerow({k: ('' if v is None else repr(v) if isinstance(v, float) else v)
                    for k, v in r.items()})
    return buf.getvalue()


def _report_md(comp: Comparison, plots: Mapping[str, Path], warnings: Sequence[str]) -> str:
    hashes = ', '.join(comp.model_hashes) or 'unknown'
    lines = [f'# Design comparison: model {hashes}', '']
    lines.append('| design | run | plants | dt [s] | steps read |')
    lines.append('|:---|:---|---:|---:|---:|')
    for d in comp.designs:
        s = d.summary
        lines.append(f'| {d.label} | `{s["path"]}` | {s["samples"]} | {s["dt"]} | '
                     f'{s["steps_read"]} of {s["steps_expected"]}'
                     f'{" (cut off)" if s["truncated"] else ""} |')
    lines.append('')
    crn = {True: 'yes: every run simulated the same model on the same Δ draws and initial '
                 'states.',
           False: '**no**: the runs differ in model, Δ draws or initial states (see the '
                  'warnings), so differences between designs mix with sampling noise.',
           None: 'unknown (a run lacks its Δ draws or initial states, or there is one run).'}
    lines += [f'Common random numbers: {crn[comp.common_random_numbers]}', '']
    if warnings:
        lines += ['## Warnings', '']
        lines += [f'- {w}' for w in warnings]
        lines.append('')
    for heading, title, head, rows in _tables(comp):
        lines += [f'## {heading}', '', title, '', _md_table(head, rows), '']
    lines += ['## Certificates', '']
    for d in comp.designs:
        c = d.summary['certificate']
        lines.append(f'- **{d.label}**: ' + (c['statement'] if c else
                                              'no certificate (no report with P and α).'))
    lines += ['', 'The bound is the seed paper\'s EMS bound E‖x‖² ≤ κ(P) E‖x0‖² e^(−αt), '
              'κ(P) = λ_max(P)/λ_min(P). It is guaranteed for plants whose closed loop '
              'satisfies AᵀP + PA + αP ⪯ 0, which every Δ of the certified region does; a '
              'sample plant outside the region may break it, so the bound need not hold '
              'for the mean over all plants.', '']
    lines += ['## Decay rate', '']
    for d in comp.designs:
        f = d.summary['decay']
        if not f or f['rate'] is None:
            lines.append(f'- **{d.label}**: no fit (too few positive values of E‖x‖²).')
            continue
        alpha = f.get('certified_alpha')
        vs = (f'; certified α = {alpha:.4g} /s ({"met" if f["exceeds_alpha"] else "NOT met"})'
              if alpha is not None else '')
        slow = (f'; slowest plant 2|max Re λ| = {f["slowest_plant_rate"]:.4g} /s'
                if f.get('slowest_plant_rate') is not None else '')
        lines.append(f'- **{d.label}**: fitted rate {f["rate"]:.4g} /s, least squares on '
                     f'log E‖x‖² over t in [{f["t_start"]:g}, {f["t_end"]:g}] s '
                     f'({f["points"]} points, rms residual {f["rms_residual"]:.2g}){vs}{slow}.')
    lines.append('')
    if plots:
        lines += ['## Plots', '']
        captions = {'mean_square': 'E‖x‖² against time, with the certified bounds (dashed)',
                    'cost': 'Cost of the sample plants over the horizon',
                    'eigenvalues': 'Largest real part of the closed-loop eigenvalues',
                    'certified_mass': 'Certified mass against problem size'}
        for key, p in plots.items():
            lines += [f'![{captions[key]}]({p.name})', '']
    lines += ['Files: [compare.json](compare.json) (everything, per-plant values included), '
              '[compare.csv](compare.csv) (one row per design).', '']
    return '\n'.join(lines)


def write_outputs(comp: Comparison, out_dir: str | os.PathLike[str], *, plots: bool = True
                  ) -> tuple[dict[str, Path], list[str]]:
    """Write the comparison: PNG plots, ``compare.json``, ``compare.csv`` and ``report.md``.

    Parameters
    ----------
    comp
        The comparison.
    out_dir
        The output directory (created if missing).
    plots
        Draw the PNG plots (needs matplotlib; without it they are skipped with a warning).

    Returns
    -------
    files : dict
        Name (``json``, ``csv``, ``report`` and the plot names) -> path written.
    warnings : list of str
        Every warning of the comparison, and any about the outputs.

    Raises
    ------
    OSError
        If the directory or a file cannot be written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    warnings = comp.all_warnings()
    png: dict[str, Path] = {}
    if plots:
        try:
            png = plot_comparison(comp, out)
        except ImportError as exc:
            warnings.append(f'no plots: matplotlib is not available ({exc})')
    for key, name in PLOT_NAMES.items():
        if key not in png:
            # A plot of an earlier comparison in the same directory would mislead.
            (out / name).unlink(missing_ok=True)
    doc = comp.to_dict()
    doc['warnings'] = warnings
    doc['files'] = {k: str(p) for k, p in png.items()}
    files: dict[str, Path] = {'json': out / JSON_NAME, 'csv': out / CSV_NAME,
                              'report': out / REPORT_NAME}
    doc['files'].update({k: str(p) for k, p in files.items()})
    _write_text(files['json'], json.dumps(doc, indent=1, allow_nan=False) + '\n')
    _write_text(files['csv'], _csv_text(to_jsonable(csv_rows(comp))))
    _write_text(files['report'], _report_md(comp, png, warnings))
    files.update(png)
    return files, warnings
