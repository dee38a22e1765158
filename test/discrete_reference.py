"""An independent dense formulation of the discrete-time Theorem 3 (and Theorem 1), in cvxpy.

Nothing here imports pc_robust_ros: the model is hard-coded, the orthonormal Legendre
basis and the Gauss-Legendre rule come from numpy, the zero-order hold from scipy's
matrix exponential, and the LMIs are written out densely, term by term.

Theorem 3 in discrete time is the Schur-complement form of

    𝒴 ⪰ (Ā𝒴 + B̄𝒲)ᵀ 𝒴⁻¹ (Ā𝒴 + B̄𝒲) + 𝒴 Q̄ 𝒴 + 𝒲ᵀ R̄ 𝒲,
    𝒴 = I ⊗ Y, 𝒲 = I ⊗ W, Q̄ = I ⊗ Q, R̄ = I ⊗ R, max tr Y, K = W Y⁻¹ (u = K x),

on the Galerkin system Ā = E[Φ Φᵀ ⊗ A_d(Δ)], B̄ = E[Φ Φᵀ ⊗ B_d(Δ)]. The F-16 is badly
scaled (its Riccati matrix spans about 1e-3 .. 1e3), so the LMI is posed in coordinates in
which the nominal discrete Riccati matrix is the identity, then mapped back; see
:func:`dense_discrete_theorem3`. The LMIs are degenerate at the optimum, so each solver walks
a tolerance ladder until it says 'optimal', and :func:`certify_theorem3` brackets tr Y* from a
verified feasible point and a weak-duality bound, trusting no solver status.

``python test/discrete_reference.py`` regenerates ``test/data/discrete_reference.json``.
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable
from pathlib import Path

import cvxpy as cp
import numpy as np
import scipy
import scipy.linalg as sla
from numpy.polynomial import legendre

JSON_PATH = Path(__file__).resolve().parent / 'data' / 'discrete_reference.json'


# --------------------------------------------------------------------------- models


def f16_matrices() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The continuous F-16 of ``config/f16.yaml``: A(d) = A0 + d A1, B, Q, R, d ~ U(-1, 1).

    Returns
    -------
    tuple of numpy.ndarray
        ``A0`` (5, 5), ``A1`` (5, 5), ``B`` (5, 2), ``Q`` (5, 5), ``R`` (2, 2).
    """
    A0 = np.array([[0.1658, -13.1013, -7.2748, -32.1739, 0.2780],
                   [0.0018, -0.1301, 0.9276, 0.0, -0.0012],
                   [0.0, -0.6436, -0.4763, 0.0, 0.0],
                   [0.0, 0.0, 1.0, 0.0, 0.0],
                   [0.0, 0.0, 0.0, 0.0, -1.0]])
    # Entries [0, 2] and [1, 2] are c * (1 + 0.4 d): their d-coefficient is 0.4 c.
    A1 = np.zeros((5, 5))
    A1[0, 2] = 0.4 * -7.2748
    A1[1, 2] = 0.4 * 0.9276
    B = np.array([[0.0, -0.0706],
                  [0.0, -0.0004],
                  [0.0, -0.0157],
                  [0.0, 0.0],
                  [64.94, 0.0]])
    Q = np.diag([1.0e-1, 1.0e2, 1.0e-2, 1.0, 1.0e-3])
    R = np.diag([1.0e2, 5.0e-3])
    return A0, A1, B, Q, R


def random3_matrices(seed: int = 14) -> dict[str, np.ndarray]:
    """The random 3-state, 1-input affine discrete-time model A_d(d) = A0 + d A1, B_d = B0.

    The recipe (the calls in this order, one generator): ``rng = default_rng(seed)``;
    ``A0 = 0.5 * rng.standard_normal((3, 3))`` rescaled so that its spectral radius is
    1.1 (open-loop unstable); ``A1 = 0.1 * rng.standard_normal((3, 3))``;
    ``B0 = rng.standard_normal((3, 1))``; ``Q = I``, ``R = [[1]]``.

    Returns
    -------
    dict
        ``A0``, ``A1``, ``B0``, ``Q``, ``R``.
    """
    rng = np.random.default_rng(seed)
    A0 = 0.5 * rng.standard_normal((3, 3))
    A0 *= 1.1 / max(abs(np.linalg.eigvals(A0)))
    A1 = 0.1 * rng.standard_normal((3, 3))
    B0 = rng.standard_normal((3, 1))
    return {'A0': A0, 'A1': A1, 'B0': B0, 'Q': np.eye(3), 'R': np.eye(1)}


def zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation: expm([[A, B], [0, 0]] T) = [[Ad, Bd], [0, I]].

    Returns
    -------
    tuple of numpy.ndarray
        ``Ad`` (n, n) and ``Bd`` (n, m).
    """
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = sla.expm(M * T)
    return E[:n, :n], E[:n, n:]


# --------------------------------------------------------------------------- Galerkin


def legendre_galerkin(fun: Callable[[float], np.ndarray], order: int, nodes: int
                      ) -> np.ndarray:
    """Galerkin matrix E[Φ Φᵀ ⊗ M(d)] for d ~ U(-1, 1) by a Gauss-Legendre rule.

    Φ_k = sqrt(2k + 1) P_k(d), k = 0..order, is orthonormal under the uniform density.
    The basis index is the outer one (Φ ⊗ I_n): block (i, j), of the shape of M, is
    E[Φ_i Φ_j M(d)].

    Parameters
    ----------
    fun
        d -> M(d), a (p, q) matrix.
    order
        Highest Legendre degree.
    nodes
        Number of Gauss-Legendre nodes.

    Returns
    -------
    numpy.ndarray
        Shape ((order + 1) p, (order + 1) q).
    """
    x, w = legendre.leggauss(nodes)
    w = w / 2.0  # leggauss integrates against dx on [-1, 1]; the density is 1/2
    terms = order + 1
    phi = np.stack([np.sqrt(2 * k + 1) * legendre.legval(x, np.eye(terms)[k])
                    for k in range(terms)], axis=1)                 # (nodes, terms)
    Ms = np.stack([np.atleast_2d(np.asarray(fun(float(xi)), dtype=float)) for xi in x])
    p, q = Ms.shape[1:]
    out = np.einsum('ka,kij,kb->aibj', phi * w[:, None], Ms, phi, optimize=True)
    return out.reshape(terms * p, terms * q)


def zoh_galerkin(A0: np.ndarray, A1: np.ndarray, B: np.ndarray, T: float, order: int,
                 nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Ā, B̄ of the ZOH of A(d) = A0 + d A1 with constant B (B_d depends on d through A)."""
    Abar = legendre_galerkin(lambda d: zoh(A0 + d * A1, B, T)[0], order, nodes)
    Bbar = legendre_galerkin(lambda d: zoh(A0 + d * A1, B, T)[1], order, nodes)
    return Abar, Bbar


# --------------------------------------------------------------------------- Theorem 3

#: Tolerances tried in turn (gap and feasibility alike) until a solver reports 'optimal'.
#: These LMIs are degenerate at the optimum (several directions of the slack are nearly
#: singular, and the multiplier is not unique), so double precision stalls somewhere
#: between 1e-10 and 1e-7 depending on the case; asking too much gives 'optimal_inaccurate'
#: or a solver error, asking too little throws accuracy away.
TOL_LADDER: tuple[float, ...] = (1e-10, 3e-10, 1e-9, 3e-9, 1e-8, 3e-8, 1e-7, 3e-7, 1e-6)


def solver_options(solver: str, tol: float, tuned: bool = True) -> dict:
    """cvxpy keyword options for ``solver`` with every stopping tolerance set to ``tol``.

    ``tuned`` (Clarabel only) switches off chordal decomposition and the dynamic and
    proportional static regularisation: needed for the Theorem 3 LMIs, harmful for the
    Theorem 1 margin problems (there Clarabel's defaults work and these settings fail).
    """
    if solver == 'CLARABEL':
        opts = {'max_iter': 500, 'tol_gap_abs': tol, 'tol_gap_rel': tol, 'tol_feas': tol}
        if tuned:
            # With its defaults Clarabel stalls on the F-16 Theorem 3 LMIs and, when it does
            # say 'optimal', is off by up to 2e-6 in tr Y; with these three switched off it
            # agrees with the certified bracket to < 1e-7 (at the price of one large PSD
            # cone: slower).
            opts.update(chordal_decomposition_enable=False,
                        dynamic_regularization_enable=False,
                        static_regularization_proportional=1e-16)
        return opts
    if solver == 'CVXOPT':
        return {'max_iters': 500, 'abstol': tol, 'reltol': tol, 'feastol': tol}
    raise ValueError(f'unknown solver {solver!r}')


def _psd_power(M: np.ndarray, power: float) -> np.ndarray:
    """Symmetric M^power of a symmetric positive definite M (by eigh, so it stays symmetric)."""
    lam, V = np.linalg.eigh(0.5 * (M + M.T))
    return (V * lam ** power) @ V.T


def _z_coordinates(Abar: np.ndarray, Bbar: np.ndarray, Q: np.ndarray, R: np.ndarray,
                   terms: int, P0: np.ndarray) -> dict:
    """The Galerkin data in z = L⁻¹ x, v = R^½ u, L = P0^(-½) (see dense_discrete_theorem3)."""
    N = terms
    n, m = Abar.shape[0] // N, Bbar.shape[1] // N
    assert Abar.shape == (N * n, N * n) and Bbar.shape == (N * n, N * m)
    L, Linv = _psd_power(P0, -0.5), _psd_power(P0, 0.5)
    Rih = _psd_power(R, -0.5)
    eye = np.eye(N)
    LtL = L.T @ L
    return {'N': N, 'n': n, 'm': m, 'L': L, 'Linv': Linv, 'Rih': Rih,
            'Az': np.kron(eye, Linv) @ Abar @ np.kron(eye, L),
            'Bz': np.kron(eye, Linv) @ Bbar @ np.kron(eye, Rih),
            'Fbar': np.kron(eye, _psd_power(Q, 0.5) @ L),     # (I⊗F_z), F_zᵀF_z = LᵀQL
            # tr Y = tr(Lᵀ L Y_z) = scale * tr(weight Y_z); weight has trace 1.
            'weight': LtL / np.trace(LtL), 'scale': float(np.trace(LtL))}


def _lmi_cvx(z: dict, Yz: cp.Expression, Wz: cp.Expression) -> cp.Expression:
    """The 4x4 Schur-form LMI in z as a cvxpy expression (symmetrised for cvxpy's benefit)."""
    eye = np.eye(z['N'])
    a, c = z['N'] * z['n'], z['N'] * z['m']
    Ybar, Wbar = cp.kron(eye, Yz), cp.kron(eye, Wz)
    M = z['Az'] @ Ybar + z['Bz'] @ Wbar
    F, Zr = z['Fbar'], np.zeros
    blk = cp.bmat([[Ybar, M.T, Ybar @ F.T, Wbar.T],
                   [M, Ybar, Zr((a, a)), Zr((a, c))],
                   [F @ Ybar, Zr((a, a)), np.eye(a), Zr((a, c))],
                   [Wbar, Zr((c, a)), Zr((c, a)), np.eye(c)]])
    # blk is symmetric by construction; the symmetrisation only lets cvxpy know it.
    return 0.5 * (blk + blk.T)


def _lmi_num(z: dict, Yz: np.ndarray, Wz: np.ndarray) -> np.ndarray:
    """The same LMI as :func:`_lmi_cvx`, evaluated in numpy."""
    eye = np.eye(z['N'])
    a, c = z['N'] * z['n'], z['N'] * z['m']
    Ybar, Wbar = np.kron(eye, Yz), np.kron(eye, Wz)
    M = z['Az'] @ Ybar + z['Bz'] @ Wbar
    F, Zr = z['Fbar'], np.zeros
    blk = np.block([[Ybar, M.T, Ybar @ F.T, Wbar.T],
                    [M, Ybar, Zr((a, a)), Zr((a, c))],
                    [F @ Ybar, Zr((a, a)), np.eye(a), Zr((a, c))],
                    [Wbar, Zr((c, a)), Zr((c, a)), np.eye(c)]])
    return 0.5 * (blk + blk.T)


def _solve_once(z: dict, solver: str, tol: float) -> dict:
    """One cvxpy solve of max tr Y in z at tolerance ``tol``."""
    Yz = cp.Variable((z['n'], z['n']), symmetric=True)
    Wz = cp.Variable((z['m'], z['n']))
    con = _lmi_cvx(z, Yz, Wz) >> 0
    prob = cp.Problem(cp.Maximize(cp.trace(z['weight'] @ Yz)), [con])
    t0 = time.perf_counter()
    try:
        prob.solve(solver=solver, **solver_options(solver, tol))
    except cp.error.SolverError:
        # A stall is reported as a status; the caller moves down the ladder.
        pass
    out = {'status': prob.status, 'tol': tol, 'solve_s': time.perf_counter() - t0}
    if Yz.value is not None:
        out.update(Y_z=0.5 * (Yz.value + Yz.value.T), W_z=np.asarray(Wz.value),
                   Z=None if con.dual_value is None else np.asarray(con.dual_value))
    return out


def dense_discrete_theorem3(Abar: np.ndarray, Bbar: np.ndarray, Q: np.ndarray,
                            R: np.ndarray, terms: int, P0: np.ndarray | None = None,
                            solver: str = 'CVXOPT', tols: tuple[float, ...] = TOL_LADDER
                            ) -> dict:
    """Max tr Y of the discrete-time PC Theorem 3 (dense Galerkin LMI, Schur form).

    The LMI, with 𝒴 = I ⊗ Y, 𝒲 = I ⊗ W, Q = Fᵀ F, R = Gᵀ G (F = Q^½, G = R^½),

        [[𝒴,           (Ā𝒴 + B̄𝒲)ᵀ, 𝒴 (I⊗F)ᵀ, 𝒲ᵀ (I⊗G)ᵀ],
         [Ā𝒴 + B̄𝒲,    𝒴,           0,          0         ],
         [(I⊗F) 𝒴,     0,           I,          0         ],
         [(I⊗G) 𝒲,     0,           0,          I         ]] ⪰ 0,

    is posed in the coordinates z = L⁻¹ x, v = R^½ u with L = P0^(-½): there Ā_z =
    (I⊗L⁻¹) Ā (I⊗L), B̄_z = (I⊗L⁻¹) B̄ (I⊗R^(-½)), F_z = F L, G_z = I, and the nominal
    optimum is Y_z = I, so every block is O(1), whereas in x the F-16's blocks span six
    decades. The objective tr Y = tr(L Y_z Lᵀ) is divided by tr(P0⁻¹) (a constant, so the
    argmax is unchanged) to keep it O(1) for the solvers' gap tests. Back in x:
    Y = L Y_z Lᵀ, W = R^(-½) W_z Lᵀ, K = W Y⁻¹.

    Parameters
    ----------
    Abar, Bbar
        Galerkin matrices, (terms n, terms n) and (terms n, terms m), basis index outer.
    Q, R
        Stage cost x_kᵀ Q x_k + u_kᵀ R u_k (positive definite).
    terms
        Number of PC basis functions.
    P0
        Defines the coordinates (any positive definite choice has the same optimum);
        default: the discrete Riccati solution of the mean blocks Ā[:n, :n], B̄[:n, :m].
    solver
        'CLARABEL' or 'CVXOPT'.
    tols
        Tolerances tried in turn until the status is 'optimal' (see :data:`TOL_LADDER`).

    Returns
    -------
    dict
        ``status`` and ``tol`` of the accepted (or last) attempt, ``attempts`` (tol,
        status pairs), ``solve_s`` (that attempt) and ``total_s`` (the whole ladder); with a
        solution also ``trace_y``, ``K`` (m, n), ``Y``, ``W``, ``Y_z``, ``W_z``, ``Z`` (the
        multiplier of the LMI in z) and ``min_eig_z`` (smallest eigenvalue of the LMI in z).
    """
    n, m = Abar.shape[0] // terms, Bbar.shape[1] // terms
    if P0 is None:
        P0 = sla.solve_discrete_are(Abar[:n, :n], Bbar[:n, :m], Q, R)
    z = _z_coordinates(Abar, Bbar, Q, R, terms, P0)
    attempts: list[tuple[float, str | None]] = []
    t0 = time.perf_counter()
    for tol in tols:
        run = _solve_once(z, solver, tol)
        attempts.append((tol, run['status']))
        if run['status'] == 'optimal':
            break
    out = {k: v for k, v in run.items() if k not in ('Y_z', 'W_z', 'Z')}
    out.update(attempts=attempts, total_s=time.perf_counter() - t0)
    if 'Y_z' not in run:
        return out
    Yz, Wz = run['Y_z'], run['W_z']
    Y = z['L'] @ Yz @ z['L'].T
    W = z['Rih'] @ Wz @ z['L'].T
    out.update(trace_y=float(np.trace(Y)), Y=Y, W=W, K=W @ np.linalg.inv(Y), Y_z=Yz, W_z=Wz,
               Z=run['Z'], min_eig_z=float(np.linalg.eigvalsh(_lmi_num(z, Yz, Wz)).min()))
    return out


def certify_theorem3(Abar: np.ndarray, Bbar: np.ndarray, Q: np.ndarray, R: np.ndarray,
                     terms: int, P0: np.ndarray, Yz: np.ndarray, Wz: np.ndarray,
                     Z: np.ndarray) -> dict:
    """Bracket the optimum tr Y* from a solver's primal and dual, trusting no status.

    Write the LMI in z as F(x) = F0 + Σ x_i F_i ⪰ 0 over x = (Y_z[i, j] for i ≤ j, W_z)
    and the objective as cᵀx (scaled by tr(P0⁻¹) to give tr Y).

    Lower bound: a point verified feasible. The solver's x* may violate the LMI by
    ε = max(0, -λ_min F(x*)); with an interior point x_c (max t s.t. F(x) ⪰ t I, t_c > 0),
    F(θ x* + (1-θ) x_c) ⪰ (-θ ε + (1-θ) t_c) I, so θ = t_c / (t_c + ε) (then backed off
    until eigvalsh confirms λ_min ≥ 0) gives a feasible point and its tr Y.

    Upper bound, by weak duality with any symmetric Z: for feasible x,
    cᵀx = tr(F0 Z) - tr(F(x) Z) + xᵀr, r_i = c_i + tr(F_i Z), hence
    cᵀx ≤ tr(F0 Z) + max(0, -λ_min Z) tr F(x) + ‖x‖ ‖r‖. The feasible set is bounded:
    the mean-mode block of the LMI is the Riccati inequality of the mean model (Ā_00,
    B̄_00), so Y ⪯ P_mean⁻¹ (P_mean its stabilising Riccati solution), Y_z ⪯ L⁻¹ P_mean⁻¹
    L⁻ᵀ =: Y_m, τ = tr Y_m; and 𝒴 ⪰ 𝒲ᵀ𝒲 in z, so ‖W_z‖²_F ≤ τ. Thus
    tr F(x) ≤ 2 N τ + N (n + m) and ‖x‖ ≤ sqrt(τ² + τ).

    Returns
    -------
    dict
        ``lower``, ``upper`` (in units of tr Y), ``rel_width``, ``theta``, ``eps_primal``,
        ``t_interior``, ``dual_min_eig``, ``dual_residual``, ``tau``.
    """
    z = _z_coordinates(Abar, Bbar, Q, R, terms, P0)
    N, n, m = z['N'], z['n'], z['m']
    # The affine map x -> F(x), by evaluating the numpy LMI at basis points.
    basis: list[tuple[np.ndarray, np.ndarray]] = []
    for i in range(n):
        for j in range(i, n):
            E = np.zeros((n, n))
            E[i, j] = E[j, i] = 1.0
            basis.append((E, np.zeros((m, n))))
    for i in range(m):
        for j in range(n):
            E = np.zeros((m, n))
            E[i, j] = 1.0
            basis.append((np.zeros((n, n)), E))
    F0 = _lmi_num(z, np.zeros((n, n)), np.zeros((m, n)))
    Fs = np.stack([_lmi_num(z, Ye, We) - F0 for Ye, We in basis])
    c = np.array([np.sum(z['weight'] * Ye) for Ye, _ in basis])

    # Lower bound: a verified feasible point between x* and an interior point.
    Yc, Wc, t = (cp.Variable((n, n), symmetric=True), cp.Variable((m, n)), cp.Variable())
    prob = cp.Problem(cp.Maximize(t), [_lmi_cvx(z, Yc, Wc) >> t * np.eye(F0.shape[0])])
    prob.solve(solver='CVXOPT')
    Ycv, Wcv = 0.5 * (Yc.value + Yc.value.T), np.asarray(Wc.value)
    t_c = float(np.linalg.eigvalsh(_lmi_num(z, Ycv, Wcv)).min())
    if not t_c > 0:
        raise RuntimeError(f'no interior point found (t_c = {t_c})')
    eps = max(0.0, -float(np.linalg.eigvalsh(_lmi_num(z, Yz, Wz)).min()))
    theta, back = t_c / (t_c + eps), 0.0
    while True:
        Yt, Wt = theta * Yz + (1 - theta) * Ycv, theta * Wz + (1 - theta) * Wcv
        if np.linalg.eigvalsh(_lmi_num(z, Yt, Wt)).min() >= 0.0:
            break
        back = max(2 * back, 1e-15)
        theta = t_c / (t_c + eps + back)
    lower = float(np.trace(z['L'] @ Yt @ z['L'].T))

    # Upper bound: weak duality with the solver's multiplier.
    Zs = 0.5 * (Z + Z.T)
    r = c + np.einsum('kij,ij->k', Fs, Zs)
    if np.linalg.norm(c - np.einsum('kij,ij->k', Fs, Zs)) < np.linalg.norm(r):
        raise RuntimeError('multiplier has the opposite sign convention')
    P_mean = sla.solve_discrete_are(Abar[:n, :n], Bbar[:n, :m], Q, R)
    Ym = z['Linv'] @ np.linalg.inv(P_mean) @ z['Linv'].T
    tau = float(np.trace(Ym))
    mu = max(0.0, -float(np.linalg.eigvalsh(Zs).min()))
    bound = (float(np.sum(F0 * Zs)) + mu * (2 * N * tau + N * (n + m))
             + float(np.linalg.norm(r)) * np.sqrt(tau ** 2 + tau))
    upper = z['scale'] * bound
    return {'lower': lower, 'upper': upper, 'rel_width': (upper - lower) / abs(upper),
            'theta': theta, 'eps_primal': eps, 't_interior': t_c, 'dual_min_eig': -mu,
            'dual_residual': float(np.linalg.norm(r)), 'tau': tau}


# --------------------------------------------------------------------------- Theorem 1


def _rho_certificate(Acl: np.ndarray, P: np.ndarray, N: int) -> float:
    """The rho that a given P ≻ 0 certifies exactly: sqrt(λ_max(Āᵀ𝒫Ā, 𝒫)), no solver."""
    Pbar = np.kron(np.eye(N), 0.5 * (P + P.T))
    lam = sla.eigh(Acl.T @ Pbar @ Acl, Pbar, eigvals_only=True)
    return float(np.sqrt(max(lam.max(), 0.0)))


def bisection_rho(Acl_bar: np.ndarray, n: int, tol: float = 1e-9, solver: str = 'CLARABEL'
                  ) -> dict:
    """Theorem 1, discrete time: min rho with P ⪰ I, Ā_clᵀ (I⊗P) Ā_cl ⪯ rho² (I⊗P).

    Bisection on rho between the spectral radius of Ā_cl (a lower bound: any such P makes
    every eigenvalue |λ| ≤ rho) and the rho certified by P = S, S the Stein solution
    A0ᵀ S A0 - S = -I of the mean block A0 = Ā_cl[:n, :n]. Each step is posed in the
    coordinates P = S^½ P_s S^½ (the nominal certificate is P_s = I), Ā_s = (I⊗S^½) Ā_cl
    (I⊗S^(-½)), as the margin problem

        max t  s.t.  [[rho² 𝒫_s, Ā_sᵀ 𝒫_s], [𝒫_s Ā_s, 𝒫_s]] ⪰ t I,  P_s ⪰ t I,  tr P_s = n.

    The feasible P form a cone, so the normalisation tr P_s = n stands in for P ⪰ I (any
    P ≻ 0 of the cone scales to P ⪰ I) and keeps the problem bounded. The step's decision
    trusts no solver for feasibility: the returned P certifies, by a generalised eigenvalue
    problem, rho_c(P) = sqrt(λ_max(Āᵀ𝒫Ā, 𝒫)) exactly; hi becomes min(hi, rho_c), and if
    rho_c > mid (no certificate at mid, or no 'optimal' solve at all) lo becomes mid. So
    ``rho`` is always a certified upper bound and ``spectral_radius`` a certified lower one;
    ``rho_lo`` is only where the solver could no longer certify. The margin t* is tiny near
    rho* (of order (rho - rho*) λ_min(𝒫)), which is why its sign is not used.

    Parameters
    ----------
    Acl_bar
        Galerkin closed loop Ā + B̄ (I⊗K), (terms n, terms n).
    n
        State dimension.
    tol
        Bisection stops when hi - lo < tol.
    solver
        'CLARABEL' or 'CVXOPT'; each step walks :data:`TOL_LADDER` until 'optimal'.

    Returns
    -------
    dict
        ``rho`` (certified upper bound), ``rho_lo``, ``spectral_radius`` (certified lower
        bound), ``P`` (the certificate of ``rho``, scaled to λ_min(P) = 1), ``steps``,
        ``uncertified_steps`` (steps with rho_c > mid), ``failed_steps`` (no 'optimal' at
        any tolerance), ``solve_s`` and ``tols_used``.
    """
    N = Acl_bar.shape[0] // n
    A0 = Acl_bar[:n, :n]
    S = sla.solve_discrete_lyapunov(A0.T, np.eye(n))   # A0ᵀ S A0 - S + I = 0
    Sh, Sih = _psd_power(S, 0.5), _psd_power(S, -0.5)
    eye = np.eye(N)
    As = np.kron(eye, Sh) @ Acl_bar @ np.kron(eye, Sih)
    spec = float(max(abs(np.linalg.eigvals(Acl_bar))))

    Ps = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    r2 = cp.Parameter(nonneg=True)
    Pb = cp.kron(eye, Ps)
    blk = cp.bmat([[r2 * Pb, As.T @ Pb], [Pb @ As, Pb]])
    prob = cp.Problem(cp.Maximize(t), [0.5 * (blk + blk.T) >> t * np.eye(2 * N * n),
                                      Ps >> t * np.eye(n), cp.trace(Ps) == n])

    def certificate(rho: float) -> tuple[np.ndarray | None, float | None]:
        """P from the first 'optimal' solve down the ladder (None if none), and its tol."""
        r2.value = rho ** 2
        for tol_s in TOL_LADDER:
            try:
                prob.solve(solver=solver, **solver_options(solver, tol_s, tuned=False))
            except cp.error.SolverError:
                continue
            if prob.status == 'optimal':
                return Sh @ np.asarray(Ps.value) @ Sh, tol_s
        return None, None

    t0 = time.perf_counter()
    lo, hi, P_hi = spec, _rho_certificate(Acl_bar, S, N), S
    tols_used: set[float] = set()
    steps = uncertified = failed = 0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        P, tol_s = certificate(mid)
        steps += 1
        rc = np.inf
        if P is None:
            failed += 1
        else:
            tols_used.add(tol_s)
            P = 0.5 * (P + P.T)
            if np.linalg.eigvalsh(P).min() > 0:
                rc = _rho_certificate(Acl_bar, P, N)
        if rc < hi:
            hi, P_hi = rc, P
        if rc > mid:
            uncertified += 1
            lo = mid
    elapsed = time.perf_counter() - t0
    P_hi = P_hi / np.linalg.eigvalsh(P_hi).min()       # P ⪰ I, as in the statement
    return {'rho': hi, 'rho_lo': lo, 'spectral_radius': spec,
            'rho_recomputed': _rho_certificate(Acl_bar, P_hi, N), 'P': P_hi, 'steps': steps,
            'uncertified_steps': uncertified, 'failed_steps': failed, 'solve_s': elapsed,
            'tols_used': sorted(tols_used)}


# --------------------------------------------------------------------------- generator

SOLVERS = ('CVXOPT', 'CLARABEL')   # the first gives the reference, the second the check


def _both(Abar: np.ndarray, Bbar: np.ndarray, Q: np.ndarray, R: np.ndarray, terms: int,
          P0: np.ndarray) -> dict:
    """Solve with both solvers, require 'optimal' of each, and bracket tr Y* from each."""
    runs = {s: dense_discrete_theorem3(Abar, Bbar, Q, R, terms, P0=P0, solver=s)
            for s in SOLVERS}
    for s, r in runs.items():
        if r['status'] != 'optimal':
            raise RuntimeError(f'{s}: status {r["status"]} (terms = {terms}): {r["attempts"]}')
    certs, cert_s = {}, {}
    for s, r in runs.items():
        t0 = time.perf_counter()
        certs[s] = certify_theorem3(Abar, Bbar, Q, R, terms, P0, r['Y_z'], r['W_z'], r['Z'])
        cert_s[s] = time.perf_counter() - t0
    lower = max(c['lower'] for c in certs.values())
    upper = min(c['upper'] for c in certs.values())
    a, b = (runs[s] for s in SOLVERS)
    return {
        'trace_y': a['trace_y'],
        'K': a['K'].tolist(),
        'Y': a['Y'].tolist(),
        'status': {s: r['status'] for s, r in runs.items()},
        'accepted_tol': {s: r['tol'] for s, r in runs.items()},
        'attempts': {s: [[t, st] for t, st in r['attempts']] for s, r in runs.items()},
        'trace_y_by_solver': {s: r['trace_y'] for s, r in runs.items()},
        'trace_y_rel_diff': abs(a['trace_y'] - b['trace_y']) / abs(a['trace_y']),
        'K_by_solver': {s: r['K'].tolist() for s, r in runs.items()},
        'K_max_rel_diff': float(abs(a['K'] - b['K']).max() / abs(a['K']).max()),
        'lmi_min_eig_z': {s: r['min_eig_z'] for s, r in runs.items()},
        'certified': {'lower': lower, 'upper': upper, 'rel_width': (upper - lower) / upper,
                      'by_solver': certs},
        'solve_s': {s: r['solve_s'] for s, r in runs.items()},
        'ladder_s': {s: r['total_s'] for s, r in runs.items()},
        'certify_s': cert_s,
    }


def _nominal_check(Ad: np.ndarray, Bd: np.ndarray, Q: np.ndarray, R: np.ndarray,
                   P0: np.ndarray) -> dict:
    """One mode (terms = 1) on the nominal model must give Y = P0⁻¹ and the LQR gain."""
    r = dense_discrete_theorem3(Ad, Bd, Q, R, 1, P0=P0, solver=SOLVERS[0])
    K_lqr = -np.linalg.solve(R + Bd.T @ P0 @ Bd, Bd.T @ P0 @ Ad)
    tr = float(np.trace(np.linalg.inv(P0)))
    return {'status': r['status'], 'accepted_tol': r['tol'], 'trace_y': r['trace_y'],
            'trace_inv_P0': tr, 'trace_rel_diff': abs(r['trace_y'] - tr) / tr,
            'K_max_rel_diff_vs_dlqr': float(abs(r['K'] - K_lqr).max() / abs(K_lqr).max())}


def _grid_radius(model: Callable[[float], tuple[np.ndarray, np.ndarray]], K: list,
                 points: int = 201) -> float:
    """Max over a uniform grid of d in [-1, 1] of the spectral radius of A_d(d) + B_d(d) K."""
    Kv = np.array(K)
    radii = []
    for d in np.linspace(-1.0, 1.0, points):
        Ad, Bd = model(float(d))
        radii.append(max(abs(np.linalg.eigvals(Ad + Bd @ Kv))))
    return float(max(radii))


_LMI_HOW = (
    'max tr Y s.t. [[Ybar, (Abar Ybar + Bbar Wbar)^T, Ybar Qbar^1/2, Wbar^T Rbar^1/2], '
    '[Abar Ybar + Bbar Wbar, Ybar, 0, 0], [Qbar^1/2 Ybar, 0, I, 0], [Rbar^1/2 Wbar, 0, 0, '
    'I]] >= 0, Ybar = I kron Y, Wbar = I kron W, K = W Y^-1 (u = K x), written densely in '
    'cvxpy {cvx}; posed in z = L^-1 x, v = R^1/2 u with L = P0^-1/2 (symmetric, by eigh), '
    'P0 = {p0}; objective tr(L Y_z L^T)/tr(P0^-1); mapped back Y = L Y_z L^T, W = R^-1/2 W_z '
    'L^T. Solved by CVXOPT {cvo} (default kktsolver; trace_y, K and Y are its) and by '
    'CLARABEL {cla} (the check; chordal decomposition, dynamic and proportional static '
    'regularisation off, see solver_options), each walking the tolerance ladder {ladder} '
    '(gap and feasibility tolerances alike) until status optimal; accepted_tol says where. '
    'K is far less well determined than tr Y (the optimum is flat in some directions of '
    'W): compare K_max_rel_diff. '
    'certified: [lower, upper] contains tr Y* independently of any status: lower = tr Y of a '
    'point verified feasible by eigvalsh (the solver point pulled towards an interior point, '
    'max t s.t. LMI >= t I by CVXOPT, until feasible), upper = weak duality with the solver '
    'multiplier, its PSD and equality defects charged against the bounds Y <= P_mean^-1 '
    '(mean-mode Riccati inequality) and W_z^T W_z <= Y_z. '
)


def _how(p0: str, quad: str) -> str:
    import clarabel
    import cvxopt

    return _LMI_HOW.format(cvx=cp.__version__, cla=clarabel.__version__,
                           cvo=cvxopt.__version__, p0=p0, ladder=list(TOL_LADDER)) + quad


def generate() -> dict:
    """Compute every reference value; return the JSON document."""
    import clarabel
    import cvxopt

    doc: dict = {
        'description': 'Reference values of the discrete-time PC Theorem 3 (max tr Y of the '
                       'dense Galerkin Schur-form LMI) and Theorem 1 (rho by bisection), '
                       'computed without pc_robust_ros.',
        'generator': 'python test/discrete_reference.py (all functions in that file)',
        'conventions': 'Orthonormal Legendre basis Phi_k = sqrt(2k+1) P_k(d), d ~ U(-1, 1), '
                       'k = 0..order, terms = order + 1; Galerkin matrices E[Phi Phi^T kron '
                       'M(d)], basis index outer; u = K x; discrete cost sum_k x_k^T Q x_k + '
                       'u_k^T R u_k (Q, R not scaled by T); matrices as row-major lists.',
        'environment': {'python': platform.python_version(), 'numpy': np.__version__,
                        'scipy': scipy.__version__, 'cvxpy': cp.__version__,
                        'clarabel': clarabel.__version__, 'cvxopt': cvxopt.__version__},
        'tolerance_ladder': list(TOL_LADDER),
        'solver_options': {
            'theorem3': {s: solver_options(s, 0.0) for s in SOLVERS},
            'theorem1': {s: solver_options(s, 0.0, tuned=False) for s in SOLVERS},
            'note': 'tolerance entries (0.0 here) take each value of tolerance_ladder in '
                    'turn until the status is optimal'},
    }

    # ---- F-16, ZOH at T = 0.1 s
    A0, A1, B, Q, R = f16_matrices()
    T = 0.1
    Ad0, Bd0 = zoh(A0, B, T)
    P0 = sla.solve_discrete_are(Ad0, Bd0, Q, R)
    f16: dict = {
        'source': 'config/f16.yaml, hard-coded in f16_matrices(): A(d) = A0 + d A1 with '
                  'A1 = 0.4 x the entries written c*(1 + 0.4*d), B constant, d ~ U(-1, 1)',
        'matrices': {'A0': A0.tolist(), 'A1': A1.tolist(), 'B': B.tolist(),
                     'Q': Q.tolist(), 'R': R.tolist()},
        'T': T,
        'discretisation': 'zero-order hold of the continuous model at every quadrature node: '
                          'expm([[A(d), B], [0, 0]] T) = [[A_d(d), B_d(d)], [0, I]] '
                          '(scipy.linalg.expm); both A_d and B_d depend on d',
        'P0_eigenvalues': np.linalg.eigvalsh(P0).tolist(),
        'nominal_check': _nominal_check(Ad0, Bd0, Q, R, P0),
        'cases': [],
        'closed_loop_note': 'closed_loop_max_spectral_radius_d_grid: max over 201 evenly '
                            'spaced d in [-1, 1] of the spectral radius of A_d(d) + B_d(d) K',
    }
    for order in (1, 2, 3):
        t0 = time.perf_counter()
        nodes = order + 30
        Abar, Bbar = zoh_galerkin(A0, A1, B, T, order, nodes)
        # The Galerkin matrices at order + 30, order + 60 and order + 4 nodes: the
        # differences sit at roundoff (entries up to ~6), i.e. the rule has converged.
        A60, B60 = zoh_galerkin(A0, A1, B, T, order, order + 60)
        A4, B4 = zoh_galerkin(A0, A1, B, T, order, order + 4)
        size = max(abs(A60).max(), abs(B60).max())
        qd = float(max(abs(Abar - A60).max(), abs(Bbar - B60).max()))
        qd4 = float(max(abs(A4 - A60).max(), abs(B4 - B60).max()))
        if qd > 1e-13 * size:
            raise RuntimeError(f'Galerkin matrices not converged at order {order}: {qd}')
        case = {'order': order, 'terms': order + 1, 'nodes': nodes,
                'quadrature_check': {
                    'max_abs_diff_Abar_Bbar': {f'{nodes} vs {order + 60} nodes': qd,
                                               f'{order + 4} vs {order + 60} nodes': qd4},
                    'max_abs_entry': float(size),
                    'note': 'differences are roundoff (relative ~1e-14, the same from order '
                            '+ 4 nodes on), not quadrature error; the 1e-14 absolute target '
                            'is at roundoff level for entries of this size'}}
        case.update(_both(Abar, Bbar, Q, R, order + 1, P0))
        case['closed_loop_max_spectral_radius_d_grid'] = _grid_radius(
            lambda d: zoh(A0 + d * A1, B, T), case['K'])
        case['how'] = _how('scipy solve_discrete_are(A_d(0), B_d(0), Q, R)',
                           f'Galerkin Abar, Bbar of the ZOH model by {nodes}-node '
                           f'Gauss-Legendre (numpy leggauss, weights/2); {order + 60} nodes '
                           f'differ by {qd:.1e} at most (roundoff).')
        case['case_s'] = time.perf_counter() - t0
        f16['cases'].append(case)
    doc['f16_T0.1'] = f16

    # ---- random 3-state discrete model
    mats = random3_matrices(14)
    A0r, A1r, B0r, Qr, Rr = (mats[k] for k in ('A0', 'A1', 'B0', 'Q', 'R'))
    P0r = sla.solve_discrete_are(A0r, B0r, Qr, Rr)
    rnd: dict = {
        'recipe': 'rng = numpy.random.default_rng(14); A0 = 0.5*rng.standard_normal((3, 3)); '
                  'A0 *= 1.1/max(abs(eigvals(A0))) (spectral radius 1.1, open-loop '
                  'unstable); A1 = 0.1*rng.standard_normal((3, 3)); '
                  'B0 = rng.standard_normal((3, 1)); Q = I_3; R = [[1]]; model A_d(d) = '
                  'A0 + d A1, B_d = B0, d ~ U(-1, 1), discrete time (no ZOH)',
        'matrices': {k: v.tolist() for k, v in mats.items()},
        'open_loop_spectral_radius': {
            f'd={d:+d}': float(max(abs(np.linalg.eigvals(A0r + d * A1r)))) for d in (-1, 0, 1)},
        'nominal_check': _nominal_check(A0r, B0r, Qr, Rr, P0r),
        'cases': [],
        'closed_loop_note': 'closed_loop_max_spectral_radius_d_grid: max over 201 evenly '
                            'spaced d in [-1, 1] of the spectral radius of A_d(d) + B_d(d) K',
    }
    for order in (1, 2, 3):
        t0 = time.perf_counter()
        nodes = order + 2   # the integrand is a polynomial of degree 2 order + 1: exact
        Abar = legendre_galerkin(lambda d: A0r + d * A1r, order, nodes)
        Bbar = legendre_galerkin(lambda d: B0r, order, nodes)
        # Exact Galerkin matrix for comparison: I⊗A0 + G⊗A1, G = E[Φ Φᵀ d] the Jacobi
        # matrix of the orthonormal Legendre polynomials, G[k, k+1] = (k+1)/sqrt((2k+1)(2k+3)).
        k = np.arange(order)
        G = np.diag((k + 1) / np.sqrt((2 * k + 1) * (2 * k + 3)), 1)
        exact = np.kron(np.eye(order + 1), A0r) + np.kron(G + G.T, A1r)
        case = {'order': order, 'terms': order + 1, 'nodes': nodes,
                'galerkin_check_max_abs_diff_vs_jacobi_matrix': float(abs(Abar - exact).max())}
        case.update(_both(Abar, Bbar, Qr, Rr, order + 1, P0r))
        case['closed_loop_max_spectral_radius_d_grid'] = _grid_radius(
            lambda d: (A0r + d * A1r, B0r), case['K'])
        case['how'] = _how('scipy solve_discrete_are(A0, B0, Q, R)',
                           f'Galerkin Abar, Bbar by {nodes}-node Gauss-Legendre (numpy '
                           'leggauss, weights/2), exact for this affine model.')
        case['case_s'] = time.perf_counter() - t0
        rnd['cases'].append(case)
    doc['random3'] = rnd

    # ---- Theorem 1 on the F-16 order-2 optimal K
    order = 2
    K = np.array(f16['cases'][1]['K'])
    nodes = order + 30
    Abar, Bbar = zoh_galerkin(A0, A1, B, T, order, nodes)
    Acl = Abar + Bbar @ np.kron(np.eye(order + 1), K)
    th1 = {s: bisection_rho(Acl, 5, tol=1e-9, solver=s) for s in SOLVERS}
    best = min(SOLVERS, key=lambda s: th1[s]['rho'])
    spec = th1[best]['spectral_radius']
    rhos = [r['rho'] for r in th1.values()]
    doc['theorem1_f16_T0.1_order2'] = {
        'K': K.tolist(),
        'order': order, 'terms': order + 1, 'nodes': nodes,
        'rho': th1[best]['rho'],
        'rho_from': best,
        'spectral_radius_lower_bound': spec,
        'certified_bracket': [spec, th1[best]['rho']],
        'rel_width': (th1[best]['rho'] - spec) / spec,
        'P': th1[best]['P'].tolist(),
        'rho_by_solver': {s: r['rho'] for s, r in th1.items()},
        'rho_lo_by_solver': {s: r['rho_lo'] for s, r in th1.items()},
        'rho_rel_diff': abs(rhos[0] - rhos[1]) / min(rhos),
        'closed_loop_max_spectral_radius_d_grid': _grid_radius(
            lambda d: zoh(A0 + d * A1, B, T), K.tolist()),
        'accepted_tols': {s: r['tols_used'] for s, r in th1.items()},
        'steps': {s: r['steps'] for s, r in th1.items()},
        'uncertified_steps': {s: r['uncertified_steps'] for s, r in th1.items()},
        'failed_steps': {s: r['failed_steps'] for s, r in th1.items()},
        'solve_s': {s: r['solve_s'] for s, r in th1.items()},
        'how': 'K is the F-16 T = 0.1 order-2 reference K above. Acl_bar = Abar + Bbar (I kron '
               f'K), Abar, Bbar of the ZOH model by {nodes}-node Gauss-Legendre. rho* = '
               'smallest rho with P >= I, Acl_bar^T (I kron P) Acl_bar <= rho^2 (I kron P). '
               'bisection_rho: bisection to hi - lo < 1e-9 starting from lo = spectral radius '
               'of Acl_bar (a certified lower bound) and hi = the rho certified by P = S (S: '
               'Stein A0^T S A0 - S = -I of the mean block A0 = Acl_bar[:5, :5]); each step '
               'max t s.t. [[mid^2 Pbar_s, A_s^T Pbar_s], [Pbar_s A_s, Pbar_s]] >= t I, P_s '
               '>= t I, tr P_s = 5, in P = S^1/2 P_s S^1/2, A_s = (I kron S^1/2) Acl_bar (I '
               'kron S^-1/2), in cvxpy by CVXOPT and by CLARABEL (its default settings), '
               'each walking the tolerance ladder until status optimal; the returned P is '
               'checked with no solver: rho_c(P) = sqrt(max generalised eigenvalue of '
               '(Acl_bar^T Pbar Acl_bar, Pbar)) (scipy eigh) is an exact upper bound, hi = '
               'min(hi, rho_c) and lo = mid when rho_c > mid. rho = the smaller certified hi '
               'of the two solvers (rho_from), so rho* lies in certified_bracket.',
    }
    return doc


if __name__ == '__main__':
    t_start = time.perf_counter()
    document = generate()
    document['generated_in_s'] = time.perf_counter() - t_start
    JSON_PATH.parent.mkdir(parents=True, exist_ok=True)
    JSON_PATH.write_text(json.dumps(document, indent=1) + '\n', encoding='utf-8')
    print(f'wrote {JSON_PATH} in {document["generated_in_s"]:.1f} s')
