"""The errors of the run-log layer: a log that cannot be read or written, a bad message."""

from __future__ import annotations

import os

from pc_robust_ros.core.errors import PcRobustError

__all__ = ['RunLogError', 'MessageError']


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


class MessageError(PcRobustError, ValueError):
    """A message that cannot be encoded or decoded: CDR bytes, a matrix's layout or data.

    The message names the field (``layout labels must be ('rows', 'cols'), got ...``);
    a reader that meets one in a log raises RunLogError with the topic and log time.
    """
