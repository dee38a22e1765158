"""Theorem 1: the largest decay rate that a common quadratic certificate proves for a given gain.

For u = K x, bisection on alpha over the feasibility of

    A_cl^T P + P A_cl + alpha P ⪯ 0  at every block (or the coupled Galerkin LMI),
    P ⪰ 0, tr P fixed,

a generalised eigenvalue problem in P. It is posed in the coordinates of the
nominal closed loop's Lyapunov function, which balance the F-16 problem as the
Riccati coordinates balance synthesis.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg as sla

from .blocks import Layout
from .model import UncertainModel, check_shape
from .names import Formulation, Method, Status, Truncation, choice
from .problem import blocks_info, pose
from .region import scenario_epsilon
from .result import SynthesisResult
from .scaling import msqrt
from .sdp import SDP, BlockGroup, SolveOutcome, sym_basis, sym_from_coords
from .solvers import check_solver, solve_sdp
from .synthesis import check_order, check_samples, galerkin_closed_loop, region_of
from .theorems import BISECTION_RTOL
from .verify import verify_gain

__all__ = ['analyze']


def analyze(model: UncertainModel, K: Any, method: str = 'pc', *, order: int = 5,
            truncation: str = 'total', samples: int = 200, seed: int = 0,
            formulation: str = 'auto', reduce: bool = True, solver: str = 'auto',
            scenario_beta: float = 1e-6) -> SynthesisResult:
    """Certify EMS stability of u = Kx with the largest decay rate alpha (Theorem 1, a GEVP).

    Parameters
    ----------
    model
        The uncertain model.
    K
        The gain, m x n (u = K x).
    method, order, truncation, samples, seed, formulation, reduce, solver, scenario_beta
        As for :func:`~pc_robust_ros.core.synthesis.synthesize`.

    Returns
    -------
    SynthesisResult
        ``alpha`` is the certified decay rate and ``P`` its certificate;
        status ``infeasible`` when no alpha >= 0 can be certified.
    """
    K = check_shape(K, model.m, model.n, 'K')
    method_ = choice(Method, method, 'method')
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
    eig_max = float(np.linalg.eigvals(Acl).real.max())
    # Coordinates from the nominal closed loop's Lyapunov function.
    A0, B0 = model.nominal()
    Acl0 = A0 + B0 @ K
    L = np.eye(n)
    if np.linalg.eigvals(Acl0).real.max() < 0:
        Pk = sla.solve_continuous_lyapunov(Acl0.T, -(model.Q + K.T @ model.R @ K + 1e-9 *
                                                     np.eye(n)))
        Pk = 0.5 * (Pk + Pk.T)
        if np.linalg.eigvalsh(Pk).min() > 0:
            L = msqrt(Pk, -0.5)
    Li = np.linalg.inv(L)
    big = Acl.shape[-1]
    Lb = np.kron(np.eye(big // n), L)
    Acl_z = np.linalg.inv(Lb) @ Acl @ Lb
    V = Layout(p=n * (n + 1) // 2, t=1)
    E = sym_basis(n)
    Eb = np.stack([np.kron(np.eye(big // n), e) for e in E])

    def build(alpha: float) -> SDP:
        J = Acl_z.shape[0]
        F = np.zeros((J, V.n, big, big))
        AtE = np.einsum('jki,vkl->jvil', Acl_z, Eb)  # A^T E
        F[:, V.slices['p']] = AtE + AtE.transpose(0, 1, 3, 2) + alpha * Eb
        F[:, V.slices['t']] = -np.eye(big)
        g1 = BlockGroup(np.zeros((J, big, big)), F, 'nodes')
        g2 = BlockGroup(np.zeros((1, n, n)), V.coef('p', -E)[None], 'P >= 0')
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
        out = solve_sdp(sdp, 'clarabel' if solver == 'auto' else solver)
        if not out.ok and solver == 'auto':
            out = solve_sdp(sdp, 'cvxopt')
        total += out.solve_time_s
        solves += 1
        return bool(out.ok and out.x is not None and out.x[V.slices['t']][0] < -1e-9), out, sdp

    hi = -2.0 * eig_max
    ok0, out0, sdp0 = feasible(0.0) if hi > 0 else (False, None, build(0.0))
    blocks = blocks_info(sdp0, problem, model)
    notes = list(problem.notes)
    if not ok0:
        where = 'at a block' if problem.points is not None else 'for the Galerkin system'
        reason = (f'infeasible: A + BK is not Hurwitz {where} (max Re λ = {eig_max:.4g})'
                  if hi <= 0 else 'infeasible: no common P certifies EMS stability')
        return SynthesisResult(K=K, P=None, Y=None, W=None, trace_y=None, p_norm=None,
                               alpha=None, status=Status.INFEASIBLE,
                               reason='; '.join(notes + [reason]), solver='clarabel',
                               solve_time_s=total, blocks=blocks,
                               verification=verify_gain(model, K), scenario_epsilon=eps, **base)
    lo, best = 0.0, out0
    while hi - lo > BISECTION_RTOL * hi:
        mid = 0.5 * (lo + hi)
        ok, out, _ = feasible(mid)
        if ok:
            lo, best = mid, out
        else:
            hi = mid
    assert best is not None and best.x is not None
    Pz = sym_from_coords(best.x[V.slices['p']], n)
    P = Li.T @ Pz @ Li
    P = 0.5 * (P + P.T)
    verification = verify_gain(model, K)
    verification['lmi_residual'] = build(lo).max_eig(best.x)
    verification['bisection_solves'] = solves
    verification['alpha_upper_bound'] = hi
    if notes:
        verification['warnings'] = notes
    region, mass = region_of(model, problem)
    return SynthesisResult(
        K=K, P=P, Y=None, W=None, trace_y=None, p_norm=float(np.linalg.norm(P, 2)), alpha=lo,
        status=Status.OPTIMAL, reason='; '.join(notes), solver=best.solver,
        solve_time_s=total, blocks=blocks, verification=verification, certified_region=region,
        certified_mass=mass, scenario_epsilon=eps, **base)
