"""The synthesis node's solve worker: one spawned process that a Ctrl-C does not reach.

A terminal's Ctrl-C (and ``ros2 launch``'s) sends SIGINT to the whole process group,
the worker included. A worker that took it printed ``Process SpawnProcess-1:`` and a
``KeyboardInterrupt`` traceback from ``call_queue.get``, one per node. Here the worker
ignores SIGINT from its first instruction on: the thread that starts it blocks SIGINT,
the spawned interpreter inherits the blocked mask (``fork_exec`` keeps it, and Python
never unblocks it), and the worker's initializer ignores SIGINT before it unblocks it,
so a SIGINT that came in between is dropped. The node stops the worker itself
(:meth:`SolvePool.close`).

The synthesis node's first worker is forked (:func:`fork_early`) before rclpy starts
its context, when the process has no thread but the main one: it starts with the
numerics already imported (a spawned worker imports them again, about 1 s of CPU).
Every later worker (a restart after the worker died, a lifecycle node's configure) is
spawned: never fork a process that runs DDS threads.

This module imports neither rclpy nor the node: the worker imports it to run
:func:`solve_job`, and needs only the numerics.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any

from pc_robust_ros.core.model import UncertainModel
from pc_robust_ros.params import design_arguments

from .executables import SINGLE_THREADED

__all__ = ['SolvePool', 'solve_job', 'fork_early', 'solve_pool', 'release_early']

#: Seconds close() waits for a terminated worker before it kills it.
TERMINATE_S = 5.0


def solve_job(model: UncertainModel, settings: dict[str, Any]) -> dict[str, Any]:
    """Run one synthesis (in the worker process); return the result as JSON values.

    The model comes as the node built it (pickled): the worker never reads or builds it.
    """
    from pc_robust_ros.core import PcRobustError, SynthesisResult, design

    try:
        r = design(model, settings['method'], **design_arguments(settings))
    except PcRobustError as exc:
        r = SynthesisResult.error(str(exc))
    except MemoryError as exc:
        r = SynthesisResult.error(
            f'out of memory: {str(exc).splitlines()[0] if str(exc) else exc!r}')
    return r.to_dict()


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _warm_up() -> bool:
    import pc_robust_ros.core  # noqa: F401 - import numpy, scipy, clarabel once

    return True


class SolvePool:
    """One worker process for solves; started at once and warmed up (imports done)."""

    def __init__(self, start: str = 'spawn') -> None:
        for var, value in SINGLE_THREADED.items():
            os.environ.setdefault(var, value)
        self._pool = ProcessPoolExecutor(max_workers=1, initializer=_ignore_sigint,
                                         mp_context=multiprocessing.get_context(start))
        # The pool starts its process in the submitting thread: block SIGINT there, so
        # that the child starts with it blocked (see the module docstring).
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            self._pool.submit(_warm_up)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)

    def submit(self, model: UncertainModel, settings: dict[str, Any]) -> Future:
        """Start one solve of the node's model; the future's result is :func:`solve_job`'s."""
        return self._pool.submit(solve_job, model, settings)

    def close(self) -> None:
        """End the worker (a solve in progress is dropped) and wait until it is gone."""
        pool = self._pool
        procs = list((getattr(pool, '_processes', None) or {}).values())
        # shutdown() drops the pool's reference to its manager thread: keep one to join.
        manager = getattr(pool, '_executor_manager_thread', None)
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            if proc.is_alive():
                proc.terminate()
        for proc in procs:
            proc.join(TERMINATE_S)
            if proc.is_alive():
                proc.kill()
                proc.join()
        # Join the manager thread now: left running into the interpreter's exit, it
        # closed its wake-up pipe while the exit handler wrote to it ("Exception ignored
        # ... OSError: [Errno 9] Bad file descriptor"), when the stop came while the
        # worker was still starting.
        if manager is not None:
            manager.join(TERMINATE_S)


_early: SolvePool | None = None


def fork_early() -> None:
    """Fork the first worker now, if this process has no thread but the main one.

    Call it before rclpy starts its context (DDS starts threads then; a fork of a
    process with threads can inherit a lock that some thread held). With any other
    thread running, nothing is forked and :func:`solve_pool` spawns a worker.
    """
    global _early
    if _early is not None or threading.active_count() > 1:
        return
    # SIGINT is held back until the pool is kept: a Ctrl-C now stops the node later,
    # by which time release_early() knows the worker.
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        _early = SolvePool('fork')
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def solve_pool() -> SolvePool:
    """Return the early worker (once), or else a newly spawned one."""
    global _early
    pool, _early = _early, None
    return pool if pool is not None else SolvePool()


def release_early() -> None:
    """End the early worker if no node took it (a node that failed to start)."""
    global _early
    pool, _early = _early, None
    if pool is not None:
        pool.close()
