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
from .factored import Embedding, FactoredGroup, Term
from .model import UncertainModel, check_shape
from .names import Formulation, Method, Status, Truncation, choice
from .problem import blocks_info, pose
from .result import SynthesisResult
from .scaling import msqrt
from .scenario import scenario_epsilon
from .sdp import SDP, SolveOutcome, sym_basis, sym_from_coords
from .solvers import check_solver, solve_sdp, structured
from .synthesis import (
    check_order,
    check_samples,
    galerkin_closed_loop,
    region_of,
    with_sample_time,
)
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
    method_ = choice(Method, method, 'method')
    if method_ in (Method.PC_LOWER_BOUND, Method.COVERAGE):
        raise ValueError(f'method {method_} designs a gain; certify one with method pc, or '
                         'find its largest certified box with certify')
    formulation_ = choice(Formulation, formulation, 'formulation')
    if formulation_ is Formulation.DENSE:
        raise ValueError("formulation 'dense' is the Theorem 3 LMI; use auto, split or coupled")
    check_order(method_, order)
    check_samples(method_, samples)
    check_solver(solver)
    problem = pose(model, method_, order=order,
                   truncation=choice(Truncation, truncation, 'truncation'), samples=samples,
                   seed=seed, formulation=formulation_, theorem=1, reduce=reduce)
    n = model.n
    if problem.points is not None:
        A, B = model.structure.matrices(problem.points.g)
        Acl = A + B @ K
    else:
        assert problem.gal is not None
        Acl = galerkin_closed_loop(problem.gal, K)[None]
    discrete = model.discrete
    eig_max = float(stability_measure(Acl, discrete).max())
    L = gain_coordinates(model, K)
    Li = np.linalg.inv(L)
    big = Acl.shape[-1]
    Lb = np.kron(np.eye(big // n), L)
    Acl_z = np.linalg.inv(Lb) @ Acl @ Lb
    V = Layout(p=n * (n + 1) // 2, t=1)
    coupled = problem.points is None
    E = sym_basis(n)
    blocks_per = big // n
    ip, it = V.sym('p', n), V.full('t', 1, 1)

    def seed(halves: int) -> FloatArray | None:
        # A coupled block is solved on an active subspace (the congruence I ⊗ L keeps
        # the basis directions where it starts).
        return galerkin_seed(problem.gal, halves) if coupled else None  # type: ignore[arg-type]

    def build(alpha: float) -> SDP:
        """Return the program at decay rate alpha (ρ = alpha in discrete time)."""
        J = Acl_z.shape[0]
        At = Acl_z.transpose(0, 2, 1)
        half = np.broadcast_to(0.5 * np.eye(big), (J, big, big))
        if discrete:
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
                               seed=seed(2))
        else:
            # Sym(A_clᵀ 𝒫) + alpha 𝒫 - t I ⪯ 0.
            emb = (Embedding(np.arange(big), blocks_per, (Term(ip, At + alpha * half),)),
                   Embedding(np.arange(big), big, (Term(it, -0.5 * np.eye(big)),)))
            g1 = FactoredGroup(np.zeros((J, big, big)), V.n, emb, 'nodes', seed=seed(1))
        g2 = psd_block(V, 'p', n, 0.0, 'P >= 0')
        Eq = np.zeros((1, V.n))
        Eq[0, V.slices['p']] = np.einsum('vaa->v', E)
        c = np.zeros(V.n)
        c[V.slices['t']] = 1.0
        return SDP(c, (g1, g2), Eq, np.array([float(n)]))

    total = 0.0
    solves = 0
    base = dict(method=method_, order=order if method_ is Method.PC else None,
                samples=samples if method_ is Method.MC else None,
                seed=seed if method_ is Method.MC else None, formulation=problem.formulation,
                n_variables=V.n)
    eps = (scenario_epsilon(n * (n + 1) // 2, samples, scenario_beta)
           if method_ is Method.MC else None)

    def feasible(alpha: float) -> tuple[bool, SolveOutcome, SDP]:
        nonlocal total, solves
        sdp = build(alpha)
        first = 'cvxopt' if solver == 'auto' and structured(sdp) else solver
        out = solve_sdp(sdp, 'clarabel' if first == 'auto' else first)
        if not out.ok and solver == 'auto' and first != 'cvxopt':
            out = solve_sdp(sdp, 'cvxopt')
        total += out.solve_time_s
        solves += 1
        return bool(out.ok and out.x is not None and out.x[V.slices['t']][0] < -1e-9), out, sdp

    if discrete:
        # Bisection on ρ, from the spectral radius (a lower bound) to 1.
        start, hi = 1.0, 1.0
        stable = eig_max < 1
    else:
        start, hi = 0.0, -2.0 * eig_max
        stable = hi > 0
    ok0, out0, sdp0 = feasible(start) if stable else (False, None, build(start))
    blocks = blocks_info(sdp0, problem, model)
    notes = list(problem.notes)
    if not ok0:
        where = 'at a block' if problem.points is not None else 'for the Galerkin system'
        unstable = (f'A + BK is not Schur stable {where} (max |λ| = {eig_max:.4g})'
                    if discrete else f'A + BK is not Hurwitz {where} (max Re λ = {eig_max:.4g})')
        reason = (f'infeasible: {unstable}' if not stable
                  else 'infeasible: no common P certifies EMS stability')
        return SynthesisResult(K=K, P=None, Y=None, W=None, trace_y=None, p_norm=None,
                               alpha=None, status=Status.INFEASIBLE,
                               reason='; '.join(notes + [reason]), solver='clarabel',
                               solve_time_s=total, blocks=blocks,
                               verification=verify_gain(model, K), scenario_epsilon=eps,
                               sample_time=model.sample_time, **base)
    if discrete:
        # Feasible at ρ = 1 (hi); the smallest feasible ρ lies in [spectral radius, 1].
        # The spectral radius of the closed loop is a lower bound that is often nearly
        # tight (5.7e-9 apart for the F-16 at T = 0.1 s, order 2), so the bracket is
        # first narrowed from below: 3-6 solves instead of about 24.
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
        hi, lo, best = _bisect(feasible, hi, lo, best)
        rho = hi
        lo, hi = -2.0 * math.log(rho) / model.sample_time, -2.0 * math.log(max(lo, 1e-300)) \
            / model.sample_time
        level = rho
    else:
        lo, hi, best = _bisect(feasible, 0.0, hi, out0)
        level = lo
    assert best is not None and best.x is not None
    Pz = sym_from_coords(best.x[V.slices['p']], n)
    P = Li.T @ Pz @ Li
    P = 0.5 * (P + P.T)
    verification = verify_gain(model, K)
    verification['lmi_residual'] = build(level).max_eig(best.x)
    verification['bisection_solves'] = solves
    verification['alpha_upper_bound'] = hi
    if notes:
        verification['warnings'] = notes
    region, mass = region_of(model, problem)
    return SynthesisResult(
        K=K, P=P, Y=None, W=None, trace_y=None, p_norm=float(np.linalg.norm(P, 2)), alpha=lo,
        status=Status.OPTIMAL, reason='; '.join(notes), solver=best.solver,
        solve_time_s=total, blocks=blocks, verification=verification, certified_region=region,
        certified_mass=mass, scenario_epsilon=eps, sample_time=model.sample_time, **base)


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
