"""One entry point for every design: a method's own points, or a coverage asked for.

The nodes and ``pc-robust synthesize`` call :func:`design` with their settings:
``coverage`` 0 (the default) designs by the method (:func:`synthesize`); a
coverage c in (0, 1] designs the best gain certified on a box of probability
>= c (:func:`~pc_robust_ros.core.coverage.coverage_design`), whatever PC order
that needs. The settings that only a method's own points use (``order``,
``truncation``, ``samples``, ``seed``, ``reduce``, ``scenario_beta``) do not apply
to a coverage design; those that would change what it means are refused.
"""

from __future__ import annotations

import math
from typing import Any

from .coverage import coverage_design
from .errors import DesignError
from .model import UncertainModel
from .names import Formulation, Method, choice
from .result import SynthesisResult
from .synthesis import check_design, synthesize
from .verify import CONFIDENCE

__all__ = ['design', 'check_coverage', 'check_request', 'check_coverage_request']

#: Options of :func:`synthesize` that a coverage design takes as they are.
_PASSED = ('objective', 'decay_rate', 'solver', 'sample_time', 'verify', 'worst_case_reference')
#: Options that only a method's own points use.
_NOT_USED = ('order', 'truncation', 'samples', 'seed', 'reduce', 'scenario_beta', 'cost_bound')


def check_coverage(coverage: Any) -> float:
    """Return ``coverage`` as a float in [0, 1] (0: off), or raise DesignError naming it."""
    if isinstance(coverage, bool) or not isinstance(coverage, (int, float)) or \
            not math.isfinite(coverage) or not 0 <= coverage <= 1:
        raise DesignError(f'coverage must be 0 (off) or a probability in (0, 1], got '
                          f'{coverage!r}')
    return float(coverage)


def check_coverage_request(method: str, coverage: float, **options: Any) -> None:
    """Raise DesignError unless a coverage design can take ``method`` and ``options``.

    A coverage c > 0 designs in place of a method's own points: the method must be
    ``pc`` (the default), Theorem 3 without ``maximize_decay``, the formulation
    ``auto``; every other keyword must be one of :func:`synthesize`'s.
    """
    c = check_coverage(coverage)
    if c == 0:
        return
    method_ = choice(Method, method, 'method')
    if method_ is not Method.PC:
        raise DesignError(f'coverage {c:g} designs for a probability in place of method '
                          f'{method_}: use method pc (the default) or coverage 0')
    if options.get('theorem', 3) != 3:
        raise DesignError('coverage designs the optimal gain of Theorem 3; use theorem 3 or '
                          'coverage 0')
    if options.get('maximize_decay'):
        raise DesignError('maximize_decay is Theorem 2; a coverage design takes decay_rate')
    if choice(Formulation, options.get('formulation', 'auto'), 'formulation') \
            is not Formulation.AUTO:
        raise DesignError('formulation applies to the PC LMI; a coverage design imposes its '
                          'own box: use formulation auto')
    unknown = set(options) - set(_PASSED) - set(_NOT_USED) - {'theorem', 'maximize_decay',
                                                              'formulation'}
    if unknown:
        raise DesignError(f'unknown option {sorted(unknown)[0]!r}')


def check_request(model: UncertainModel, method: str = 'pc', *, coverage: float = 0.0,
                  confidence: float = CONFIDENCE, **options: Any) -> None:
    """Raise DesignError unless :func:`design` can pose these arguments together.

    The rules of :func:`~pc_robust_ros.core.synthesis.check_design` and, for a
    coverage, those of :func:`check_coverage_request`: what the nodes check on every
    parameter set, so that a conflict is refused when it is set.
    """
    check_design(model, method, **options)
    check_coverage_request(method, coverage, **options)


def design(model: UncertainModel, method: str = 'pc', *, coverage: float = 0.0,
           confidence: float = CONFIDENCE, **options: Any) -> SynthesisResult:
    """Design a gain by ``method``, or for a ``coverage`` when it is > 0.

    Parameters
    ----------
    model
        The uncertain model.
    method
        As for :func:`synthesize`; with a coverage it must be ``pc`` (the default).
    coverage
        0: off. c in (0, 1]: the best gain whose certificate covers a box of
        probability >= c.
    confidence
        Of the Clopper-Pearson bound of a sampled coverage certificate.
    **options
        The keywords of :func:`synthesize`.

    Returns
    -------
    SynthesisResult

    Raises
    ------
    DesignError
        For a coverage with another method, Theorem 2, ``maximize_decay`` or a
        formulation other than auto (naming the field): :func:`check_coverage_request`;
        or any argument out of its domain.
    SynthesisError
        For a design that cannot be posed (an unstabilizable model, ...).
    """
    c = check_coverage(coverage)
    if c == 0:
        return synthesize(model, method, **options)
    check_coverage_request(method, c, **options)
    return coverage_design(model, c, confidence=confidence,
                           **{k: options[k] for k in _PASSED if k in options})
