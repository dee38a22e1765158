"""The seed paper's figure: ||P*|| against problem size, polynomial chaos against Monte Carlo.

The sweep solves Theorem 3 (max tr Y) for PC orders ``1..20`` (deterministic,
one solve each), for Monte-Carlo sample sizes ``S`` with ``repeats``
independent draws each (seed ``1000 S + repeat``, NUMERICS.md §7) and, for
bounded support, once for the worst-case (vertex) design, the limit both
converge to (NUMERICS.md §6).

Every solve becomes one row of a CSV file (:data:`CSV_COLUMNS`), appended and
flushed as soon as it is done, so an interrupted sweep leaves a valid file and
a rerun skips every solve already in it (:class:`SolveLog`). The solves run
in a local process pool or on a Dask distributed cluster
(:func:`run_sweep`); a solve depends on its :class:`SolveSpec` alone, so the
floats do not depend on the executor.

:func:`headline` measures the paper's claim; :func:`plot_figure` draws it,
with the certified mass that explains it (§7): PC of order p certifies the
interval between its extreme Gauss nodes, MC the hull of its samples.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import socket
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from .model import UncertainModel
from .synthesis import SynthesisError, synthesize

__all__ = [
    'CSV_COLUMNS', 'VOLATILE_COLUMNS', 'CSV_NAME', 'FIGURE_NAME', 'SUMMARY_NAME', 'MAX_REPEATS',
    'SolveSpec', 'mc_seed', 'sweep_specs', 'solve_one', 'SolveLog', 'read_solves',
    'Progress', 'SweepRun', 'run_sweep', 'select_rows', 'size_statistics', 'headline',
    'format_headline', 'plot_figure',
]

CSV_NAME = 'solves.csv'
FIGURE_NAME = 'figure.png'
SUMMARY_NAME = 'summary.json'
#: The seed convention ``1000 S + repeat`` gives distinct seeds for at most this many repeats.
MAX_REPEATS = 1000

#: Columns of the solve log, one row per solve.
CSV_COLUMNS = (
    'method',            # pc, mc or worst_case
    'order',             # PC order (pc only)
    'samples',           # Monte-Carlo sample size S (mc only)
    'repeat',            # Monte-Carlo repeat index (mc only)
    'seed',              # numpy default_rng seed, 1000 S + repeat (mc only)
    'reduce',            # true: only the hull vertices of the points were imposed (exact)
    'model_hash',        # UncertainModel.hash of the model solved
    'lmi_size',          # rows of the LMI as the paper writes it: (N+1)(2n+m) or S(2n+m)
    'n_variables',       # scalar decision variables of the program actually solved
    'points',            # Gauss nodes / samples / vertices before hull reduction
    'hull_vertices',     # points imposed after the reduction (empty without it)
    'status',            # optimal, infeasible, inaccurate, failed, error, ...
    'trace_y',           # tr Y*
    'p_norm',            # ||P*||_2, the figure the seed paper plots
    'trace_p',           # tr P*
    'certified_mass',    # probability of the set where the certificate holds exactly
    'certified_bounds',  # that set's bounding box in Δ, JSON [[lo, hi], ...]
    'worst_case_gap',    # (tr Y* - tr Y*_worst case) / tr Y*_worst case
    'scenario_epsilon',  # Calafiore-Campi violation bound (mc only)
    'max_real_eig',      # max Re eig(A(Δ) + B(Δ)K) on the verification set
    'robustly_stable',   # true when that is < 0 everywhere on the set
    'solver',            # the solver that answered, with any fallback
    'solve_time_s',      # time inside the solver(s)
    'wall_time_s',       # wall time of the whole synthesize call in the worker
    'worker',            # host:pid that ran the solve
    'reason',            # why, when the status is not optimal; notes otherwise
)
_INT = ('order', 'samples', 'repeat', 'seed', 'lmi_size', 'n_variables', 'points',
        'hull_vertices')
_FLOAT = ('trace_y', 'p_norm', 'trace_p', 'certified_mass', 'worst_case_gap',
          'scenario_epsilon', 'max_real_eig', 'solve_time_s', 'wall_time_s')
_BOOL = ('reduce', 'robustly_stable')
#: Columns that differ between executors and runs of the same solve.
VOLATILE_COLUMNS = ('solve_time_s', 'wall_time_s', 'worker')


# -- solves -----------------------------------------------------------------------------

def mc_seed(samples: int, repeat: int) -> int:
    """Return the seed of Monte-Carlo repeat ``repeat`` at size ``samples``: 1000 S + repeat."""
    return 1000 * int(samples) + int(repeat)


@dataclass(frozen=True)
class SolveSpec:
    """One solve of the sweep.

    Attributes
    ----------
    method
        ``'pc'``, ``'mc'`` or ``'worst_case'``.
    order
        PC order (``pc`` only).
    samples, repeat, seed
        Monte-Carlo size, repeat index and seed (``mc`` only).
    reduce
        Impose only the hull vertices of the points (exact, and fast).
    """

    method: str
    order: int | None = None
    samples: int | None = None
    repeat: int | None = None
    seed: int | None = None
    reduce: bool = True

    @property
    def key(self) -> tuple[str, int | None, int | None, int | None, bool]:
        """Return what identifies the solve in the log: method, order, samples, seed, reduce."""
        return (self.method, self.order, self.samples, self.seed, self.reduce)


def _row_key(row: dict[str, Any]) -> tuple[Any, ...]:
    return (row['method'], row['order'], row['samples'], row['seed'], row['reduce'])


def sweep_specs(orders: Iterable[int], samples: Iterable[int], repeats: int, *,
                reduce: bool = True, worst_case: bool = True) -> list[SolveSpec]:
    """Return the solves of a sweep: worst case first, then PC by order, then MC by size.

    Parameters
    ----------
    orders
        PC orders, each >= 0.
    samples
        Monte-Carlo sample sizes, each >= 1.
    repeats
        Independent Monte-Carlo repeats per size, 1..:data:`MAX_REPEATS`.
    reduce
        Hull reduction flag of every solve.
    worst_case
        Include the worst-case (vertex) design (it needs bounded support).

    Returns
    -------
    list of SolveSpec

    Raises
    ------
    ValueError
        Naming the argument, on an order < 0, a size < 1 or repeats out of range.
    """
    orders = sorted(set(int(o) for o in orders))
    sizes = sorted(set(int(s) for s in samples))
    if any(o < 0 for o in orders):
        raise ValueError(f'orders must be >= 0, got {min(orders)}')
    if any(s < 1 for s in sizes):
        raise ValueError(f'samples must be >= 1, got {min(sizes)}')
    if sizes and not 1 <= repeats <= MAX_REPEATS:
        raise ValueError(f'repeats must be between 1 and {MAX_REPEATS} (seeds 1000 S + repeat '
                         f'must not collide), got {repeats}')
    specs = [SolveSpec('worst_case', reduce=reduce)] if worst_case else []
    specs += [SolveSpec('pc', order=o, reduce=reduce) for o in orders]
    specs += [SolveSpec('mc', samples=s, repeat=k, seed=mc_seed(s, k), reduce=reduce)
              for s in sizes for k in range(repeats)]
    return specs


def solve_one(model: UncertainModel, spec: SolveSpec) -> dict[str, Any]:
    """Solve one design of the sweep and return its row of the log.

    A design that cannot be posed, or any error in the solver, becomes a row
    with status ``error`` and the message in ``reason``: a sweep never stops at
    one solve.

    Parameters
    ----------
    model
        The uncertain model.
    spec
        What to solve.

    Returns
    -------
    dict
        One value per :data:`CSV_COLUMNS` entry (None when not applicable).
    """
    row: dict[str, Any] = dict.fromkeys(CSV_COLUMNS)
    row.update(method=spec.method, order=spec.order, samples=spec.samples, repeat=spec.repeat,
               seed=spec.seed, reduce=spec.reduce, model_hash=model.hash,
               worker=f'{socket.gethostname()}:{os.getpid()}')
    kwargs: dict[str, Any] = {'reduce': spec.reduce, 'objective': 'trace_y'}
    if spec.method == 'pc':
        kwargs['order'] = spec.order
    elif spec.method == 'mc':
        kwargs.update(samples=spec.samples, seed=spec.seed)
    t0 = time.perf_counter()
    try:
        r = synthesize(model, spec.method, **kwargs)
    except (SynthesisError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        row.update(status='error', reason=f'{type(exc).__name__}: {exc}',
                   wall_time_s=time.perf_counter() - t0)
        return row
    row['wall_time_s'] = time.perf_counter() - t0
    b = r.blocks
    v = r.verification
    bounds = r.certified_region.get('bounds') if r.certified_region else None
    row.update(
        lmi_size=b.get('lmi_size'), n_variables=r.n_variables, points=b.get('points'),
        hull_vertices=b.get('hull_vertices'), status=r.status, trace_y=r.trace_y,
        p_norm=r.p_norm, trace_p=None if r.P is None else float(np.trace(r.P)),
        certified_mass=r.certified_mass,
        certified_bounds=None if bounds is None else json.dumps([[float(x) for x in lh]
                                                                 for lh in bounds]),
        worst_case_gap=r.worst_case_gap, scenario_epsilon=r.scenario_epsilon,
        max_real_eig=v.get('max_real_eig'), robustly_stable=v.get('robustly_stable'),
        solver=r.solver, solve_time_s=r.solve_time_s, reason=r.reason)
    return _normalise(row)


def _normalise(row: dict[str, Any]) -> dict[str, Any]:
    """Return the row with plain Python values, exactly as reading it back from CSV gives."""
    out: dict[str, Any] = {}
    for k in CSV_COLUMNS:
        v = row.get(k)
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            out[k] = None
        elif k in _INT:
            out[k] = int(v)
        elif k in _FLOAT:
            out[k] = float(v)
        elif k in _BOOL:
            out[k] = bool(v)
        else:
            out[k] = str(v)
    return out


# -- the solve log ---------------------------------------------------------------------

def _encode(k: str, v: Any) -> str:
    if v is None:
        return ''
    if k in _BOOL:
        return 'true' if v else 'false'
    if k in _FLOAT:
        return repr(float(v))  # shortest repr: reads back to the same float
    return str(v)


def _decode(k: str, s: str) -> Any:
    if s == '':
        return None
    if k in _INT:
        return int(s)
    if k in _FLOAT:
        return float(s)
    if k in _BOOL:
        if s not in ('true', 'false'):
            raise ValueError(f'column {k}: expected true or false, got {s!r}')
        return s == 'true'
    return s


def read_solves(path: str | Path) -> list[dict[str, Any]]:
    """Read a solve log; a missing file is an empty log.

    A last line cut short (a run killed while writing) is ignored.

    Parameters
    ----------
    path
        The CSV file.

    Returns
    -------
    list of dict
        One row per solve, typed as :func:`solve_one` returns them.

    Raises
    ------
    ValueError
        If the file is not a solve log (other columns, or a malformed row).
    """
    path = Path(path)
    if not path.exists():
        return []
    text = path.read_text(encoding='utf-8')
    if text and not text.endswith('\n'):
        text = text[:text.rfind('\n') + 1]  # a row cut short by a kill
    lines = text.splitlines(keepends=True)
    if not lines:
        return []
    reader = csv.reader(lines)
    header = next(reader)
    if tuple(header) != CSV_COLUMNS:
        raise ValueError(f'{path}: not a solve log of this version (columns {header[:4]}...); '
                         'use another --out directory')
    rows = []
    for n, fields in enumerate(reader, start=2):
        if len(fields) != len(CSV_COLUMNS):
            raise ValueError(f'{path}:{n}: expected {len(CSV_COLUMNS)} fields, got {len(fields)}')
        try:
            rows.append({k: _decode(k, s) for k, s in zip(CSV_COLUMNS, fields, strict=True)})
        except ValueError as exc:
            raise ValueError(f'{path}:{n}: {exc}') from None
    return rows


class SolveLog:
    """The CSV log of a sweep: read what is done, append each new solve and flush it.

    Each row is written with a single write and flushed (and fsync'ed), so an
    interrupted sweep leaves a valid log. ``close()`` is idempotent; ``with``
    closes.

    Parameters
    ----------
    path
        The CSV file; created with a header when missing.
    model_hash
        The hash of the model being swept. A log holding another model's
        solves is refused.

    Raises
    ------
    ValueError
        If the file is not a solve log, or holds another model's solves.
    """

    def __init__(self, path: str | Path, model_hash: str):
        self.path = Path(path)
        self.rows = read_solves(self.path)
        other = {r['model_hash'] for r in self.rows} - {model_hash}
        if other:
            raise ValueError(f'{self.path} holds solves of another model (hash '
                             f'{sorted(other)[0]}, this one is {model_hash}); use another --out')
        self._done = {_row_key(r) for r in self.rows}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh: IO[str] | None = open(self.path, 'a+', encoding='utf-8', newline='')
        # Drop a row (or header) cut short by a kill, so that rows start on a new line.
        self._fh.seek(0)
        data = self._fh.read()
        keep = len(data[:data.rfind('\n') + 1].encode('utf-8'))
        if keep != len(data.encode('utf-8')):
            self._fh.truncate(keep)
        if keep == 0:
            self._write([list(CSV_COLUMNS)])
        self.appended = 0

    def done(self, spec: SolveSpec) -> bool:
        """Return True when the log already holds this solve."""
        return spec.key in self._done

    def append(self, row: dict[str, Any]) -> None:
        """Append one row and flush it to disk."""
        if self._fh is None:
            raise ValueError(f'{self.path}: the log is closed')
        row = _normalise(row)
        self._write([[_encode(k, row[k]) for k in CSV_COLUMNS]])
        self.rows.append(row)
        self._done.add(_row_key(row))
        self.appended += 1

    def _write(self, records: list[list[str]]) -> None:
        assert self._fh is not None
        buf = _CsvLine()
        csv.writer(buf, lineterminator='\n').writerows(records)
        self._fh.write(buf.text)  # one write per row: a kill cannot interleave rows
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> SolveLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _CsvLine:
    """A tiny text sink for csv.writer."""

    def __init__(self) -> None:
        self.text = ''

    def write(self, s: str) -> int:
        self.text += s
        return len(s)


# -- progress ------------------------------------------------------------------------------

class Progress:
    """A progress bar on a stream: count, rate and ETA.

    On a terminal the bar is redrawn in place (at most ten times a second);
    otherwise a line is printed every ``every_s`` seconds or every 10 %.

    Parameters
    ----------
    total
        Number of steps.
    stream
        Where to write (default ``sys.stderr``); None disables output.
    label
        Text before the bar.
    every_s
        Seconds between lines when the stream is not a terminal.
    """

    def __init__(self, total: int, stream: IO[str] | None = sys.stderr, label: str = 'solves',
                 every_s: float = 5.0):
        self.total = int(total)
        self.count = 0
        self.stream = stream
        self.label = label
        self.every_s = every_s
        self.tty = bool(stream is not None and getattr(stream, 'isatty', lambda: False)())
        self.t0 = time.perf_counter()
        self._last = -math.inf
        self._last_decile = 0
        self._shown = 0  # count at the last output
        self._width = 0  # length of the last redrawn line
        self._closed = False

    def line(self) -> str:
        """Return the current progress text."""
        el = time.perf_counter() - self.t0
        rate = self.count / el if el > 0 else 0.0
        left = (self.total - self.count) / rate if rate > 0 else math.nan
        frac = self.count / self.total if self.total else 1.0
        bar = '#' * int(round(24 * frac))
        return (f'{self.label} [{bar:<24}] {self.count}/{self.total} {100 * frac:5.1f}% '
                f'{rate:6.1f}/s elapsed {_hms(el)} ETA {_hms(left)}')

    def update(self, n: int = 1) -> None:
        """Advance by ``n`` steps and redraw when due."""
        self.count += n
        if self.stream is None:
            return
        now = time.perf_counter()
        decile = int(10 * self.count / self.total) if self.total else 10
        if self.tty:
            if now - self._last >= 0.1 or self.count >= self.total:
                self._redraw()
                self._last = now
        elif now - self._last >= self.every_s or decile > self._last_decile:
            self.stream.write(self.line() + '\n')
            self.stream.flush()
            self._last, self._last_decile, self._shown = now, decile, self.count

    def _redraw(self) -> None:
        assert self.stream is not None
        text = self.line()
        self.stream.write('\r' + text.ljust(self._width))  # blank what a longer line left
        self.stream.flush()
        self._width, self._shown = len(text), self.count

    def close(self) -> None:
        """Finish the bar with the final count (idempotent)."""
        if self._closed or self.stream is None:
            return
        self._closed = True
        if self.tty:
            self._redraw()
            self.stream.write('\n')
        elif self.count != self._shown:
            self.stream.write(self.line() + '\n')
        self.stream.flush()


def _hms(s: float) -> str:
    if not math.isfinite(s):
        return '--:--'
    s = int(round(s))
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f'{h}:{m:02d}:{sec:02d}' if h else f'{m:02d}:{sec:02d}'


# -- executors -------------------------------------------------------------------------------

_WORKER_MODEL: UncertainModel | None = None


def _init_worker(model: UncertainModel) -> None:
    """Pool initializer: keep the model, and leave Ctrl-C to the parent (which cancels)."""
    global _WORKER_MODEL
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER_MODEL = model


def _pool_task(spec: SolveSpec) -> dict[str, Any]:
    assert _WORKER_MODEL is not None
    return solve_one(_WORKER_MODEL, spec)


def _run_pool(model: UncertainModel, specs: Sequence[SolveSpec], workers: int
              ) -> Iterator[dict[str, Any]]:
    import multiprocessing

    # spawn: fresh interpreters, whatever threads the parent runs (fork is unsafe then).
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context('spawn'),
                             initializer=_init_worker, initargs=(model,))
    ok = False
    try:
        pending = {ex.submit(_pool_task, s) for s in specs}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                yield f.result()
        ok = True
    finally:
        if not ok:
            # Interrupted (Ctrl-C, or the consumer stopped): drop queued solves and stop the
            # running ones now, rather than waiting for them (an unreduced solve takes ~30 s).
            procs = list(getattr(ex, '_processes', {}).values())
            ex.shutdown(wait=False, cancel_futures=True)
            for p in procs:
                p.terminate()
        ex.shutdown(wait=True)


def _run_dask(model: UncertainModel, specs: Sequence[SolveSpec], address: str
              ) -> Iterator[dict[str, Any]]:
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise ValueError(f'a Dask scheduler ({address}) needs dask[distributed] '
                         'installed') from None
    try:
        client = Client(address, timeout='10s')
    except (OSError, TimeoutError) as exc:
        raise ValueError(f'cannot connect to the Dask scheduler at {address}: {exc}') from None
    futures = []
    try:
        m = client.scatter(model, broadcast=True)
        futures = client.map(solve_one, [m] * len(specs), specs, pure=False)
        for f in as_completed(futures):
            yield f.result()
    finally:
        if futures:
            client.cancel(futures)
        client.close()


def _run_here(model: UncertainModel, specs: Sequence[SolveSpec]) -> Iterator[dict[str, Any]]:
    for s in specs:
        yield solve_one(model, s)


@dataclass
class SweepRun:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    rows
        Every row of the log for the requested solves (old and new), in the
        order of the specs.
    new
        Solves run now.
    skipped
        Solves found in the log and not run again.
    interrupted
        True when the sweep stopped early (Ctrl-C); the log holds the rows done.
    wall_time_s
        Wall time of the sweep.
    executor
        ``'pool (N workers)'``, ``'in-process'`` or ``'dask <address>'``.
    """

    rows: list[dict[str, Any]]
    new: int
    skipped: int
    interrupted: bool
    wall_time_s: float
    executor: str
    missing: list[SolveSpec] = field(default_factory=list)


def run_sweep(model: UncertainModel, specs: Sequence[SolveSpec], csv_path: str | Path, *,
              workers: int | None = None, scheduler: str | None = None,
              progress: IO[str] | None = sys.stderr,
              on_row: Callable[[dict[str, Any]], None] | None = None) -> SweepRun:
    """Run the solves not yet in the log, appending each to it as it completes.

    Parameters
    ----------
    model
        The uncertain model.
    specs
        The solves of the sweep (:func:`sweep_specs`).
    csv_path
        The solve log; solves already in it are skipped.
    workers
        Worker processes of the local pool (default ``os.cpu_count()``); 1 solves
        in this process.
    scheduler
        Address of a running Dask distributed scheduler (``tcp://host:port``);
        overrides ``workers``.
    progress
        Stream of the progress bar (None: silent).
    on_row
        Called with every new row.

    Returns
    -------
    SweepRun
        A Ctrl-C ends the sweep early with ``interrupted`` set, not with an exception.

    Raises
    ------
    ValueError
        If ``workers`` < 1, or the log is not a solve log of this model.
    """
    workers = (os.cpu_count() or 1) if workers is None else int(workers)
    if workers < 1:
        raise ValueError(f'workers must be >= 1, got {workers}')
    t0 = time.perf_counter()
    interrupted = False
    with SolveLog(csv_path, model.hash) as log:
        todo = [s for s in specs if not log.done(s)]
        skipped = len(specs) - len(todo)
        it: Iterator[dict[str, Any]]
        if scheduler:
            it, executor = _run_dask(model, todo, scheduler), f'dask {scheduler}'
            if not todo:
                it = iter(())
        elif workers == 1 or len(todo) <= 1:
            it, executor = _run_here(model, todo), 'in-process'
        else:
            w = min(workers, len(todo))
            it, executor = _run_pool(model, todo, w), f'pool ({w} workers)'
        bar = Progress(len(todo), progress, label=f'{len(todo)} solves ({executor})'
                       if todo else 'solves')
        if progress is not None and skipped:
            progress.write(f'{skipped} of {len(specs)} solves already in {log.path}: skipped\n')
        try:
            for row in it:
                log.append(row)
                bar.update()
                if on_row is not None:
                    on_row(row)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            close = getattr(it, 'close', None)
            if close is not None:
                close()
            bar.close()
        rows = select_rows(log.rows, specs)
    found = {_row_key(r) for r in rows}
    missing = [s for s in specs if s.key not in found]
    return SweepRun(rows, log.appended, skipped, interrupted, time.perf_counter() - t0,
                    executor, missing)


def select_rows(rows: Iterable[dict[str, Any]], specs: Sequence[SolveSpec]
                ) -> list[dict[str, Any]]:
    """Return the rows of the requested solves, in the order of ``specs`` (last row wins)."""
    by_key = {_row_key(r): r for r in rows}
    return [by_key[s.key] for s in specs if s.key in by_key]


# -- statistics and headline -----------------------------------------------------------------

def _ok(row: dict[str, Any]) -> bool:
    return row['status'] == 'optimal' and row['p_norm'] is not None


def size_statistics(rows: Iterable[dict[str, Any]]) -> dict[str, Any]:
    """Return the per-size statistics the figure plots.

    Parameters
    ----------
    rows
        Rows of the log.

    Returns
    -------
    dict
        ``worst_case``: its row or None; ``pc``: one entry per order (lmi_size,
        trace_y, p_norm, certified_mass, solve_time_s, status); ``mc``: one
        entry per sample size with ``n`` repeats, ``n_optimal``, and the mean,
        std (population, ddof 0, as in NUMERICS.md §7), 5th and 95th percentile
        of trace_y, p_norm, certified_mass, solve_time_s and wall_time_s over
        the optimal repeats.
    """
    rows = list(rows)
    wc = [r for r in rows if r['method'] == 'worst_case']
    pc = sorted((r for r in rows if r['method'] == 'pc'), key=lambda r: r['order'])
    out: dict[str, Any] = {
        'worst_case': wc[-1] if wc else None,
        'pc': [{k: r[k] for k in ('order', 'lmi_size', 'n_variables', 'trace_y', 'p_norm',
                                  'certified_mass', 'solve_time_s', 'wall_time_s', 'status')}
               for r in pc],
        'mc': [],
    }
    for S in sorted({r['samples'] for r in rows if r['method'] == 'mc'}):
        grp = [r for r in rows if r['method'] == 'mc' and r['samples'] == S]
        good = [r for r in grp if _ok(r)]
        e: dict[str, Any] = {'samples': S, 'lmi_size': max((r['lmi_size'] or 0) for r in grp)
                             or None, 'n': len(grp), 'n_optimal': len(good)}
        for k in ('trace_y', 'p_norm', 'certified_mass', 'solve_time_s', 'wall_time_s'):
            v = np.array([r[k] for r in good if r[k] is not None], dtype=float)
            e[k] = {
                'mean': float(v.mean()) if v.size else None,
                'std': float(v.std()) if v.size else None,
                'p05': float(np.quantile(v, 0.05)) if v.size else None,
                'p95': float(np.quantile(v, 0.95)) if v.size else None,
            }
        out['mc'].append(e)
    return out


def _settles(entries: list[tuple[Any, bool]]) -> Any:
    """Return the first x from which the criterion holds at x and at every larger x."""
    first = None
    for x, ok in entries:
        if ok and first is None:
            first = x
        elif not ok:
            first = None
    return first


def headline(rows: Iterable[dict[str, Any]], *, p_tol: float = 0.01, y_tol: float = 1e-3,
             confidence: float = 0.95, mass_order: int = 10) -> dict[str, Any]:
    """Measure the paper's claim: how large a problem PC and MC need to converge.

    Definitions (only solves with status ``optimal`` count as values):

    - The converged value is the worst-case (vertex) design's ||P*|| and tr Y*
      when its solve is in ``rows`` and optimal (bounded support, NUMERICS.md §6);
      otherwise the highest PC order's.
    - A design is *within* ``tol`` when ``|v - v_conv| / |v_conv| <= tol``.
    - PC needs the size of the lowest order from which that order and every
      higher order of the sweep are within the tolerance.
    - MC *in the mean* needs the smallest S from which, at that S and every
      larger one, the mean over the optimal repeats is within the tolerance.
    - MC *at 95 %* (``confidence``) needs the smallest S from which, at that S
      and every larger one, at least 95 % of all repeats run (a solve that is
      not optimal counts as a miss) are within the tolerance.
    - Sizes are ``lmi_size``; the ratio is MC size / PC size.
    - Equal certified mass: PC of order ``mass_order`` (or the highest order
      below it) against the smallest S whose mean certified mass is at least
      PC's; ``mc_samples_interpolated`` interpolates the MC mean mass
      log-linearly in S.

    Parameters
    ----------
    rows
        Rows of the log (one sweep).
    p_tol
        Relative tolerance on ||P*|| (default 1 %).
    y_tol
        Relative tolerance on tr Y* (default 0.1 %).
    confidence
        Fraction of repeats for the MC "at 95 %" figure.
    mass_order
        PC order of the equal-certified-mass comparison.

    Returns
    -------
    dict
        JSON-able; the keys are described by ``definitions`` inside it.
    """
    rows = list(rows)
    st = size_statistics(rows)
    wc = st['worst_case']
    pc = [e for e in st['pc'] if e['status'] == 'optimal' and e['p_norm'] is not None]
    if wc is not None and _ok(wc):
        ref = {'source': 'worst_case', 'p_norm': wc['p_norm'], 'trace_y': wc['trace_y'],
               'lmi_size': wc['lmi_size']}
    elif pc:
        ref = {'source': f'pc order {pc[-1]["order"]}', 'p_norm': pc[-1]['p_norm'],
               'trace_y': pc[-1]['trace_y'], 'lmi_size': pc[-1]['lmi_size'],
               'note': 'no optimal worst-case design (unbounded support?): the highest PC '
                       'order stands in for the limit, which for unbounded support need not '
                       'exist (NUMERICS.md §5)'}
    else:
        ref = {'source': None, 'p_norm': None, 'trace_y': None, 'lmi_size': None}

    def within(v: float | None, k: str, tol: float) -> bool:
        return v is not None and ref[k] is not None and abs(v - ref[k]) <= tol * abs(ref[k])

    # When the reference is the highest PC order, that order is trivially within: leave it out.
    ref_order = pc[-1]['order'] if ref['source'] not in (None, 'worst_case') else None
    pc_judged = [e for e in st['pc'] if e['order'] != ref_order]

    def criterion(k: str, tol: float) -> dict[str, Any]:
        pc_order = _settles([(e['order'], e['status'] == 'optimal' and within(e[k], k, tol))
                             for e in pc_judged])
        pc_size = next((e['lmi_size'] for e in st['pc'] if e['order'] == pc_order), None)
        mean_S = _settles([(e['samples'], within(e[k]['mean'], k, tol)) for e in st['mc']])
        frac = {}
        for e in st['mc']:
            grp = [r for r in rows if r['method'] == 'mc' and r['samples'] == e['samples']]
            frac[e['samples']] = sum(_ok(r) and within(r[k], k, tol) for r in grp) / len(grp)
        conf_S = _settles([(S, f >= confidence) for S, f in frac.items()])
        size = {e['samples']: e['lmi_size'] for e in st['mc']}
        mean_size = size.get(mean_S)
        conf_size = size.get(conf_S)
        return {
            'tolerance': tol,
            'pc_order': pc_order, 'pc_lmi_size': pc_size,
            'mc_mean_samples': mean_S, 'mc_mean_lmi_size': mean_size,
            'mc_confidence_samples': conf_S, 'mc_confidence_lmi_size': conf_size,
            'ratio_mean': None if not (pc_size and mean_size) else mean_size / pc_size,
            'ratio_confidence': None if not (pc_size and conf_size) else conf_size / pc_size,
            'mc_fraction_within': {str(S): f for S, f in frac.items()},
        }

    mass: dict[str, Any] | None = None
    cands = [e for e in pc if e['order'] <= mass_order and e['certified_mass'] is not None]
    mc_mass = [(e['samples'], e['certified_mass']['mean'], e) for e in st['mc']
               if e['certified_mass']['mean'] is not None]
    if cands and mc_mass:
        p = cands[-1]
        m_pc = p['certified_mass']
        hit = next(((S, m, e) for S, m, e in mc_mass if m >= m_pc), None)
        interp = None
        xs = np.log([S for S, _, _ in mc_mass])
        ms = np.array([m for _, m, _ in mc_mass])
        if ms.size >= 2 and ms.min() <= m_pc <= ms.max() and np.all(np.diff(ms) > 0):
            interp = float(np.exp(np.interp(m_pc, ms, xs)))
        mass = {
            'pc_order': p['order'], 'pc_lmi_size': p['lmi_size'], 'pc_certified_mass': m_pc,
            'pc_p_norm': p['p_norm'], 'pc_trace_y': p['trace_y'],
            'mc_samples': None if hit is None else hit[0],
            'mc_lmi_size': None if hit is None else hit[2]['lmi_size'],
            'mc_certified_mass_mean': None if hit is None else hit[1],
            'mc_p_norm_mean': None if hit is None else hit[2]['p_norm']['mean'],
            'mc_p_norm_std': None if hit is None else hit[2]['p_norm']['std'],
            'mc_trace_y_mean': None if hit is None else hit[2]['trace_y']['mean'],
            'ratio': None if hit is None or not p['lmi_size'] else
            hit[2]['lmi_size'] / p['lmi_size'],
            'mc_samples_interpolated': interp,
        }
    counts: dict[str, dict[str, int]] = {}
    others = []
    for r in rows:
        counts.setdefault(r['method'], {}).setdefault(r['status'], 0)
        counts[r['method']][r['status']] += 1
        if r['status'] != 'optimal':
            others.append({k: r[k] for k in ('method', 'order', 'samples', 'repeat', 'seed',
                                             'status', 'reason')})
    return {
        'converged': ref,
        'p_norm': criterion('p_norm', p_tol),
        'trace_y': criterion('trace_y', y_tol),
        'equal_mass': mass,
        'status_counts': counts,
        'not_optimal': others,
        'confidence': confidence,
        'definitions': {
            'converged': 'worst-case (vertex) design when bounded and optimal, else the '
                         'highest PC order',
            'within': '|v - v_conv| / |v_conv| <= tolerance',
            'pc': 'lowest order from which it and every higher order of the sweep are within',
            'mc_mean': 'smallest S from which, at it and every larger S, the mean over '
                       'optimal repeats is within',
            'mc_confidence': f'smallest S from which, at it and every larger S, at least '
                             f'{100 * confidence:g}% of the repeats are within (non-optimal '
                             'solves count as misses)',
            'size': 'lmi_size: (N+1)(2n+m) for PC of order N, S(2n+m) for MC',
            'ratio': 'MC lmi_size / PC lmi_size',
            'equal_mass': 'smallest S whose mean certified mass >= that of PC order '
                          f'{mass_order}; interpolated log-linearly in S',
        },
    }


def _fmt(v: Any, spec: str = '.4g') -> str:
    return '-' if v is None else format(v, spec)


def format_headline(h: dict[str, Any]) -> str:
    """Return the headline as a few lines of text."""
    ref = h['converged']
    lines = []
    if ref['source'] is None:
        return 'headline: no optimal solve to converge to'
    lines.append(f'converged values ({ref["source"]}): ||P*|| = {ref["p_norm"]:.6g}, '
                 f'tr Y* = {ref["trace_y"]:.6g}')
    if ref.get('note'):
        lines.append(f'note: {ref["note"]}')
    for k, name in (('p_norm', '||P*||'), ('trace_y', 'tr Y*')):
        c = h[k]
        tol = f'{100 * c["tolerance"]:g}%'
        pc = (f'PC order {c["pc_order"]} (LMI size {c["pc_lmi_size"]})'
              if c['pc_order'] is not None else 'PC: not within the sweep')
        mean = (f'MC mean S = {c["mc_mean_samples"]} (size {c["mc_mean_lmi_size"]}, '
                f'{_fmt(c["ratio_mean"], ".3g")}x PC)' if c['mc_mean_samples'] is not None
                else 'MC mean: not within the sweep')
        conf = (f'MC at {100 * h["confidence"]:g}% S = {c["mc_confidence_samples"]} '
                f'(size {c["mc_confidence_lmi_size"]}, {_fmt(c["ratio_confidence"], ".3g")}x PC)'
                if c['mc_confidence_samples'] is not None else
                f'MC at {100 * h["confidence"]:g}%: not within the sweep')
        lines.append(f'within {tol} of the converged {name}: {pc}; {mean}; {conf}')
    m = h['equal_mass']
    if m is not None:
        if m['mc_samples'] is None:
            mc = 'no swept S reaches it in the mean'
        else:
            mc = (f'MC needs S = {m["mc_samples"]} (size {m["mc_lmi_size"]}, '
                  f'{_fmt(m["ratio"], ".3g")}x; interpolated S = '
                  f'{_fmt(m["mc_samples_interpolated"], ".3g")}) for a mean mass of '
                  f'{m["mc_certified_mass_mean"]:.4f}, with ||P*|| = '
                  f'{m["mc_p_norm_mean"]:.5g} ± {m["mc_p_norm_std"]:.2g} against PC '
                  f'{m["pc_p_norm"]:.5g}')
        lines.append(f'equal certified mass: PC order {m["pc_order"]} (size {m["pc_lmi_size"]}) '
                     f'certifies {m["pc_certified_mass"]:.4f}; {mc}')
    counts = '; '.join(f'{meth}: ' + ', '.join(f'{n} {s}' for s, n in sorted(c.items()))
                       for meth, c in h['status_counts'].items())
    lines.append(f'statuses: {counts}')
    for r in h['not_optimal'][:10]:
        what = (f'order {r["order"]}' if r['method'] == 'pc' else
                f'S = {r["samples"]} seed {r["seed"]}' if r['method'] == 'mc' else '')
        lines.append(f'  NOT optimal: {r["method"]} {what}: {r["status"]}: '
                     f'{(r["reason"] or "")[:160]}')
    if len(h['not_optimal']) > 10:
        lines.append(f'  ... and {len(h["not_optimal"]) - 10} more (see the CSV)')
    return '\n'.join(lines)


# -- the figure ---------------------------------------------------------------------------------

def _mc_gaps(rows: list[dict[str, Any]], key: str, ref: float, q: float
             ) -> tuple[list[float], list[float], list[float]]:
    """Return, per MC size, the lmi_size, the mean's gap and the q-quantile of the gaps."""
    xs, mean_gap, q_gap = [], [], []
    for S in sorted({r['samples'] for r in rows if r['method'] == 'mc'}):
        grp = [r for r in rows if r['method'] == 'mc' and r['samples'] == S]
        v = np.array([r[key] for r in grp if _ok(r) and r[key] is not None], dtype=float)
        if not v.size:
            continue
        xs.append(max(r['lmi_size'] or 0 for r in grp))
        mean_gap.append(abs(float(v.mean()) - ref) / abs(ref))
        q_gap.append(float(np.quantile(np.abs(v - ref) / abs(ref), q)))
    return xs, mean_gap, q_gap


def plot_figure(rows: Iterable[dict[str, Any]], path: str | Path, *, title: str = '',
                n: int | None = None, m: int | None = None,
                head: dict[str, Any] | None = None) -> Path:
    """Draw the seed paper's figure with its companions and save it as a PNG.

    Panels, all against the LMI size: (1) ||P*||, the seed paper's figure (PC
    one point per order, MC mean ± std over repeats, the worst-case design as
    a horizontal line); (2) tr Y* likewise; (3) the relative distance of both
    to the converged value, where the headline's tolerances are judged; (4) the
    solve time; (5) the certified mass, which explains (1); (6) the headline.

    Parameters
    ----------
    rows
        Rows of the log (one sweep).
    path
        The PNG file (written atomically).
    title
        Figure title (name the model).
    n, m
        States and inputs, for the axis label ``(2n+m)``.
    head
        The :func:`headline` of the rows (computed when None).

    Returns
    -------
    Path
        The file written.
    """
    import textwrap

    from matplotlib.figure import Figure  # no pyplot: no GUI backend, no global state

    rows = list(rows)
    st = size_statistics(rows)
    wc = st['worst_case']
    wc_ok = wc is not None and _ok(wc)
    pc = [e for e in st['pc'] if e['status'] == 'optimal' and e['p_norm'] is not None]
    mc = [e for e in st['mc'] if e['n_optimal']]
    head = head if head is not None else headline(rows)
    conf = head['confidence']
    ref = head['converged']
    block = f'{2 * n + m}' if n is not None and m is not None else '(2n+m)'
    xlabel = (f'LMI size as the paper writes it:\n(N+1)·{block} rows for PC of order N, '
              f'S·{block} for MC with S samples')
    PC, MC, MCQ, WC = 'tab:blue', 'tab:orange', 'tab:red', 'k'
    pc_label = f'PC, orders {pc[0]["order"]}..{pc[-1]["order"]}' if pc else 'PC'
    reps = max((e['n'] for e in st['mc']), default=0)
    x_pc = [e['lmi_size'] for e in pc]
    x_mc = np.array([e['lmi_size'] for e in mc], dtype=float)
    mark = {'ms': 4, 'lw': 1.5}
    label_box = {'fc': 'white', 'ec': 'none', 'alpha': 0.75, 'pad': 1.0}

    fig = Figure(figsize=(19, 11), dpi=100, layout='constrained')
    axs = fig.subplots(2, 3)
    ax_p, ax_y, ax_gap = axs[0]
    ax_t, ax_mass, ax_txt = axs[1]

    def mc_errorbar(ax: Any, key: str, label: str) -> None:
        if mc:
            ax.errorbar(x_mc, [e[key]['mean'] for e in mc], yerr=[e[key]['std'] for e in mc],
                        color=MC, marker='s', capsize=3, label=label, zorder=3, **mark)

    def value_panel(ax: Any, key: str, fmt: str, name: str) -> None:
        if pc:
            ax.plot(x_pc, [e[key] for e in pc], color=PC, marker='o', label=pc_label, zorder=4,
                    **mark)
        mc_errorbar(ax, key, f'MC, mean ± std over {reps} repeats per S')
        if wc_ok:
            ax.axhline(wc[key], color=WC, ls='--', lw=1.2,
                       label=f'worst-case (vertex) design: {format(wc[key], fmt)}')
        c = head[key]
        for xs, col, txt in ((c['pc_lmi_size'], PC, f'PC order {c["pc_order"]}'),
                             (c['mc_mean_lmi_size'], MC, f'MC mean S={c["mc_mean_samples"]}'),
                             (c['mc_confidence_lmi_size'], MCQ,
                              f'MC {100 * conf:g}% S={c["mc_confidence_samples"]}')):
            if xs is not None:
                ax.axvline(xs, color=col, ls='-.', lw=0.9, alpha=0.8)
                ax.annotate(f'{txt}: within {100 * c["tolerance"]:g}%', (xs, 0.55),
                            xycoords=('data', 'axes fraction'), rotation=90, ha='center',
                            va='center', fontsize=8, color=col, bbox=label_box)
        ax.set_ylabel(name)
        ax.legend(fontsize=8, loc='lower right' if key == 'p_norm' else 'upper right')

    value_panel(ax_p, 'p_norm', '.2f', '||P*||₂')
    ax_p.set_title("(1) ||P*|| against problem size: the seed paper's figure", fontsize=11)
    value_panel(ax_y, 'trace_y', '.4f', 'tr Y*  (the objective, maximised)')
    ax_y.set_title('(2) tr Y* against problem size', fontsize=11)

    # (3) Distance to the converged value, where the headline's tolerances are judged.
    for key, ls, name in (('p_norm', '-', '||P*||'), ('trace_y', '--', 'tr Y*')):
        if ref[key] is None:
            continue
        r0 = abs(ref[key])
        if pc:
            ax_gap.plot(x_pc, [max(abs(e[key] - ref[key]) / r0, 1e-12) for e in pc], color=PC,
                        ls=ls, marker='o', ms=3, lw=1.2, label=f'{name}: PC')
        xs, mg, qg = _mc_gaps(rows, key, ref[key], conf)
        if xs:
            ax_gap.plot(xs, np.maximum(mg, 1e-12), color=MC, ls=ls, marker='s', ms=3, lw=1.2,
                        label=f'{name}: MC mean')
            ax_gap.plot(xs, np.maximum(qg, 1e-12), color=MCQ, ls=ls, marker='^', ms=3, lw=1.2,
                        label=f'{name}: MC, {100 * conf:g}% of repeats at or below')
        tol = head[key]['tolerance']
        ax_gap.axhline(tol, color='0.35', ls=ls, lw=0.9)
        ax_gap.annotate(f'{name} tolerance {100 * tol:g}%', (0.01, tol),
                        xycoords=('axes fraction', 'data'), ha='left', va='bottom', fontsize=8,
                        color='0.3')
    ax_gap.set_yscale('log')
    ax_gap.set_ylabel('|value − converged| / converged')
    src = {'worst_case': 'the worst-case design', None: 'none'}.get(ref['source'], ref['source'])
    ax_gap.set_title(f'(3) Distance to the converged value ({src})', fontsize=11)
    ax_gap.legend(fontsize=7.5, loc='lower left', ncol=2)

    # (4) What a solve costs.
    if pc:
        ax_t.plot(x_pc, [e['solve_time_s'] for e in pc], color=PC, marker='o',
                  label='PC, inside the solver', **mark)
        ax_t.plot(x_pc, [e['wall_time_s'] for e in pc], color=PC, ls='--', lw=1,
                  label='PC, whole synthesis (wall, with verification)')
    mc_errorbar(ax_t, 'solve_time_s', 'MC, inside the solver (mean ± std)')
    if mc:
        ax_t.plot(x_mc, [e['wall_time_s']['mean'] for e in mc], color=MC, ls='--', lw=1,
                  label='MC, whole synthesis (wall, mean)')
    reduced = [r['reduce'] for r in rows if r['reduce'] is not None]
    note = ('hull reduction on: only the extreme points are imposed\n'
            '(exact), so the cost does not grow with N or S' if reduced and all(reduced) else
            'every node or sample imposed (no hull reduction)')
    ax_t.set_yscale('log')
    lo, hi = ax_t.get_ylim()
    ax_t.set_ylim(lo, hi * (hi / lo) ** 0.6)  # headroom for the legend
    ax_t.set_ylabel('time per solve [s]')
    ax_t.set_title('(4) Solve time', fontsize=11)
    ax_t.legend(fontsize=8, loc='upper center', ncol=2, title=note, title_fontsize=8)

    # (5) The explanation of the seed's figure.
    if pc:
        ax_mass.plot(x_pc, [1 - e['certified_mass'] for e in pc], color=PC, marker='o',
                     label='PC of order N: the interval between its extreme Gauss nodes', **mark)
    if mc:
        ax_mass.errorbar(x_mc, [1 - e['certified_mass']['mean'] for e in mc],
                         yerr=[e['certified_mass']['std'] for e in mc], color=MC, marker='s',
                         capsize=3, label='MC with S samples: the hull [min, max] of the '
                         'samples (mean ± std)', **mark)
    mh = head.get('equal_mass')
    if mh is not None and mh['mc_lmi_size'] is not None:
        y_pc, y_mc = 1 - mh['pc_certified_mass'], 1 - mh['mc_certified_mass_mean']
        ax_mass.plot([mh['pc_lmi_size'], mh['mc_lmi_size']], [y_pc, y_mc], color='0.3', ls=':',
                     lw=1.2)
        ax_mass.annotate(
            f'equal mass: PC order {mh["pc_order"]} (size {mh["pc_lmi_size"]})\n'
            f'≈ MC S = {mh["mc_samples"]} (size {mh["mc_lmi_size"]}, {mh["ratio"]:.3g}x);\n'
            f'||P*|| {mh["pc_p_norm"]:.1f} against {mh["mc_p_norm_mean"]:.1f} '
            f'± {mh["mc_p_norm_std"]:.1f}', xy=(mh['pc_lmi_size'], y_pc), xytext=(0.97, 0.93),
            textcoords='axes fraction', ha='right', va='top', fontsize=8,
            arrowprops={'arrowstyle': '->', 'color': '0.3', 'lw': 0.8})
    ax_mass.set_yscale('log')
    ax_mass.set_ylabel('1 − certified mass  (probability left out)')
    lo, hi = ax_mass.get_ylim()
    ticks = [t for t in (0.5, 0.2, 0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001, 5e-4, 2e-4, 1e-4)
             if lo <= t <= hi]
    sec = ax_mass.secondary_yaxis('right')
    sec.set_yticks(ticks, labels=[f'{1 - t:g}' for t in ticks], fontsize=8)
    sec.set_ylabel('certified mass')
    ax_mass.set_title('(5) Why: each design certifies exactly the hull of its points',
                      fontsize=11)
    ax_mass.text(0.02, 0.03, 'PC or MC is the worst-case design on the hull of its LMI points\n'
                 '(NUMERICS §7): how far its extreme points reach counts,\nnot how many there '
                 'are. The worst case certifies mass 1.', transform=ax_mass.transAxes,
                 fontsize=8, va='bottom', color='0.25')
    ax_mass.legend(fontsize=8, loc='lower left', bbox_to_anchor=(0.0, 0.13))

    # (6) The headline, as printed.
    ax_txt.axis('off')
    text = '\n'.join(textwrap.fill(line, 64, subsequent_indent='    ')
                     for line in format_headline(head).splitlines())
    ax_txt.text(0.0, 1.0, text, transform=ax_txt.transAxes, va='top', ha='left', fontsize=9,
                family='monospace')
    d = head['definitions']
    defs = (f'within: {d["within"]}. PC: {d["pc"]}. MC mean: {d["mc_mean"]}. '
            f'MC at {100 * conf:g}%: {d["mc_confidence"]}. Size: {d["size"]}.')
    ax_txt.text(0.0, 0.0, textwrap.fill(defs, 90), transform=ax_txt.transAxes, va='bottom',
                ha='left', fontsize=7.5, color='0.3')
    ax_txt.set_title('(6) Problem size each method needs', fontsize=11)

    for ax in (ax_p, ax_y, ax_gap, ax_t, ax_mass):
        ax.set_xscale('log')
        ax.grid(True, which='both', alpha=0.3)
        ax.set_xlabel(xlabel, fontsize=8.5)
    fig.suptitle(title or 'Polynomial chaos against Monte-Carlo synthesis', fontsize=14)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + '.tmp')
    fig.savefig(tmp, format='png')
    os.replace(tmp, path)
    return path
