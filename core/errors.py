"""The exceptions of pc_robust_ros: one base, and the kinds a caller tells apart.

Every error the package raises on purpose derives from :class:`PcRobustError`.
Errors of input (a bad model entry, a malformed file, an argument out of range)
also derive from :class:`ValueError`; errors of a computation that cannot go on
(an unstabilisable model, an unreadable run log) from :class:`RuntimeError`.
Each message names the field or file it concerns.

The layers above ``core`` add their own subclasses (``ConfigError`` for parameter
files, ``RunLogError`` for run logs, ``CompareError`` for runs that cannot be
compared), all under the same base.
"""

from __future__ import annotations

__all__ = ['PcRobustError', 'ModelError', 'DesignError', 'SynthesisError']


class PcRobustError(Exception):
    """The base of every error that pc_robust_ros raises on purpose."""


class ModelError(PcRobustError, ValueError):
    """A model, expression or density that is malformed; the message names the field."""


class DesignError(PcRobustError, ValueError):
    """Design arguments that cannot go together (or with the model); names the fields."""


class SynthesisError(PcRobustError, RuntimeError):
    """A synthesis that cannot be posed: an unstabilizable model, an unbounded support, ..."""
