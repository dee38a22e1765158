"""The lower-bound discrete PC design (Tadiparthi and Bhattacharya), for comparison.

The discrete-time PC LQR of the paper's author and a co-author ("Robust LQR for
Uncertain Discrete-Time Systems using Polynomial Chaos"; public MATLAB code in
the repository ``isrlab/LqrDiscPC``) works in two steps on the Galerkin system
(Ā, B̄, Q̄ = I ⊗ Q, R̄ = I ⊗ R):

1. maximise tr P̄ over a *full* symmetric P̄ of size (N + 1) n subject to the
   Riccati inequality in LMI form,
   ``[[ĀᵀP̄Ā + Q̄ - P̄, ĀᵀP̄B̄], [B̄ᵀP̄Ā, R̄ + B̄ᵀP̄B̄]] ⪰ 0``: a lower bound on the cost;
2. recover one deterministic gain by fitting I ⊗ K to the Galerkin LQR gain
   Z = (R̄ + B̄ᵀP̄B̄)^-1 B̄ᵀP̄Ā, minimising tr((I ⊗ K + Z)ᵀ (R̄ + B̄ᵀP̄B̄) (I ⊗ K + Z))
   (u = K x, so K ≈ -Z block by block).

Step 1's optimum is the maximal solution of the Riccati inequality, which is the
stabilising solution of the discrete Riccati equation of the Galerkin system
(when that exists); it is computed here by ``scipy.linalg.solve_discrete_are``
(no solver tolerance), and its LMI residual is reported. Step 2 is a weighted
linear least-squares problem, solved in closed form. Nothing in either step
makes K stabilising: the result says whether Theorem 1 certifies it (ρ < 1 for
the Galerkin system) and whether it is stable on the verification grid.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .blocks import w_basis
from .decay import analyze
from .errors import DesignError
from .galerkin import galerkin
from .model import UncertainModel
from .names import Formulation, Method, Status, Truncation
from .pc import generate_expansion
from .result import SynthesisResult
from .verify import verify_gain

__all__ = ['lower_bound_design', 'galerkin_riccati', 'fit_gain']

FloatArray = NDArray[np.float64]


def galerkin_riccati(Abar: FloatArray, Bbar: FloatArray, Qbar: FloatArray, Rbar: FloatArray
                     ) -> tuple[FloatArray, float]:
    """Return the stabilising DARE solution P̄ of the Galerkin system and its LMI residual.

    The residual is the most negative eigenvalue of the Riccati LMI at P̄, relative
    to its norm (0 at the exact maximal solution; the LMI is singular there).
    """
    P = sla.solve_discrete_are(Abar, Bbar, Qbar, Rbar)
    P = 0.5 * (P + P.T)
    top = np.hstack([Abar.T @ P @ Abar + Qbar - P, Abar.T @ P @ Bbar])
    bottom = np.hstack([Bbar.T @ P @ Abar, Rbar + Bbar.T @ P @ Bbar])
    M = np.vstack([top, bottom])
    w = np.linalg.eigvalsh(0.5 * (M + M.T))
    return P, float(w.min() / max(np.abs(w).max(), 1e-300))


def fit_gain(Z: FloatArray, H: FloatArray, terms: int, m: int, n: int) -> FloatArray:
    """Return the K minimising tr((I ⊗ K + Z)ᵀ H (I ⊗ K + Z)) (weighted least squares)."""
    Hh = np.linalg.cholesky(0.5 * (H + H.T)).T  # H = Hhᵀ Hh
    eye = np.eye(terms)
    columns = [(Hh @ np.kron(eye, E)).ravel() for E in w_basis(m, n)]
    k, *_ = np.linalg.lstsq(np.column_stack(columns), -(Hh @ Z).ravel(), rcond=None)
    return k.reshape(m, n)


def lower_bound_design(model: UncertainModel, order: int, truncation: Truncation,
                       verify: bool = True) -> SynthesisResult:
    """Design the lower-bound PC gain of a discrete-time model (module docstring).

    Parameters
    ----------
    model
        A discrete-time model (``model.discrete``).
    order, truncation
        The PC basis.
    verify
        Check the gain over the support and certify it by Theorem 1.

    Returns
    -------
    SynthesisResult
        ``K`` and, when Theorem 1 certifies it, ``P`` (its certificate) and ``alpha``;
        ``trace_y`` is None (the design has no Y). The verification holds
        ``lower_bound_trace_p`` (tr P̄), ``riccati_lmi_residual``,
        ``ems_stabilising`` and ``theorem1_rho``.
    """
    if not model.discrete:
        raise DesignError('method pc_lower_bound is a discrete-time design: give sample_time '
                          '> 0 or a discrete-time model')
    t0 = time.perf_counter()
    gal = galerkin(model, generate_expansion(order, model.densities, truncation))
    N1, n, m = gal.terms, model.n, model.m
    base: dict[str, Any] = dict(
        method=Method.PC_LOWER_BOUND, order=order, samples=None, seed=None,
        formulation=Formulation.DENSE, sample_time=model.sample_time,
        n_variables=N1 * n * (N1 * n + 1) // 2,
        blocks={'count': 1, 'sizes': [N1 * (n + m)], 'shared': {}, 'basis_terms': N1,
                'lmi_size': N1 * (n + m), 'points': None, 'hull_vertices': None,
                'reduced': False, 'reduction': 'not applicable: one Riccati LMI in a full P̄'})
    try:
        Pbar, residual = galerkin_riccati(gal.Abar, gal.Bbar, gal.Qbar, gal.Rbar)
    except (np.linalg.LinAlgError, ValueError) as exc:
        return SynthesisResult.failure(
            Status.FAILED, f'the Galerkin system has no stabilising Riccati solution: {exc}',
            solver='scipy solve_discrete_are', solve_time_s=time.perf_counter() - t0, **base)
    H = gal.Rbar + gal.Bbar.T @ Pbar @ gal.Bbar
    Z = np.linalg.solve(H, gal.Bbar.T @ Pbar @ gal.Abar)
    K = fit_gain(Z, H, N1, m, n)
    solve_time = time.perf_counter() - t0
    verification: dict[str, Any] = {
        'lower_bound_trace_p': float(np.trace(Pbar)),
        'riccati_lmi_residual': residual,
        'gain_fit': 'weighted least squares of I ⊗ K against -Z, weight R̄ + B̄ᵀP̄B̄',
    }
    P = alpha = None
    status = Status.OPTIMAL
    notes = ['the lower-bound design of Tadiparthi and Bhattacharya: P̄ is the stabilising '
             'Riccati solution of the Galerkin system, K a least-squares fit to its gain; '
             'nothing makes K stabilising']
    if verify:
        verification.update(verify_gain(model, K))
        cert = analyze(model, K, 'pc', order=order, truncation=truncation)
        verification['ems_stabilising'] = cert.ok
        verification['theorem1_rho'] = cert.rho
        if cert.ok:
            P, alpha = cert.P, cert.alpha
            notes.append(f'Theorem 1 certifies it: ρ = {cert.rho:.6g} for the Galerkin system')
        else:
            # A gain no certificate backs is not handed out as a design (a node does
            # not publish it); the result keeps it, for comparison.
            status = Status.FAILED
            notes.append(f'Theorem 1 does not certify it: {cert.reason}')
    return SynthesisResult(
        K=K, P=P, Y=None, W=None, trace_y=None,
        p_norm=None if P is None else float(np.linalg.norm(P, 2)), alpha=alpha,
        status=status, reason='; '.join(notes), solver='scipy solve_discrete_are',
        solve_time_s=solve_time, verification=verification, **base)
