"""The verbs a control engineer knows: pc_lqr, mc_lqr, worst_case_lqr, ems_decay_rate.

And their discrete-time forms ``pc_dlqr``, ``mc_dlqr``, ``worst_case_dlqr`` and
``ems_decay_factor``, beside them as python-control keeps ``dlqr`` beside ``lqr``:
a sampled design is a different problem (its cost is a sum over steps and its
decay a factor per step), so it gets its own verb with the sample time as a
required argument rather than an option that is easy to forget. A continuous
model is discretised by zero-order hold at that sample time; a discrete model
(``model.sample_time`` > 0) must have that period.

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

from .checks import check_sample_time
from .coverage import coverage_design
from .decay import analyze
from .model import UncertainModel
from .names import Method
from .result import SynthesisResult
from .synthesis import synthesize

__all__ = ['pc_lqr', 'mc_lqr', 'worst_case_lqr', 'ems_decay_rate', 'pc_dlqr', 'mc_dlqr',
           'worst_case_dlqr', 'ems_decay_factor', 'coverage_lqr', 'coverage_dlqr']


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


def coverage_lqr(model: UncertainModel, coverage: float, **options: Any) -> SynthesisResult:
    """Design the best gain certified on a box of probability >= ``coverage`` (Theorem 3).

    Parameters
    ----------
    model
        The uncertain model (independent parameters).
    coverage
        c in (0, 1]: the box's probability; 1 (bounded support) is the worst case.
    **options
        ``confidence``, ``objective``, ``decay_rate``, ``solver``, ``verify``,
        ``worst_case_reference``, ``compare`` of
        :func:`~pc_robust_ros.core.coverage.coverage_design`.

    Returns
    -------
    SynthesisResult
        ``certified_region`` the box, ``certified_mass`` its probability (exact for
        affine and polynomial models), ``coverage`` the details and comparisons.

    Examples
    --------
    >>> from pc_robust_ros.params import load_model
    >>> r = coverage_lqr(load_model(), 0.99)   # the F-16, d ~ U(-1, 1)
    >>> r.certified_region.bounds, round(r.trace_y, 2)
    (((-1.0, 0.98000000002),), 728.15)
    """
    return coverage_design(model, coverage, **options)


def coverage_dlqr(model: UncertainModel, sample_time: float, coverage: float,
                  **options: Any) -> SynthesisResult:
    """Design the discrete-time gain certified on a box of probability >= ``coverage``.

    A continuous model is held by zero-order hold over ``sample_time`` (never affine in
    Δ, so the certificate is sampled, with a Clopper-Pearson bound at ``confidence``);
    a discrete model must have that period. ``**options`` as for :func:`coverage_lqr`.
    """
    T = check_sample_time(sample_time, positive=True)
    return coverage_design(model, coverage, sample_time=T, **options)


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


def pc_dlqr(model: UncertainModel, sample_time: float, order: int = 5, **options: Any
            ) -> SynthesisResult:
    """Design the discrete-time polynomial-chaos optimal gain for a controller of period T.

    Theorem 3 in discrete time: max tr Y subject to Y ⪰ (A_cl Y)ᵀ Y^-1 (A_cl Y) + Y Q Y
    + Wᵀ R W on the Galerkin system, 𝒴 = I ⊗ Y, K = W Y^-1 (u_k = K x_k, held for T).

    Parameters
    ----------
    model
        The uncertain model: continuous (held by zero-order hold over T) or discrete
        with period T.
    sample_time
        T in seconds, > 0.
    order
        The PC order p.
    **options
        As for :func:`pc_lqr`.

    Returns
    -------
    SynthesisResult
        ``sample_time`` T, ``rho`` (E[xᵀPx] shrinks by at least ρ² a step), ``K``, ...

    Examples
    --------
    >>> from pc_robust_ros.params import load_model
    >>> r = pc_dlqr(load_model(), 0.4, order=3)   # the F-16, sampled at 2.5 Hz
    >>> r.status, r.verification.max_spectral_radius < 1
    ('optimal', True)
    """
    T = check_sample_time(sample_time, positive=True)
    return synthesize(model, Method.PC, order=order, sample_time=T, **options)


def mc_dlqr(model: UncertainModel, sample_time: float, samples: int = 200, seed: int = 0,
            **options: Any) -> SynthesisResult:
    """Design the discrete-time Monte-Carlo gain: the discrete LMI at each sampled plant."""
    T = check_sample_time(sample_time, positive=True)
    return synthesize(model, Method.MC, samples=samples, seed=seed, sample_time=T, **options)


def worst_case_dlqr(model: UncertainModel, sample_time: float, **options: Any
                    ) -> SynthesisResult:
    """Design the discrete-time worst-case gain.

    Exact at the box's vertices for a model that is affine in discrete time; for a
    zero-order-hold model (never affine in Δ) the LMI is imposed on a grid of the
    box, which the result states.
    """
    T = check_sample_time(sample_time, positive=True)
    return synthesize(model, Method.WORST_CASE, sample_time=T, **options)


def ems_decay_factor(model: UncertainModel, K: Any, sample_time: float, order: int = 5,
                     **options: Any) -> SynthesisResult:
    """Certify a sampled gain: the least ρ with E[x_{k+1}ᵀPx_{k+1}] ≤ ρ² E[x_kᵀPx_k].

    Theorem 1 in discrete time (bisection on ρ). ``rho`` and ``alpha`` = -2 ln(ρ) / T
    of the result give it; status ``infeasible`` when no ρ < 1 can be certified.
    """
    T = check_sample_time(sample_time, positive=True)
    return analyze(model, K, order=order, sample_time=T, **options)
