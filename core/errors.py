"""The exceptions of pc_robust_ros: one base, and the kinds a caller tells apart.

Every error the package raises on purpose derives from :class:`PcRobustError`, so
that the command line and the nodes catch that base alone: a bare ``ValueError``
that reaches them is a bug, and surfaces as one. Errors of input also derive from
:class:`ValueError` (as python-control's ``ControlDimension``); errors of a
computation that cannot go on (an unstabilisable model, an unreadable run log) from
:class:`RuntimeError`. Each message names the field or file it concerns.

``core``'s kinds::

    PcRobustError
    ├── ArgumentError (ValueError)    an argument out of its domain: shape, type, range
    │   └── DesignError               design arguments out of their set, or in conflict
    ├── ModelError (ValueError)       a malformed model, expression or density
    │   └── ExpressionError           (core.expr) an entry expression
    ├── ResultError (ValueError)      a result or report (JSON) that does not read as one
    └── SynthesisError (RuntimeError) a synthesis that cannot be posed

The layers above ``core`` add their own under the same base: ``ConfigError``
(parameter files and settings), ``RunLogError`` and ``MessageError`` (run logs and
the messages in them), ``CompareError`` (runs that cannot be compared) and
``UsageError`` (the command line).
"""

from __future__ import annotations

__all__ = ['PcRobustError', 'ArgumentError', 'ModelError', 'DesignError', 'SynthesisError',
           'ResultError']


class PcRobustError(Exception):
    """The base of every error that pc_robust_ros raises on purpose."""


class ArgumentError(PcRobustError, ValueError):
    """An argument out of its domain (a shape, a type, a range); the message names it."""


class ModelError(PcRobustError, ValueError):
    """A model, expression or density that is malformed; the message names the field."""


class DesignError(ArgumentError):
    """Design arguments out of their set, or that cannot go together; names the fields."""


class SynthesisError(PcRobustError, RuntimeError):
    """A synthesis that cannot be posed: an unstabilizable model, an unbounded support, ..."""


class ResultError(PcRobustError, ValueError):
    """A result or report (JSON) that does not read as one; the message names the key."""
