"""The verbs a control engineer knows: pc_lqr, mc_lqr, worst_case_lqr, ems_decay_rate.

They follow python-control's ``lqr(A, B, Q, R)`` in spirit, for a plant whose
matrices depend on random parameters: each designs (or certifies) one
deterministic gain and returns the full
:class:`~pc_robust_ros.core.result.SynthesisResult` (``K``, ``P``, ``Y``,
``trace_y``, ``alpha``, ``status``, the certificate and its verification).

Sign convention: **u = K x** here, as in the paper (``K = W Y^-1``).
python-control's ``lqr`` returns K for u = -K x; negate to compare.

Examples
--------
>>> import numpy as np
>>> from pc_robust_ros.core import UncertainModel, pc_lqr
>>> A0 = np.array([[0.0, 1.0], [-1.0, -0.5]])
>>> A1 = np.array([[0.0, 0.0], [-0.3, 0.0]])      # A(Δ) = A0 + Δ A1
>>> B0 = np.array([[0.0], [1.0]])
>>> model = UncertainModel.from_arrays([A0, A1], [B0], np.eye(2), np.eye(1),
...                                    ['uniform(-1, 1)'])
>>> r = pc_lqr(model, order=3)
>>> r.status, r.K.shape
('optimal', (1, 2))
"""

from __future__ import annotations

from typing import Any

from .decay import analyze
from .model import UncertainModel
from .names import Method
from .result import SynthesisResult
from .synthesis import synthesize

__all__ = ['pc_lqr', 'mc_lqr', 'worst_case_lqr', 'ems_decay_rate']


def pc_lqr(model: UncertainModel, order: int = 5, **options: Any) -> SynthesisResult:
    """Design the polynomial-chaos optimal gain (Theorem 3) of a given order.

    Parameters
    ----------
    model
        The uncertain model.
    order
        The PC order p.
    **options
        Any keyword of :func:`~pc_robust_ros.core.synthesis.synthesize`
        (``truncation``, ``objective``, ``decay_rate``, ``theorem``, ...).

    Returns
    -------
    SynthesisResult
        ``K`` for u = K x, ``P``, ``trace_y``, ``status``, ...
    """
    return synthesize(model, Method.PC, order=order, **options)


def mc_lqr(model: UncertainModel, samples: int = 200, seed: int = 0, **options: Any
           ) -> SynthesisResult:
    """Design the Monte-Carlo optimal gain: Theorem 3's LMI at ``samples`` sampled plants.

    The plants are drawn with ``numpy.random.default_rng(seed)``; ``**options`` as for
    :func:`pc_lqr`.
    """
    return synthesize(model, Method.MC, samples=samples, seed=seed, **options)


def worst_case_lqr(model: UncertainModel, **options: Any) -> SynthesisResult:
    """Design the worst-case (vertex) gain: Theorem 3's LMI at the vertices of the support box.

    Exact for affine dependence on bounded support (the LMI then holds on the whole
    box); ``**options`` as for :func:`pc_lqr`.
    """
    return synthesize(model, Method.WORST_CASE, **options)


def ems_decay_rate(model: UncertainModel, K: Any, order: int = 5, **options: Any
                   ) -> SynthesisResult:
    """Certify a given gain (u = K x): the largest decay rate alpha of E[xᵀPx] (Theorem 1).

    Parameters
    ----------
    model
        The uncertain model.
    K
        The gain, m x n.
    order
        The PC order of the certificate.
    **options
        Any keyword of :func:`~pc_robust_ros.core.decay.analyze` (``method``, ...).

    Returns
    -------
    SynthesisResult
        ``alpha`` is the certified rate and ``P`` its certificate; status
        ``infeasible`` when no rate >= 0 can be certified.
    """
    return analyze(model, K, order=order, **options)
