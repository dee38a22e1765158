"""The node executables: a Ctrl-C that comes while a node still imports ends it quietly.

A node's modules (numpy, scipy, rclpy, the message packages) take 0.5-3 s to import
on a loaded machine. A SIGINT in that time used to end the node with a
KeyboardInterrupt traceback from deep inside an import (and exit status -2), or,
inside a C extension's initialisation, with an ImportError. The console scripts
therefore import the node's module with SIGINT held back and take a Ctrl-C that came
meanwhile as a stop once the imports are done; once the node runs,
:func:`~pc_robust_ros.nodes.parameters.run_node` handles the signal. Either
way a stop that the user asked for exits 0. SIGUSR1 prints every thread's stack to
stderr, from the first import on, and the node goes on (for a node that does not
stop or answer). The scripts in ``lib/pc_robust_ros`` come here too.
"""

from __future__ import annotations

import faulthandler
import importlib
import os
import signal

__all__ = ['synthesis_node', 'synthesis_lifecycle_node', 'f16_sim_node', 'SINGLE_THREADED']

#: The solve worker's matrices are small: BLAS threads only contend with the node's
#: executor and DDS threads for the cores (measured: slower, and erratic). numpy reads
#: these when it is imported: the synthesis node's executable sets them before its
#: imports (its worker is forked with numpy loaded), and a spawned worker inherits them.
SINGLE_THREADED = {'OPENBLAS_NUM_THREADS': '1', 'OMP_NUM_THREADS': '1', 'MKL_NUM_THREADS': '1'}


def _run(module: str, main: str = 'main') -> int:
    faulthandler.register(signal.SIGUSR1, all_threads=True, chain=False)
    # SIGINT is held back while the modules import: a KeyboardInterrupt inside a C
    # extension's initialisation comes out as an ImportError of that extension (rclpy:
    # "initialization failed"; numpy: 'PyCapsule_Import could not import module
    # "datetime"', each seen once in a loaded full run), not as a stop. A Ctrl-C that
    # came meanwhile is taken once the imports are done.
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        entry = getattr(importlib.import_module(module), main)
    finally:
        stopped = signal.SIGINT in signal.sigpending()
        if stopped:
            signal.signal(signal.SIGINT, signal.SIG_IGN)  # taken here: not raised later
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    if stopped:
        return 0
    try:
        return int(entry())
    except KeyboardInterrupt:
        return 0


def synthesis_node() -> int:
    """Run :mod:`pc_robust_ros.nodes.synthesis`."""
    for var, value in SINGLE_THREADED.items():
        os.environ.setdefault(var, value)
    return _run('pc_robust_ros.nodes.synthesis')


def synthesis_lifecycle_node() -> int:
    """Run the managed synthesis node of :mod:`pc_robust_ros.nodes.synthesis`."""
    return _run('pc_robust_ros.nodes.synthesis', 'lifecycle_main')


def f16_sim_node() -> int:
    """Run :mod:`pc_robust_ros.nodes.simulator`."""
    return _run('pc_robust_ros.nodes.simulator')
