"""The error of the run-log layer."""

from __future__ import annotations

import os

from pc_robust_ros.core.errors import PcRobustError

__all__ = ['RunLogError']


class RunLogError(PcRobustError, RuntimeError):
    """An input/output failure or a corrupt file, with the path it concerns.

    Attributes
    ----------
    path
        The file or directory.
    reason
        What went wrong (for an OSError, its text).
    """

    def __init__(self, path: str | os.PathLike[str], reason: str) -> None:
        self.path = str(path)
        self.reason = reason
        super().__init__(f'{self.path}: {reason}')
