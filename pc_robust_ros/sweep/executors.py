"""Running a sweep: in this process, on a local process pool, or on a Dask cluster."""

from __future__ import annotations

import os
import signal
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from pc_robust_ros.core.errors import ArgumentError
from pc_robust_ros.core.model import UncertainModel

from .progress import Progress
from .solve_log import SolveLog
from .specs import SolveSpec, row_key, solve_one

__all__ = ['SweepRun', 'run_sweep', 'select_rows']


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
        raise ArgumentError(f'a Dask scheduler ({address}) needs dask[distributed] '
                            'installed') from None
    try:
        client = Client(address, timeout='10s')
    except (OSError, TimeoutError) as exc:
        raise ArgumentError(f'cannot connect to the Dask scheduler at {address}: {exc}') from None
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
    ArgumentError
        If ``workers`` < 1, or the log is not a solve log of this model.
    """
    workers = (os.cpu_count() or 1) if workers is None else int(workers)
    if workers < 1:
        raise ArgumentError(f'workers must be >= 1, got {workers}')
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
    found = {row_key(r) for r in rows}
    missing = [s for s in specs if s.key not in found]
    return SweepRun(rows, log.appended, skipped, interrupted, time.perf_counter() - t0,
                    executor, missing)


def select_rows(rows: Iterable[dict[str, Any]], specs: Sequence[SolveSpec]
                ) -> list[dict[str, Any]]:
    """Return the rows of the requested solves, in the order of ``specs`` (last row wins)."""
    by_key = {row_key(r): r for r in rows}
    return [by_key[s.key] for s in specs if s.key in by_key]
