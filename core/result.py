"""The one result type of analysis and synthesis."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .names import Formulation, Method, Status

__all__ = ['SynthesisResult', 'RESULT_KEYS', 'to_jsonable', 'design_name']

FloatArray = NDArray[np.float64]

#: The keys of :meth:`SynthesisResult.to_dict`, in order (``pc-robust synthesize --json``).
RESULT_KEYS = (
    'K', 'P', 'Y', 'W', 'trace_y', 'p_norm', 'alpha', 'status', 'reason', 'solver',
    'solve_time_s', 'n_variables', 'blocks', 'method', 'order', 'samples', 'seed',
    'formulation', 'verification', 'worst_case_gap', 'certified_region', 'certified_mass',
    'scenario_epsilon', 'scenario', 'sample_time', 'rho', 'coverage',
)


def design_name(report: Any, *, for_path: bool = False) -> str | None:
    """Return the name of a design from its result (or report) dict, or None.

    ``PC order 5``, ``MC S=200 seed 0``, ``worst case``, ``coverage 0.999``; with
    ``for_path``, the same as a file-name part: ``pc_order5``, ``mc_S200_seed0``,
    ``worst_case``, ``coverage0.999``. A
    discrete-time design adds its sample time: ``PC order 5 T=0.4 s``, ``pc_order5_T0.4``.
    """
    if not report:
        return None
    name = _method_name(report, for_path)
    T = report.get('sample_time') or 0
    if name is None or not T:
        return name
    return f'{name}_T{T:g}' if for_path else f'{name} T={T:g} s'


def _method_name(report: Any, for_path: bool) -> str | None:
    try:
        method = Method(report.get('method'))
    except ValueError:
        return None
    if method is Method.PC:
        return f'pc_order{report.get("order")}' if for_path else f'PC order {report.get("order")}'
    if method is Method.PC_LOWER_BOUND:
        return (f'pc_lb_order{report.get("order")}' if for_path else
                f'PC lower bound order {report.get("order")}')
    if method is Method.MC:
        s, seed = report.get('samples'), report.get('seed')
        return f'mc_S{s}_seed{seed}' if for_path else f'MC S={s} seed {seed}'
    if method is Method.COVERAGE:
        c = (report.get('coverage') or {}).get('requested')
        level = '' if c is None else f'{c:g}'
        return f'coverage{level}' if for_path else f'coverage {level}'.rstrip()
    return 'worst_case' if for_path else 'worst case'


def to_jsonable(obj: Any) -> Any:
    """Return ``obj`` with numpy values turned into plain JSON values (non-finite -> None)."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, str):
        return str(obj)  # an enumeration member becomes its value
    return obj


@dataclass(frozen=True)
class SynthesisResult:
    """The outcome of an analysis (Theorem 1) or a synthesis (Theorems 2, 3).

    Attributes
    ----------
    K
        The gain (m x n), u = K x; None when no gain was found.
    P
        The Lyapunov certificate (n x n), P = Y^-1 for synthesis.
    Y, W
        The LMI variables (Y = P^-1, W = K Y); None for an analysis.
    trace_y
        tr Y (the objective of Theorem 3 as published).
    p_norm
        Spectral norm of P, the figure the seed paper plots.
    alpha
        Decay rate of E[x^T P x] that P certifies on the certified set.
    status
        ``optimal``, ``infeasible``, ``unbounded``, ``inaccurate``, ``failed`` or ``error``.
    reason
        Why, when the status is not ``optimal``; notes (fallbacks, warnings) otherwise.
    solver
        The solver that produced the answer, with any fallback stated.
    solve_time_s
        Wall time inside the solver(s), in seconds.
    n_variables
        Scalar decision variables of the program solved.
    blocks
        The LMI blocks: count, sizes, points before and after hull reduction.
    method, order, samples, seed, formulation
        How the design was posed.
    verification
        Checks made after the solve (see :func:`pc_robust_ros.core.verify.verify_gain`).
    worst_case_gap
        Relative gap of the objective to the worst-case design of the same model.
    certified_region, certified_mass, scenario_epsilon
        Where the certificate holds exactly, its probability, and for Monte-Carlo
        designs the a-priori scenario-theory violation bound.
    scenario
        Monte-Carlo designs: both scenario bounds with their β
        (:func:`~pc_robust_ros.core.scenario.scenario_bounds`): ``a_priori_epsilon``,
        ``support_constraints`` found and the wait-and-judge ``a_posteriori_epsilon``.
    sample_time
        0 for a continuous-time design; T > 0 for a discrete-time one (u_k = K x_k,
        held over T). Its decay rate ``alpha`` is then the per-second rate
        -2 ln(rho) / T, with :attr:`rho` the certified factor per step.
    coverage
        Coverage designs (:mod:`~pc_robust_ros.core.coverage`): the coverage asked
        for (``requested``, ``confidence``), whether it is ``met``, the ``box``, its
        ``certificate`` kind and ``mass_method``, each face's cost, and the
        comparisons (``central_box``, ``pc``, ``worst_case``); None otherwise.
    """

    K: FloatArray | None
    P: FloatArray | None
    Y: FloatArray | None
    W: FloatArray | None
    trace_y: float | None
    p_norm: float | None
    alpha: float | None
    status: Status
    reason: str
    solver: str
    solve_time_s: float
    n_variables: int
    blocks: dict[str, Any]
    method: Method
    order: int | None
    samples: int | None
    seed: int | None
    formulation: Formulation
    verification: dict[str, Any] = field(default_factory=dict)
    worst_case_gap: float | None = None
    certified_region: dict[str, Any] = field(default_factory=dict)
    certified_mass: float | None = None
    scenario_epsilon: float | None = None
    scenario: dict[str, Any] | None = None
    sample_time: float = 0.0
    coverage: dict[str, Any] | None = None
    #: Internal: the block points (coefficients g_k) that carry the certificate.
    points: FloatArray | None = field(default=None, repr=False, compare=False)

    @classmethod
    def failure(cls, status: Status, reason: str, **fields: Any) -> SynthesisResult:
        """Return a result without a gain: ``status`` and why, with the posing ``fields``."""
        return cls(K=None, P=None, Y=None, W=None, trace_y=None, p_norm=None, alpha=None,
                   status=status, reason=reason, **fields)

    @property
    def rho(self) -> float | None:
        """Return ρ < 1 with E[x_{k+1}ᵀPx_{k+1}] ≤ ρ² E[x_kᵀPx_k] (discrete time), else None."""
        if not self.sample_time or self.alpha is None:
            return None
        return math.exp(-0.5 * self.alpha * self.sample_time)

    @property
    def ok(self) -> bool:
        """Return True when the solve is optimal (a gain that can be used)."""
        return self.status is Status.OPTIMAL and self.K is not None

    def to_dict(self) -> dict[str, Any]:
        """Return the result as plain JSON values, with exactly :data:`RESULT_KEYS`."""
        return {k: to_jsonable(getattr(self, k)) for k in RESULT_KEYS}

    def summary(self) -> str:
        """Return a one-line summary: status, tr Y, ||P||, solve time."""
        if self.trace_y is None:
            return f'{self.status}: {self.reason}'
        return (f'{self.status}: tr Y = {self.trace_y:.6f}, ||P|| = {self.p_norm:.2f}, '
                f'solve {self.solve_time_s * 1e3:.1f} ms')
