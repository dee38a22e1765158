"""pc_robust_ros: polynomial-chaos robust state-feedback design for ROS 2.

The numerics live in :mod:`pc_robust_ros.core`, which never imports rclpy; the
nodes and the ``pc-robust`` command line are thin layers over it.
"""

from importlib import metadata as _metadata

try:
    __version__ = _metadata.version('pc_robust_ros')
except _metadata.PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = '0.0.0'

__all__ = ['__version__']
