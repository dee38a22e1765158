"""Theorem 1: the largest decay rate that a common quadratic certificate proves for a given gain.

For u = K x, bisection on alpha over the feasibility of

    A_cl^T P + P A_cl + alpha P ⪯ 0  at every block (or the coupled Galerkin LMI),
    P ⪰ 0, tr P fixed,

a generalised eigenvalue problem in P. It is posed in the coordinates of the
nominal closed loop's Lyapunov function, which balance the F-16 problem as the
Riccati coordinates balance synthesis.

In discrete time the bisection is on ρ in [max spectral radius, 1):

    [[ρ² P, A_clᵀ P], [P A_cl, P]] ⪰ 0   (A_clᵀ P A_cl ⪯ ρ² P, by a Schur complement),

and the result's ``alpha`` is the per-second rate -2 ln(ρ) / T (``rho`` gives ρ).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .blocks import Layout, galerkin_seed, psd_block
from .checks import check_order, check_samples, check_shape
from .errors import DesignError
from .factored import Embedding, FactoredGroup, Term
from .galerkin import galerkin_closed_loop
from .model import UncertainModel
from .names import Formulation, Method, Status, Truncation, choice
from .problem import Problem, blocks_info, pose, region_of, with_sample_time
from .result import SynthesisResult
from .scaling import msqrt
from .scenario import scenario_epsilon
from .sdp import SDP, SolveOutcome, sym_basis, sym_from_coords
from .solvers import check_solver, solve_sdp, structured
from .theorems import BISECTION_RTOL
from .verify import stability_measure, verify_gain

__all__ = ['analyze', 'gain_coordinates']

FloatArray = NDArray[np.float64]


def gain_coordinates(model: UncertainModel, K: FloatArray) -> FloatArray:
    """Return L with Lᵀ P_K L = I, P_K the nominal closed loop's Lyapunov (cost) matrix.

    Certificates of a given gain are posed in z = L^-1 x, where the mean plant's
    closed loop has the certificate I (identity when that closed loop is unstable).
    """
    n, discrete = model.n, model.discrete
    A0, B0 = model.nominal()
    Acl0 = A0 + B0 @ K
    QK = model.Q + K.T @ model.R @ K + 1e-9 * np.eye(n)
    if stability_measure(Acl0[None], discrete)[0] < (1.0 if discrete else 0.0):
        Pk = (sla.solve_discrete_lyapunov(Acl0.T, QK) if discrete else
              sla.solve_continuous_lyapunov(Acl0.T, -QK))
        Pk = 0.5 * (Pk + Pk.T)
        if np.linalg.eigvalsh(Pk).min() > 0:
            return msqrt(Pk, -0.5)
    return np.eye(n)


def analyze(model: UncertainModel, K: Any, method: str = 'pc', *, order: int = 5,
            truncation: str = 'total', samples: int = 200, seed: int = 0,
            formulation: str = 'auto', reduce: bool = True, solver: str = 'auto',
            scenario_beta: float = 1e-6, sample_time: float = 0.0) -> SynthesisResult:
    """Certify EMS stability of u = Kx with the largest decay rate alpha (Theorem 1, a GEVP).

    Parameters
    ----------
    model
        The uncertain model.
    K
        The gain, m x n (u = K x).
    method, order, truncation, samples, seed, formulation, reduce, solver, scenario_beta
        As for :func:`~pc_robust_ros.core.synthesis.synthesize`.
    sample_time
        0: the model's own time. T > 0: the gain as a sampled controller of period T
        (zero-order hold), certified in discrete time.

    Returns
    -------
    SynthesisResult
        ``alpha`` is the certified decay rate and ``P`` its certificate;
        status ``infeasible`` when no alpha >= 0 can be certified.
    """
    K = check_shape(K, model.m, model.n, 'K')
    model = with_sample_time(model, sample_time)
    method_, formulation_, truncation_ = _check_request(method, formulation, truncation,
                                                        order, samples, solver)
    problem = pose(model, method_, order=order, truncation=truncation_, samples=samples,
                   seed=seed, formulation=formulation_, theorem=1, reduce=reduce)
    Acl = _closed_loops(model, problem, K)
    eig_max = float(stability_measure(Acl, model.discrete).max())
    gevp = _Gevp(model, problem, K, Acl)
    solves = _Solves(gevp, solver)
    base = dict(method=method_, order=order if method_ is Method.PC else None,
                samples=samples if method_ is Method.MC else None,
                seed=seed if method_ is Method.MC else None, formulation=problem.formulation,
                n_variables=gevp.V.n, sample_time=model.sample_time,
                scenario_epsilon=(scenario_epsilon(model.n * (model.n + 1) // 2, samples,
                                                   scenario_beta)
                                  if method_ is Method.MC else None))
    # The bisection starts from no decay (continuous alpha = 0, discrete ρ = 1) when every
    # closed loop is stable; the stability margin bounds it on the other side.
    if model.discrete:
        start, stable = 1.0, eig_max < 1
    else:
        start, stable = 0.0, eig_max < 0
    ok0, out0, sdp0 = solves(start) if stable else (False, None, gevp.sdp(start))
    blocks = blocks_info(sdp0, problem, model)
    if not ok0:
        return _not_certified(model, problem, K, eig_max, stable, solves, blocks, base)
    assert out0 is not None
    if model.discrete:
        lo, hi, level, best = _bisect_discrete(solves, eig_max, out0, model.sample_time)
    else:
        lo, hi, best = _bisect(solves, 0.0, -2.0 * eig_max, out0)
        level = lo
    return _certified(model, problem, K, gevp, best, lo, hi, level, solves, blocks, base)


def _check_request(method: str, formulation: str, truncation: str, order: Any, samples: Any,
                   solver: str) -> tuple[Method, Formulation, Truncation]:
    """Return the method, formulation and truncation of a Theorem 1 analysis, or raise."""
    method_ = choice(Method, method, 'method')
    if method_ in (Method.PC_LOWER_BOUND, Method.COVERAGE):
        raise DesignError(f'method {method_} designs a gain; certify one with method pc, or '
                          'find its largest certified box with certify')
    formulation_ = choice(Formulation, formulation, 'formulation')
    if formulation_ is Formulation.DENSE:
        raise DesignError("formulation 'dense' is the Theorem 3 LMI; use auto, split or coupled")
    check_order(method_, order)
    check_samples(method_, samples)
    check_solver(solver)
    return method_, formulation_, choice(Truncation, truncation, 'truncation')


def _closed_loops(model: UncertainModel, problem: Problem, K: FloatArray) -> FloatArray:
    """Return the closed loops A + BK at the problem's points, or its Galerkin closed loop."""
    if problem.points is not None:
        A, B = model.structure.matrices(problem.points.g)
        return A + B @ K
    assert problem.gal is not None
    return galerkin_closed_loop(problem.gal, K)[None]


class _Gevp:
    """Theorem 1's program at a level: in P (and t), posed in the gain's coordinates.

    The closed loops are taken to z = L^-1 x (:func:`gain_coordinates`, block-wise for
    a Galerkin closed loop), where the nominal certificate is I.
    """

    def __init__(self, model: UncertainModel, problem: Problem, K: FloatArray,
                 Acl: FloatArray) -> None:
        n = model.n
        self.discrete = model.discrete
        self.n = n
        self.L = gain_coordinates(model, K)
        self.big = Acl.shape[-1]
        Lb = np.kron(np.eye(self.big // n), self.L)
        self.Acl_z = np.linalg.inv(Lb) @ Acl @ Lb
        self.V = Layout(p=n * (n + 1) // 2, t=1)
        self.problem = problem

    def _seed(self, halves: int) -> FloatArray | None:
        # A coupled block is solved on an active subspace (the congruence I ⊗ L keeps
        # the basis directions where it starts).
        if self.problem.points is not None:
            return None
        return galerkin_seed(self.problem.gal, halves)  # type: ignore[arg-type]

    def sdp(self, alpha: float) -> SDP:
        """Return the program at decay rate alpha (ρ = alpha in discrete time)."""
        V, n, big = self.V, self.n, self.big
        blocks_per = big // n
        ip, it = V.sym('p', n), V.full('t', 1, 1)
        J = self.Acl_z.shape[0]
        At = self.Acl_z.transpose(0, 2, 1)
        half = np.broadcast_to(0.5 * np.eye(big), (J, big, big))
        if self.discrete:
            # -[[ρ² 𝒫, A_clᵀ 𝒫], [𝒫 A_cl, 𝒫]] - t I ⪯ 0, feasible when t < 0: 𝒫's
            # columns in the first half carry ρ² 𝒫, in the second A_clᵀ 𝒫 above 𝒫. One
            # embedding of both halves, as for Theorem 3 (core/blocks.py): two of them
            # summed its Schur complement from parts that cancel.
            zero = np.zeros((J, big, big))
            gp = np.concatenate([np.concatenate([-alpha ** 2 * half, zero], 2),
                                 np.concatenate([-At, -half], 2)], 1)
            emb = (Embedding(np.arange(2 * big), 2 * blocks_per, (Term(ip, gp),)),
                   Embedding(np.arange(2 * big), 2 * big, (Term(it, -0.5 * np.eye(2 * big)),)))
            g1 = FactoredGroup(np.zeros((J, 2 * big, 2 * big)), V.n, emb, 'nodes',
                               seed=self._seed(2))
        else:
            # Sym(A_clᵀ 𝒫) + alpha 𝒫 - t I ⪯ 0.
            emb = (Embedding(np.arange(big), blocks_per, (Term(ip, At + alpha * half),)),
                   Embedding(np.arange(big), big, (Term(it, -0.5 * np.eye(big)),)))
            g1 = FactoredGroup(np.zeros((J, big, big)), V.n, emb, 'nodes', seed=self._seed(1))
        g2 = psd_block(V, 'p', n, 0.0, 'P >= 0')
        Eq = np.zeros((1, V.n))
        Eq[0, V.slices['p']] = np.einsum('vaa->v', sym_basis(n))
        c = np.zeros(V.n)
        c[V.slices['t']] = 1.0
        return SDP(c, (g1, g2), Eq, np.array([float(n)]))

    def certificate(self, x: FloatArray) -> FloatArray:
        """Return P in the plant's coordinates from a solution of the program."""
        Li = np.linalg.inv(self.L)
        P = Li.T @ sym_from_coords(x[self.V.slices['p']], self.n) @ Li
        return 0.5 * (P + P.T)


class _Solves:
    """The feasibility of Theorem 1 at a level, one solve each, with their count and time."""

    def __init__(self, gevp: _Gevp, solver: str) -> None:
        self.gevp, self.solver = gevp, solver
        self.count, self.time_s = 0, 0.0

    def __call__(self, alpha: float) -> tuple[bool, SolveOutcome, SDP]:
        """Return whether the level is certified (t < 0 at an optimal solve), and the solve."""
        sdp = self.gevp.sdp(alpha)
        solver = self.solver
        first = 'cvxopt' if solver == 'auto' and structured(sdp) else solver
        out = solve_sdp(sdp, 'clarabel' if first == 'auto' else first)
        if not out.ok and solver == 'auto' and first != 'cvxopt':
            out = solve_sdp(sdp, 'cvxopt')
        self.time_s += out.solve_time_s
        self.count += 1
        t = self.gevp.V.slices['t']
        return bool(out.ok and out.x is not None and out.x[t][0] < -1e-9), out, sdp


def _bisect_discrete(feasible: _Solves, eig_max: float, out0: SolveOutcome, sample_time: float
                     ) -> tuple[float, float, float, SolveOutcome]:
    """Return the certified rate, its upper bound, the level ρ and its solve (discrete).

    Feasible at ρ = 1; the smallest feasible ρ lies in [spectral radius, 1]. The
    spectral radius of the closed loop is a lower bound that is often nearly tight
    (5.7e-9 apart for the F-16 at T = 0.1 s, order 2), so the bracket is first
    narrowed from below: 3-6 solves instead of about 24.
    """
    lo, hi, best = eig_max, 1.0, out0
    for gap in (1e-6, 1e-4, 1e-2):
        trial = eig_max * (1.0 + gap)
        if trial >= hi:
            break
        ok, out, _ = feasible(trial)
        if ok:
            hi, best = trial, out
            break
        lo = trial
    rho, lo, best = _bisect(feasible, hi, lo, best)
    return (-2.0 * math.log(rho) / sample_time,
            -2.0 * math.log(max(lo, 1e-300)) / sample_time, rho, best)


def _not_certified(model: UncertainModel, problem: Problem, K: FloatArray, eig_max: float,
                   stable: bool, solves: _Solves, blocks: dict[str, Any],
                   base: dict[str, Any]) -> SynthesisResult:
    """Return the infeasible result: a closed loop is unstable, or no common P exists."""
    where = 'at a block' if problem.points is not None else 'for the Galerkin system'
    unstable = (f'A + BK is not Schur stable {where} (max |λ| = {eig_max:.4g})'
                if model.discrete else
                f'A + BK is not Hurwitz {where} (max Re λ = {eig_max:.4g})')
    reason = (f'infeasible: {unstable}' if not stable
              else 'infeasible: no common P certifies EMS stability')
    return SynthesisResult(K=K, P=None, Y=None, W=None, trace_y=None, p_norm=None,
                           alpha=None, status=Status.INFEASIBLE,
                           reason='; '.join(list(problem.notes) + [reason]), solver='clarabel',
                           solve_time_s=solves.time_s, blocks=blocks,
                           verification=verify_gain(model, K), **base)


def _certified(model: UncertainModel, problem: Problem, K: FloatArray, gevp: _Gevp,
               best: SolveOutcome, lo: float, hi: float, level: float, solves: _Solves,
               blocks: dict[str, Any], base: dict[str, Any]) -> SynthesisResult:
    """Return the certified result: the rate lo, its certificate P and the checks."""
    assert best.x is not None
    notes = list(problem.notes)
    P = gevp.certificate(best.x)
    verification = verify_gain(model, K)
    verification['lmi_residual'] = gevp.sdp(level).max_eig(best.x)
    verification['bisection_solves'] = solves.count
    verification['alpha_upper_bound'] = hi
    if notes:
        verification['warnings'] = notes
    region, mass = region_of(model, problem)
    return SynthesisResult(
        K=K, P=P, Y=None, W=None, trace_y=None, p_norm=float(np.linalg.norm(P, 2)), alpha=lo,
        status=Status.OPTIMAL, reason='; '.join(notes), solver=best.solver,
        solve_time_s=solves.time_s, blocks=blocks, verification=verification,
        certified_region=region, certified_mass=mass, **base)


def _bisect(feasible: Any, good: float, bad: float, best: Any) -> tuple[float, float, Any]:
    """Bisect between a feasible level ``good`` and an infeasible one ``bad``.

    Either may be the larger (the decay rate grows towards infeasibility, the
    decay factor ρ shrinks towards it). Stops when they are within BISECTION_RTOL of
    the larger; returns the last feasible level, the last infeasible one, and the
    solve that proved the feasible one.
    """
    while abs(good - bad) > BISECTION_RTOL * max(abs(good), abs(bad)):
        mid = 0.5 * (good + bad)
        ok, out, _ = feasible(mid)
        if ok:
            good, best = mid, out
        else:
            bad = mid
    return good, bad, best
