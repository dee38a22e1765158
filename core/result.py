"""The one result type of analysis and synthesis."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from .names import Formulation, Method, Status
from .record import (
    Record,
    choice_of,
    integer,
    key,
    matrix,
    number,
    record_of,
    text,
    to_jsonable,
)
from .result_parts import Blocks, CertifiedRegion, Coverage, Scenario, Verification

__all__ = ['SynthesisResult', 'RESULT_KEYS', 'to_jsonable', 'design_name']

FloatArray = NDArray[np.float64]

#: The keys of :meth:`SynthesisResult.to_dict`, in order (``pc-robust synthesize --json``).
RESULT_KEYS = (
    'K', 'P', 'Y', 'W', 'trace_y', 'p_norm', 'alpha', 'status', 'reason', 'solver',
    'solve_time_s', 'n_variables', 'blocks', 'method', 'order', 'samples', 'seed',
    'formulation', 'verification', 'worst_case_gap', 'certified_region', 'certified_mass',
    'scenario_epsilon', 'scenario', 'sample_time', 'rho', 'coverage',
)


def design_name(result: SynthesisResult | None, *, for_path: bool = False) -> str | None:
    """Return the name of a design from its result, or None.

    ``PC order 5``, ``MC S=200 seed 0``, ``worst case``, ``coverage 0.999``; with
    ``for_path``, the same as a file-name part: ``pc_order5``, ``mc_S200_seed0``,
    ``worst_case``, ``coverage0.999``. A
    discrete-time design adds its sample time: ``PC order 5 T=0.4 s``, ``pc_order5_T0.4``.
    """
    if not result:
        return None
    name = _method_name(result, for_path)
    T = result.sample_time or 0
    if name is None or not T:
        return name
    return f'{name}_T{T:g}' if for_path else f'{name} T={T:g} s'


def _method_name(r: SynthesisResult, for_path: bool) -> str | None:
    method = r.method
    if method is None:
        return None
    if method is Method.PC:
        return f'pc_order{r.order}' if for_path else f'PC order {r.order}'
    if method is Method.PC_LOWER_BOUND:
        return f'pc_lb_order{r.order}' if for_path else f'PC lower bound order {r.order}'
    if method is Method.MC:
        return f'mc_S{r.samples}_seed{r.seed}' if for_path else f'MC S={r.samples} seed {r.seed}'
    if method is Method.COVERAGE:
        c = r.coverage.requested if r.coverage is not None else None
        level = '' if c is None else f'{c:g}'
        return f'coverage{level}' if for_path else f'coverage {level}'.rstrip()
    return 'worst_case' if for_path else 'worst case'


@dataclass(frozen=True)
class SynthesisResult(Record):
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

    derived: ClassVar[tuple[str, ...]] = ('rho',)

    K: FloatArray | None = key(matrix, required=True)
    P: FloatArray | None = key(matrix, required=True)
    Y: FloatArray | None = key(matrix, required=True)
    W: FloatArray | None = key(matrix, required=True)
    trace_y: float | None = key(number, required=True)
    p_norm: float | None = key(number, required=True)
    alpha: float | None = key(number, required=True)
    status: Status = key(choice_of(Status), required=True)
    reason: str = key(text, required=True)
    solver: str = key(text, required=True)
    solve_time_s: float = key(number, required=True)
    n_variables: int = key(integer, required=True)
    blocks: Blocks = key(record_of(Blocks, nullable=False), empty=Blocks.empty,
                         required=True)
    method: Method = key(choice_of(Method), required=True)
    order: int | None = key(integer, required=True)
    samples: int | None = key(integer, required=True)
    seed: int | None = key(integer, required=True)
    formulation: Formulation = key(choice_of(Formulation), required=True)
    verification: Verification = key(record_of(Verification, nullable=False),
                                     empty=Verification.empty)
    worst_case_gap: float | None = key(number)
    certified_region: CertifiedRegion = key(record_of(CertifiedRegion, nullable=False),
                                            empty=CertifiedRegion.empty)
    certified_mass: float | None = key(number)
    scenario_epsilon: float | None = key(number)
    scenario: Scenario | None = key(record_of(Scenario))
    sample_time: float | None = key(number, default=0.0)
    coverage: Coverage | None = key(record_of(Coverage))
    #: Internal: the block points (coefficients g_k) that carry the certificate.
    points: FloatArray | None = field(default=None, repr=False, compare=False)

    @classmethod
    def failure(cls, status: Status, reason: str, **fields: Any) -> SynthesisResult:
        """Return a result without a gain: ``status`` and why, with the posing ``fields``."""
        return cls(K=None, P=None, Y=None, W=None, trace_y=None, p_norm=None, alpha=None,
                   status=status, reason=reason, **fields)

    @classmethod
    def error(cls, reason: str) -> SynthesisResult:
        """Return the result of a design that raised before it was posed: status ``error``.

        It holds only ``status``, ``reason`` and ``K`` (None), and writes only those.
        """
        return cls.failure(Status.ERROR, reason, solver=None, solve_time_s=None,
                           n_variables=None, blocks=Blocks.empty(), method=None, order=None,
                           samples=None, seed=None, formulation=None, sample_time=None,
                           json_keys=('status', 'reason', 'K'))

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

    @classmethod
    def layout(cls) -> tuple[str, ...]:
        """Return the keys of a result made in code: :data:`RESULT_KEYS`."""
        return RESULT_KEYS

    @classmethod
    def from_dict(cls, d: Any, where: str = '') -> SynthesisResult:
        """Return the result of its :meth:`to_dict` (or of a report that holds it).

        ``from_dict(r.to_dict()).to_dict() == r.to_dict()``, and the arrays are equal.
        A key the object lacks (a report published by another tool, or logged by an
        older version) reads as None (the parts as empty records); a key it does not
        name is kept in :attr:`extra`.

        Raises
        ------
        ResultError
            If a key has a value of the wrong type (the message names it).
        """
        return super().from_dict(d, where)

    def to_dict(self) -> dict[str, Any]:
        """Return the result as plain JSON values: :data:`RESULT_KEYS`, or the keys read."""
        return super().to_dict()

    def summary(self) -> str:
        """Return a one-line summary: status, tr Y, ||P||, solve time."""
        if self.trace_y is None:
            return f'{self.status}: {self.reason}'
        return (f'{self.status}: tr Y = {self.trace_y:.6f}, ||P|| = {self.p_norm:.2f}, '
                f'solve {self.solve_time_s * 1e3:.1f} ms')
