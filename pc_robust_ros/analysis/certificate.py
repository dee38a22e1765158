"""The certificate of a design, checked on the plants of a run.

Seed paper, Section 2: ``E[V] ≤ E[V0] e^(−αt)`` with ``V = xᵀPx`` and
``λ_min(P)‖x‖² ≤ V ≤ λ_max(P)‖x‖²`` give ``E‖x‖² ≤ κ(P) E‖x0‖² e^(−αt)``. The
certificate holds for the Δ of the report's certified region only (the convex hull
of the nodes or samples, see ``docs/numerics.md``); the bound is guaranteed for the
mean over the plants whose closed loop satisfies ``AᵀP + PA + αP ⪯ 0``, which this
module checks plant by plant.

A gain sampled with zero-order hold at period T is checked on its sampled loop
``x_{j+1} = M x_j``: ``MᵀPM ⪯ e^(−αT) P`` (a discrete-time design certifies
``E[V_{j+1}] ≤ ρ² E[V_j]`` with ``ρ² = e^(−αT)``), and the bound is checked at the
samples ``t = jT``, where it is guaranteed (between them the held input may let
``‖x‖`` rise above it).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from pc_robust_ros.core.result import SynthesisResult
from pc_robust_ros.core.result_parts import CertifiedRegion

from .metrics import plant_decay_rates
from .run_data import RunData
from .summary import CertificateCheck

__all__ = ['check_certificate', 'CERTIFICATE_RTOL', 'BOUND_RTOL']

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


#: A plant satisfies the certificate when its decay rate under P is >= α (1 - this).
CERTIFICATE_RTOL = 1e-6


#: Relative slack of the bound check (rounding of the logged states).
BOUND_RTOL = 1e-9


def _in_region(region: CertifiedRegion, deltas: FloatArray) -> BoolArray | None:
    if region.kind == 'support':
        return np.ones(deltas.shape[0], dtype=bool)
    if region.kind == 'nodes':
        return np.zeros(deltas.shape[0], dtype=bool)
    bounds = region.bounds
    if bounds is None:
        return None  # a hull in coefficient space: decided by the decay check instead
    b = np.array(bounds, dtype=float)
    if b.shape != (deltas.shape[1], 2):
        return None
    tol = 1e-12 * np.maximum(np.abs(b).max(axis=1), 1.0)
    return np.all((deltas >= b[:, 0] - tol) & (deltas <= b[:, 1] + tol), axis=1)


def _region_text(region: CertifiedRegion) -> str:
    text = str(region.description or region.kind or 'an unnamed set')
    bounds = region.bounds
    if bounds:
        text += ' ' + ' x '.join(f'[{lo:.4g}, {hi:.4g}]' for lo, hi in bounds)
    return text


def check_certificate(data: RunData, rep: SynthesisResult, t: FloatArray | None,
                      ms: FloatArray | None, warnings: list[str]
                      ) -> tuple[CertificateCheck | None, FloatArray | None, BoolArray | None,
                                 BoolArray | None]:
    """Return the certificate's figures, its bound on E‖x‖², and the plants it covers.

    Seed paper, Section 2: ``E[V] ≤ E[V0] e^(−αt)`` with ``V = xᵀPx`` and
    ``λ_min(P)‖x‖² ≤ V ≤ λ_max(P)‖x‖²`` give ``E‖x‖² ≤ κ(P) E‖x0‖² e^(−αt)``.
    ``rep`` is the result of the report logged with the run, with P and α.
    """
    model, K, D, X0, X = data.model, data.K, data.deltas, data.x0, data.x
    T = data.sample_time
    alpha = float(rep.alpha)  # type: ignore[arg-type]
    region = rep.certified_region
    mass = rep.certified_mass
    cert: dict[str, Any] = {'alpha': alpha, 'certified_region': region or None,
                            'certified_mass': None if mass is None else float(mass)}
    P = np.asarray(rep.P, dtype=float)
    square = P.ndim == 2 and P.shape[0] == P.shape[1] and np.all(np.isfinite(P))
    w = np.linalg.eigvalsh(0.5 * (P + P.T)) if square else np.array([-1.0])
    if w[0] <= 0 or (model is not None and P.shape != (model.n, model.n)):
        warnings.append('the report\'s P is not a positive definite n x n matrix: no bound')
        return None, None, None, None
    kappa = float(w[-1] / w[0])
    cert['kappa'] = kappa
    cert['p_eig_min'], cert['p_eig_max'] = float(w[0]), float(w[-1])
    cert['sample_time'] = T
    if T > 0 and not data.design_sample_time:
        warnings.append(f'the certificate is of a continuous-time design; it is checked on '
                        f'the loop sampled at T = {T:g} s')
    bound = in_region = covered = None
    # Where the bound is checked: every logged time, or the samples of a sampled gain.
    at = _sample_instants(t, data.dt, T) if t is not None else None
    with np.errstate(divide='ignore', invalid='ignore'):
        if X is not None and X0 is not None and ms is not None and t is not None:
            bound = kappa * ms[0] * np.exp(-alpha * t)
            ratio = float(np.nanmax(ms[at] / bound[at])) if ms[0] > 0 else 0.0
            cert['bound_max_ratio_all'] = ratio
            cert['bound_holds_all'] = bool(ratio <= 1 + BOUND_RTOL)
        if D is not None:
            in_region = _in_region(region, D)
        if model is not None and K is not None and D is not None:
            rates = plant_decay_rates(model, K, D, P, sample_time=T)
            covered = rates >= alpha * (1 - CERTIFICATE_RTOL)
            cert['plant_decay_rate_min'] = float(rates.min())
            cert['covered_fraction'] = float(covered.mean())
            if in_region is None:
                in_region = covered
                cert['in_region_from'] = 'the decay inequality (the region has no bounds)'
            elif (in_region & ~covered).any():
                warnings.append(f'{int((in_region & ~covered).sum())} plants inside the '
                                'certified region violate the decay inequality of P')
        cert['in_region_fraction'] = (float(in_region.mean()) if in_region is not None
                                      else None)
        if covered is not None and covered.any() and X is not None and X0 is not None:
            ms_c = np.einsum('tsi,tsi->t', X[:, covered], X[:, covered]) / covered.sum()
            b_c = kappa * ms_c[0] * np.exp(-alpha * t)
            r_c = float(np.nanmax(ms_c[at] / b_c[at])) if ms_c[0] > 0 else 0.0
            cert['bound_max_ratio_covered'] = r_c
            cert['bound_holds_covered'] = bool(r_c <= 1 + BOUND_RTOL)
            if not cert['bound_holds_covered']:
                warnings.append(f'the certified bound fails on the plants it covers (max '
                                f'E‖x‖²/bound = {r_c:.3g}): the certificate is wrong')
    statement = _certificate_statement(CertificateCheck.from_dict(cert), region, data.samples)
    return CertificateCheck.from_dict({**cert, 'statement': statement}), bound, in_region, covered


def _sample_instants(t: FloatArray, dt: float | None, T: float) -> Any:
    """Return the rows of ``t`` where the bound is checked: all, or the samples ``jT``."""
    if not T or not dt:
        return slice(None)
    steps = np.rint(np.asarray(t) / dt).astype(np.int64)
    return steps % max(1, round(T / dt)) == 0


def _certificate_statement(cert: CertificateCheck, region: CertifiedRegion,
                           S: int | None) -> str:
    head = f'The certificate (P, α = {cert.alpha:.4g}, κ(P) = {cert.kappa:.3g}) '
    if region.kind == 'sample':
        # No set of Δ is named: the certificate was measured on a seeded sample of plants.
        parts = [head + f'holds on a seeded sample of plants ({region.description})']
        if cert.certified_mass is not None:
            parts[0] += f': on a fraction {cert.certified_mass:.4g} of them'
    else:
        parts = [head + f'covers the Δ in {_region_text(region)}']
        if cert.certified_mass is not None:
            parts[0] += f', of probability {cert.certified_mass:.4g}'
    if cert.in_region_fraction is not None:
        parts.append(f'{100 * cert.in_region_fraction:.1f}% of the {S} plants of this run '
                     f'lie in it')
    T = cert.sample_time or 0.0
    if cert.covered_fraction is not None:
        rule = (f'MᵀPM ⪯ e^(−αT)P with M the loop sampled at T = {T:g} s' if T
                else 'AᵀP + PA + αP ⪯ 0')
        parts.append(f'{100 * cert.covered_fraction:.1f}% satisfy {rule}')
    at = ' at the samples' if T else ''
    if cert.bound_holds_covered is not None:
        parts.append(f'the bound holds for the mean over those plants{at}' if
                     cert.bound_holds_covered else f'the bound FAILS on those plants{at}')
    if cert.bound_holds_all is not None:
        parts.append(('over all plants it holds' if cert.bound_holds_all else
                      'over all plants it does not hold') + at +
                     f' (max E‖x‖²/bound = {cert.bound_max_ratio_all:.3g})')
    return '; '.join(parts) + '.'
