"""pc_robust_ros: polynomial-chaos robust state-feedback design for ROS 2.

The numerics live in :mod:`pc_robust_ros.core`, which never imports rclpy; the
nodes and the ``pc-robust`` command line are thin layers over it.

Importing the package costs nothing: ``__version__`` is looked up when it is first
read. The node executables import this package before they can guard against a
Ctrl-C (:mod:`pc_robust_ros.nodes.executables`), and ``importlib.metadata`` alone
took 105 of the 124 ms of that import (``python -X importtime``), a window in which
a SIGINT under load ended a node with a traceback.
"""

from __future__ import annotations

__all__ = ['__version__']


def __getattr__(name: str) -> str:
    if name != '__version__':
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    from importlib import metadata

    try:
        version = metadata.version('pc_robust_ros')
    except metadata.PackageNotFoundError:  # pragma: no cover - running from a source tree
        version = '0.0.0'
    globals()['__version__'] = version
    return version
