"""What a run's trajectories show: quantiles, decay rates, costs, diverged plants.

For a run whose gain was sampled with zero-order hold at period T, the plant-wise
figures are those of the sampled loop ``x_{j+1} = M_s x_j``, ``M_s = Φ_T + Γ_T K``
(:func:`~pc_robust_ros.core.discretize.discretize_zoh`): its stability exponent
``ln ρ(M_s) / T``, its decay rate under a certificate P, and its infinite-horizon
cost of the continuous integral with the input held.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pc_robust_ros.core.discretize import discretize_zoh, sampled_loop_exponents
from pc_robust_ros.core.errors import ArgumentError
from pc_robust_ros.core.expm import expm_batched
from pc_robust_ros.core.model import UncertainModel
from pc_robust_ros.core.verify import lyapunov_solutions

__all__ = ['quantile', 'stats', 'fit_decay_rate', 'plant_decay_rates', 'lyapunov_costs',
           'loop_exponents', 'sampled_loop', 'sampled_lyapunov_costs', 'diverged_plants',
           'DEFAULT_TAIL']

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


#: Fraction of the horizon (its end) on which the decay rate of E‖x‖² is fitted.
DEFAULT_TAIL = 0.5


_QUANTILES = (0.5, 0.95, 0.99)


def quantile(values: Any, q: float) -> float:
    """Return the ``q``-quantile with linear interpolation (numpy's default), inf-safe.

    Infinite values (diverged plants) sort last; a quantile that interpolates
    towards one is infinite, where numpy would return NaN.
    """
    v = np.sort(np.asarray(values, dtype=float).ravel())
    if not v.size:
        return math.nan
    h = (v.size - 1) * q
    lo = int(math.floor(h))
    hi = min(lo + 1, v.size - 1)
    frac = h - lo
    if frac == 0.0 or v[lo] == v[hi]:
        return float(v[lo])
    if not math.isfinite(v[hi]):
        return math.inf
    return float(v[lo] + frac * (v[hi] - v[lo]))


def stats(values: FloatArray) -> dict[str, Any]:
    """Return mean, std, quantiles and the worst value of per-plant values (inf-safe)."""
    finite = np.isfinite(values)
    out: dict[str, Any] = {
        'mean': float(values.mean()) if finite.all() else math.inf,
        'std': float(values.std(ddof=1)) if finite.all() and values.size > 1 else None,
        'mean_finite': float(values[finite].mean()) if finite.any() else None,
    }
    for q in _QUANTILES:
        out[f'p{round(100 * q)}'] = quantile(values, q)
    i = int(np.argmax(np.where(finite, values, np.inf)))
    out['worst'] = float(values[i])
    out['worst_plant'] = i
    out['infinite_count'] = int((~finite).sum())
    return out


def fit_decay_rate(t: Any, mean_square: Any, tail: float = DEFAULT_TAIL) -> dict[str, Any]:
    """Fit ``log E‖x‖² ≈ c − r t`` by least squares over the last ``tail`` of the horizon.

    Parameters
    ----------
    t, mean_square
        Times ``(T,)`` and ``E‖x‖²`` at them.
    tail
        Fraction of the horizon ``[t_0, t_end]`` fitted: ``t >= t_end − tail (t_end − t_0)``.

    Returns
    -------
    dict
        ``rate`` (r, 1/s; > 0 is decay), ``intercept`` (c), ``t_start``, ``t_end``,
        ``points`` and ``rms_residual`` (in log units); ``rate`` is None when fewer than
        three positive values fall in the window.
    """
    if not 0 < tail <= 1:
        raise ArgumentError(f'tail must be in (0, 1], got {tail!r}')
    tt = np.asarray(t, dtype=float)
    ms = np.asarray(mean_square, dtype=float)
    out: dict[str, Any] = {'rate': None, 'intercept': None, 't_start': None, 't_end': None,
                           'points': 0, 'rms_residual': None, 'tail': tail}
    if tt.size < 2:
        return out
    t_start = tt[-1] - tail * (tt[-1] - tt[0])
    sel = (tt >= t_start - 1e-12 * max(abs(tt[-1]), 1.0)) & np.isfinite(ms) & (ms > 0)
    out.update({'t_start': float(t_start), 't_end': float(tt[-1]), 'points': int(sel.sum())})
    if sel.sum() < 3:
        return out
    A = np.column_stack([np.ones(int(sel.sum())), tt[sel]])
    coef, *_ = np.linalg.lstsq(A, np.log(ms[sel]), rcond=None)
    resid = np.log(ms[sel]) - A @ coef
    out.update({'rate': float(-coef[1]), 'intercept': float(coef[0]),
                'rms_residual': float(np.sqrt(np.mean(resid ** 2)))})
    return out


def loop_exponents(model: UncertainModel, K: Any, deltas: Any, sample_time: float = 0.0
                   ) -> FloatArray:
    """Return each plant's stability exponent (< 0: stable), ``(S,)``.

    ``max Re λ(A(Δ_s) + B(Δ_s)K)`` for a continuous controller; for one sampled at
    ``sample_time`` T > 0, ``ln ρ(Φ_T + Γ_T K) / T``, the rate at which the sampled
    loop's state grows or decays at the samples.
    """
    if sample_time > 0:
        return sampled_loop_exponents(model, K, deltas, sample_time)
    return np.linalg.eigvals(model.closed_loop(K, deltas)).real.max(axis=1)


def sampled_loop(model: UncertainModel, K: Any, deltas: Any, sample_time: float
                 ) -> FloatArray:
    """Return each plant's sampled loop ``M_s = Φ_T + Γ_T K``, ``(S, n, n)``.

    For a discrete-time model of period T, ``A_d + B_d K``.
    """
    Kc = np.asarray(K, dtype=float)
    if model.discrete and not model.hold:
        A, B = model.matrices(np.asarray(deltas, dtype=float))
    else:
        A, B = discretize_zoh(model, deltas, sample_time)
    return A + B @ Kc


def plant_decay_rates(model: UncertainModel, K: Any, deltas: Any, P: Any,
                      sample_time: float = 0.0) -> FloatArray:
    """Return, per plant, the largest α with ``AᵀP + PA + αP ⪯ 0`` (``A = A(Δ_s) + B(Δ_s)K``).

    ``V = xᵀPx`` decays at least at this rate along plant ``s``; the certificate of a
    design covers the plants where it is at least the certified α. For a gain sampled
    at ``sample_time`` T > 0, the largest α with ``MᵀPM ⪯ e^(−αT) P`` for the sampled
    loop ``M`` (:func:`sampled_loop`): V decays at least at this rate from sample to
    sample.
    """
    Pm = np.asarray(P, dtype=float)
    w, V = np.linalg.eigh(0.5 * (Pm + Pm.T))
    Ph = (V / np.sqrt(w)) @ V.T
    if sample_time > 0:
        M = sampled_loop(model, K, deltas, sample_time)
        L = Ph @ (M.transpose(0, 2, 1) @ Pm @ M) @ Ph
        top = np.linalg.eigvalsh(0.5 * (L + L.transpose(0, 2, 1))).max(axis=1)
        with np.errstate(divide='ignore'):
            return -np.log(np.maximum(top, 0.0)) / sample_time
    Acl = model.closed_loop(K, deltas)
    L = Acl.transpose(0, 2, 1) @ Pm + Pm @ Acl
    M = Ph @ L @ Ph
    return -np.linalg.eigvalsh(0.5 * (M + M.transpose(0, 2, 1))).max(axis=1)


def lyapunov_costs(model: UncertainModel, K: Any, deltas: Any, x0: Any) -> FloatArray:
    """Return each plant's infinite-horizon cost ``x0ᵀ P_Δ x0`` (inf when unstable).

    ``P_Δ`` solves ``AᵀP + PA + Q + KᵀRK = 0`` for ``A = A(Δ_s) + B(Δ_s) K``: the
    limit of the horizon cost ``∫₀ᵀ xᵀQx + uᵀRu dt`` as ``T → ∞``.
    """
    Kc = np.asarray(K, dtype=float)
    P, stable = lyapunov_solutions(model.closed_loop(Kc, deltas), model.Q + Kc.T @ model.R @ Kc)
    X0 = np.asarray(x0, dtype=float)
    out = np.full(X0.shape[0], math.inf)
    out[stable] = np.einsum('si,sij,sj->s', X0[stable], P[stable], X0[stable])
    return out


#: Doublings of the discrete Lyapunov sum before a loop counts as not converging
#: (2^64 samples: any loop with ρ < 1 − 1e-17 has converged long before).
_DOUBLINGS = 64


def sampled_lyapunov_costs(model: UncertainModel, K: Any, deltas: Any, x0: Any,
                           sample_time: float) -> FloatArray:
    """Return each plant's infinite-horizon cost under the sampled gain (inf: unstable).

    The cost is the continuous integral ``∫₀^∞ xᵀQx + uᵀRu dt`` with ``u = K x(jT)``
    held over each period. Over one period, ``z = [x; u]`` follows ``z' = F z`` with
    ``F = [[A, B], [0, 0]]``, so the period's cost is ``z_jᵀ G z_j`` with
    ``G = ∫₀ᵀ e^(Fᵀτ) diag(Q, R) e^(Fτ) dτ``, read off
    ``expm([[−Fᵀ, diag(Q, R)], [0, F]] T)`` (Van Loan 1978, Theorem 1). With
    ``Q_T = [I; K]ᵀ G [I; K]`` the cost is ``x0ᵀ P x0``, ``P = MᵀPM + Q_T``, summed by
    doubling (Smith's method).

    Raises
    ------
    ArgumentError
        For a discrete-time model (it has no integral between its samples).
    """
    plant = model.continuous_model() if model.hold else model
    if plant.discrete:
        raise ArgumentError('a discrete-time model has no continuous cost between its samples')
    D = np.asarray(deltas, dtype=float).reshape(-1, model.d)
    X0 = np.asarray(x0, dtype=float)
    # In chunks of plants: the Van Loan exponential's temporaries are (S, 2(n+m), 2(n+m)).
    return np.concatenate([_sampled_costs(plant, K, D[lo:lo + _CHUNK], X0[lo:lo + _CHUNK],
                                          float(sample_time))
                           for lo in range(0, D.shape[0], _CHUNK)])


#: Plants per chunk of :func:`sampled_lyapunov_costs`.
_CHUNK = 1 << 12


def _sampled_costs(plant: UncertainModel, K: Any, D: FloatArray, X0: FloatArray, T: float
                   ) -> FloatArray:
    Kc = np.asarray(K, dtype=float)
    A, B = plant.matrices(D)
    S, n, m = B.shape
    q = n + m
    F = np.zeros((S, q, q))
    F[:, :n, :n], F[:, :n, n:] = A, B
    C = np.zeros((S, 2 * q, 2 * q))
    C[:, :q, :q] = -F.transpose(0, 2, 1)
    C[:, :n, q:q + n] = plant.Q
    C[:, n:q, q + n:] = plant.R
    C[:, q:, q:] = F
    with np.errstate(over='ignore', invalid='ignore'):
        # The blocks are e^(−FᵀT) G (top right) and e^(FT) (bottom right).
        E = expm_batched(C * T)
        G = E[:, q:, q:].transpose(0, 2, 1) @ E[:, :q, q:]
        IK = np.vstack([np.eye(n), Kc])
        QT = IK.T @ G @ IK
        QT = 0.5 * (QT + QT.transpose(0, 2, 1))
        M = E[:, q:q + n, q:q + n] + E[:, q:q + n, q + n:] @ Kc  # e^(FT) = [[Φ_T, Γ_T], ...]
    out = np.full(S, math.inf)
    with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
        rho = np.full(S, np.inf)
        finite = np.all(np.isfinite(M), axis=(1, 2)) & np.all(np.isfinite(QT), axis=(1, 2))
        if finite.any():
            rho[finite] = np.abs(np.linalg.eigvals(M[finite])).max(axis=1)
    stable = rho < 1
    if not stable.any():
        return out
    P, Mk = QT[stable], M[stable]
    for _ in range(_DOUBLINGS):
        # P_{2k} = P_k + (M^k)ᵀ P_k M^k: the first 2^(i+1) terms of Σ (Mᵀ)^j Q_T M^j.
        P = P + Mk.transpose(0, 2, 1) @ P @ Mk
        Mk = Mk @ Mk
        if np.abs(Mk).max() < 1e-18:
            break
    out[stable] = np.einsum('si,sij,sj->s', X0[stable], P, X0[stable])
    return out


def diverged_plants(X: FloatArray, x0: FloatArray | None, factor: float
                    ) -> tuple[BoolArray, NDArray[np.int64]]:
    """Return which plants diverged and at which step (-1: never), from the logged states.

    The simulator keeps the first state past ``factor * max(‖x0‖, 1e-12)`` (or, when
    that state is not finite, the last one) and freezes it from then on. A state past
    the threshold marks the step; so does a repeated non-zero state (the non-finite
    case, and the case where the run used another threshold than ``factor``, which
    the run does not record: the step may then be one late).
    """
    sq = np.einsum('tsi,tsi->ts', X, X)
    if x0 is not None:
        past = ~(sq <= (factor * np.maximum(np.linalg.norm(x0, axis=1), 1e-12)) ** 2)
    else:
        past = ~np.isfinite(sq)
    frozen = np.zeros_like(past)
    frozen[1:] = np.all(X[1:] == X[:-1], axis=2) & (sq[1:] > 0)
    flag = past | frozen
    hit = flag.any(axis=0)
    # Row 0 is t = 0 when x0 is known, else step 1.
    first = np.where(hit, np.argmax(flag, axis=0) + (0 if x0 is not None else 1), -1)
    return hit, first.astype(np.int64)
