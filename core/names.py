"""The closed vocabularies of the package: methods, objectives, statuses, formulations.

Each is a ``str`` enumeration, so a member equals its value (``Method.PC == 'pc'``),
prints as its value, and goes into JSON, CSV and ROS parameters unchanged. Code
compares and dispatches on the members, never on bare strings; strings from users
(parameters, flags, JSON) become members through the enumeration's constructor,
whose error names the allowed values.
"""

from __future__ import annotations

from enum import Enum
from typing import Any, TypeVar

from .errors import DesignError

__all__ = ['Choice', 'Method', 'Objective', 'Status', 'Formulation', 'Truncation', 'Lmi',
           'Certificate', 'choice']

_C = TypeVar('_C', bound='Choice')


class Choice(str, Enum):
    """A string-valued enumeration member that prints as its value."""

    def __str__(self) -> str:
        return str(self.value)

    def __format__(self, spec: str) -> str:
        return format(str(self.value), spec)

    @classmethod
    def values(cls) -> tuple[str, ...]:
        """Return the allowed values, in declaration order."""
        return tuple(str(m.value) for m in cls)


def choice(kind: type[_C], value: Any, field: str) -> _C:
    """Return ``value`` as a member of ``kind``, or raise DesignError naming ``field``.

    Examples
    --------
    >>> choice(Method, 'mc', 'method')
    <Method.MC: 'mc'>
    """
    try:
        return kind(value)
    except ValueError:
        raise DesignError(f'{field} must be one of {", ".join(kind.values())}, '
                          f'got {value!r}') from None


class Method(Choice):
    """How the uncertainty enters the LMI."""

    #: Polynomial chaos: the Galerkin-projected system (the paper's method).
    PC = 'pc'
    #: Monte Carlo: the LMI at sampled plants (the paper's benchmark).
    MC = 'mc'
    #: The vertices of the support box (the limit both converge to).
    WORST_CASE = 'worst_case'
    #: Discrete time only: the lower-bound PC design of Tadiparthi and Bhattacharya
    #: (:mod:`pc_robust_ros.core.lower_bound`), for comparison.
    PC_LOWER_BOUND = 'pc_lower_bound'
    #: The best certificate on a box of given probability (:mod:`pc_robust_ros.core.coverage`);
    #: asked for with a coverage, not as a method of its own.
    COVERAGE = 'coverage'

    @classmethod
    def settable(cls) -> tuple[str, ...]:
        """Return the values a ``method`` setting takes (coverage is asked for by its level)."""
        return tuple(v for v in cls.values() if v != cls.COVERAGE.value)


class Objective(Choice):
    """The objective of Theorem 3."""

    #: Maximise tr Y, as published.
    TRACE_Y = 'trace_y'
    #: Minimise tr P, the bound on the expected cost for E[x0 x0^T] = I.
    TRACE_P = 'trace_p'


class Status(Choice):
    """The outcome of a solve; only ``OPTIMAL`` carries a gain."""

    OPTIMAL = 'optimal'
    INFEASIBLE = 'infeasible'
    UNBOUNDED = 'unbounded'
    INACCURATE = 'inaccurate'
    FAILED = 'failed'
    #: The design could not be posed (reported by the nodes and the sweep).
    ERROR = 'error'


class Formulation(Choice):
    """How the PC LMI is written (see :mod:`pc_robust_ros.core.synthesis`)."""

    AUTO = 'auto'
    SPLIT = 'split'
    COUPLED = 'coupled'
    DENSE = 'dense'


class Truncation(Choice):
    """Which multi-indices a PC basis keeps."""

    TOTAL = 'total'
    TENSOR = 'tensor'


class Certificate(Choice):
    """How a coverage design's certificate covers its box (:mod:`~pc_robust_ros.core.coverage`)."""

    #: Affine dependence: the LMI at the box's vertices holds on the whole box (exact).
    VERTICES = 'vertices'
    #: Polynomial dependence: the LMI at the vertices of the box that the coefficients
    #: g(Δ) span over the Δ-box holds on a set that contains the Δ-box (a proof).
    HULL = 'hull'
    #: Otherwise: the LMI on a grid of the box, and the covered mass measured on a
    #: seeded sample, with a Clopper-Pearson lower bound.
    SAMPLE = 'sample'


class Lmi(Choice):
    """Which LMI a certificate satisfies."""

    #: Theorem 3: decay with the quadratic cost terms.
    COST = 'theorem 3 (cost)'
    #: Theorem 2: decay at the requested rate only.
    DECAY = 'theorem 2 (decay)'
