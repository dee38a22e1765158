"""The node executables: a Ctrl-C that comes while a node still imports ends it quietly.

A node's modules (numpy, scipy, rclpy, the message packages) take 0.5-3 s to import
on a loaded machine. A SIGINT in that time used to end the node with a
KeyboardInterrupt traceback from deep inside an import (and exit status -2). The
console scripts therefore import the node's module inside the guard; once the node
runs, :func:`~pc_robust_ros.nodes.parameters.run_node` handles the signal. Either
way a stop that the user asked for exits 0. SIGUSR1 prints every thread's stack to
stderr, from the first import on, and the node goes on (for a node that does not
stop or answer). The scripts in ``lib/pc_robust_ros`` come here too.
"""

from __future__ import annotations

import faulthandler
import importlib
import signal

__all__ = ['synthesis_node', 'synthesis_lifecycle_node', 'f16_sim_node']


def _run(module: str, main: str = 'main') -> int:
    faulthandler.register(signal.SIGUSR1, all_threads=True, chain=False)
    try:
        return int(getattr(importlib.import_module(module), main)())
    except KeyboardInterrupt:
        return 0
    except ImportError as exc:
        # A Ctrl-C inside a C extension's initialisation (rclpy's _rclpy_pybind11) comes
        # out as "ImportError: initialization failed" caused by the KeyboardInterrupt
        # (seen once in a full run under load): a stop, too.
        if isinstance(exc.__cause__, KeyboardInterrupt):
            return 0
        raise


def synthesis_node() -> int:
    """Run :mod:`pc_robust_ros.nodes.synthesis`."""
    return _run('pc_robust_ros.nodes.synthesis')


def synthesis_lifecycle_node() -> int:
    """Run the managed synthesis node of :mod:`pc_robust_ros.nodes.synthesis`."""
    return _run('pc_robust_ros.nodes.synthesis', 'lifecycle_main')


def f16_sim_node() -> int:
    """Run :mod:`pc_robust_ros.nodes.simulator`."""
    return _run('pc_robust_ros.nodes.simulator')
