"""The largest box that a given gain is certified on, and its probability.

For a gain K from any tool, :func:`certify` finds the box B of largest mass on
which one quadratic certificate P proves

- **stability with a decay rate** alpha: A_cl(Δ)ᵀP + P A_cl(Δ) + alpha P ⪯ 0 for
  every Δ in B (discrete time: A_clᵀ P A_cl ⪯ exp(-alpha T) P), so that xᵀPx
  decays at alpha for every plant of B;
- **the cost bound** x₀ᵀPx₀: A_clᵀP + P A_cl + Q + KᵀRK ⪯ 0 on B (discrete time:
  A_clᵀ P A_cl - P + Q + KᵀRK ⪯ 0), so that the cost of every plant of B from x₀
  is at most x₀ᵀPx₀ (tr P: the expected cost for E[x₀x₀ᵀ] = I), at most
  ``cost_bound``.

Both LMIs are affine in P and, for a fixed K, in the coefficients g(Δ): as for a
coverage design (:mod:`~pc_robust_ros.core.boxes`) they are imposed at the box's
vertices (affine dependence, exact), at a cover of g(B) (polynomial, a proof) or
on a grid, with the covered mass then measured on a seeded sample with a
Clopper-Pearson bound.

For one box the question is one SDP in z = L⁻¹x (L from the mean plant's
Lyapunov matrix of K, :func:`~pc_robust_ros.core.decay.gain_coordinates`):

- decay: max t subject to the LMI + t I ⪯ 0 at every point, P ⪰ 0, tr P_z = n;
  the box is certified when t* >= 0 (> 0 for alpha = 0: strict stability);
- cost: min x₀ᵀPx₀ (or tr P) subject to the LMI at every point; certified when
  the minimum is at most ``cost_bound``.

Either value falls as the box grows. For each mass the box shape with the best
value is searched (:func:`~pc_robust_ros.core.boxes.search_boxes`, gradients
from the duals), and the largest mass whose best box is certified is found by
bisection on the excluded mass, in its logarithm, to 1 % of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .blocks import Layout
from .boxes import (
    BoxEval,
    BoxSearch,
    BoxSolve,
    BoxSolver,
    BoxSpace,
    bounds_list,
    certificate_kind,
    search_boxes,
    used_parameters,
)
from .checks import check_decay_rate, check_level, check_shape
from .coverage import certificate_samples
from .decay import gain_coordinates
from .errors import DesignError
from .model import UncertainModel
from .names import Certificate, Status
from .problem import with_sample_time
from .region import PointSet
from .result import to_jsonable
from .sdp import SDP, BlockGroup, sym_basis, sym_from_coords
from .solvers import check_solver, solve_sdp
from .verify import CERTIFICATE_SEED, CONFIDENCE, sampled_certificate

__all__ = ['certify', 'Certification', 'BoxCertificate', 'CERTIFY_RTOL', 'EXCLUDED_FLOOR']

FloatArray = NDArray[np.float64]

#: The bisection on the excluded mass stops when it knows it to this ratio (1 %).
CERTIFY_RTOL = 0.01
#: Smallest excluded mass tried: a box of mass 1 - 1e-12 counts as the whole support.
EXCLUDED_FLOOR = 1e-12
#: Least decay margin t* (z-coordinates, where the mean plant has P_z = I) that proves
#: strict stability when no decay rate is asked for.
STRICT_MARGIN = 1e-9
#: Default cost bound: this many times the mean plant's cost under K.
COST_FACTOR = 2.0


@dataclass(frozen=True)
class BoxCertificate:
    """The largest box on which one certificate P proves one property of a gain.

    Attributes
    ----------
    lmi
        ``decay`` (stability with the decay rate) or ``cost`` (the cost bound).
    requirement
        What is proved, in words.
    certificate
        How the box is covered (``vertices``, ``hull`` or ``sample``).
    bounds
        ``[[l_i, u_i], ...]``, or None when no box is certified.
    mass
        Its probability (for a sampled certificate: the fraction of the sample on
        which P proves it).
    mass_method
        How the mass was obtained.
    P
        The certificate, or None.
    value
        The decay margin t* or the bound x₀ᵀPx₀ reached on the box.
    mass_lower_bound, confidence
        A sampled certificate's Clopper-Pearson bound; None otherwise.
    solves
        SDPs solved.
    reason
        Why nothing, or only little, is certified.
    """

    lmi: str
    requirement: str
    certificate: str
    bounds: list[list[float]] | None
    mass: float
    mass_method: str
    P: FloatArray | None = field(default=None, compare=False)
    value: float | None = None
    mass_lower_bound: float | None = None
    confidence: float | None = None
    solves: int = 0
    reason: str = ''

    def to_dict(self) -> dict[str, Any]:
        """Return plain JSON values (``from_dict`` reads them back)."""
        return {k: to_jsonable(getattr(self, k)) for k in _BOX_KEYS}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> BoxCertificate:
        """Return the certificate of a :meth:`to_dict`."""
        kw = {k: d[k] for k in _BOX_KEYS}
        kw['P'] = None if d['P'] is None else np.asarray(d['P'], dtype=float)
        return cls(**kw)


_BOX_KEYS = ('lmi', 'requirement', 'certificate', 'bounds', 'mass', 'mass_method', 'P',
             'value', 'mass_lower_bound', 'confidence', 'solves', 'reason')


@dataclass(frozen=True)
class Certification:
    """What :func:`certify` proves about a gain: two boxes and their masses.

    Attributes
    ----------
    K
        The gain (u = K x).
    sample_time
        0, or T for a sampled controller.
    decay_rate
        alpha of :attr:`stability`.
    cost_bound, x0
        The bound of :attr:`cost` on x₀ᵀPx₀ (x0 None: on tr P).
    stability, cost
        The largest certified boxes.
    """

    K: FloatArray
    sample_time: float
    decay_rate: float
    cost_bound: float
    x0: FloatArray | None
    stability: BoxCertificate
    cost: BoxCertificate

    @property
    def status(self) -> Status:
        """Return ``optimal`` when a box of positive mass is certified for stability."""
        return Status.OPTIMAL if self.stability.mass > 0 else Status.INFEASIBLE

    def to_dict(self) -> dict[str, Any]:
        """Return plain JSON values (``from_dict`` reads them back)."""
        return {'K': to_jsonable(self.K), 'sample_time': self.sample_time,
                'decay_rate': self.decay_rate, 'cost_bound': to_jsonable(self.cost_bound),
                'x0': to_jsonable(self.x0), 'status': self.status.value,
                'stability': self.stability.to_dict(), 'cost': self.cost.to_dict()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Certification:
        """Return the certification of a :meth:`to_dict`."""
        return cls(np.asarray(d['K'], dtype=float), d['sample_time'], d['decay_rate'],
                   d['cost_bound'], None if d['x0'] is None else np.asarray(d['x0'], float),
                   BoxCertificate.from_dict(d['stability']),
                   BoxCertificate.from_dict(d['cost']))


@dataclass(frozen=True)
class _Gain:
    """A gain's certificate programs, posed in z = L⁻¹ x."""

    model: UncertainModel
    K: FloatArray
    L: FloatArray
    alpha: float
    weight: FloatArray  # x0ᵀ P x0 = <weight, P_z>
    solver: str

    def program(self, pts: PointSet, lmi: str) -> tuple[SDP, Layout]:
        model, n = self.model, self.model.n
        A, B = model.structure.matrices(pts.g)
        Li = np.linalg.inv(self.L)
        Az = Li @ (A + B @ self.K) @ self.L
        E = sym_basis(n)
        decay = lmi == 'decay'
        V = Layout(p=n * (n + 1) // 2, t=1) if decay else Layout(p=n * (n + 1) // 2)
        J, p = Az.shape[0], V.slices['p']
        QKz = self.L.T @ (model.Q + self.K.T @ model.R @ self.K) @ self.L
        if model.discrete:
            # -[[ρ² P - t I, Aᵀ P], [P A, P]] ⪯ 0 (decay), -[[P - Q_K, Aᵀ P], [P A, P]] ⪯ 0 (cost).
            rho2 = math.exp(-self.alpha * model.sample_time) if decay else 1.0
            PA = np.einsum('vik,jkl->jvil', E, Az)
            F = np.zeros((J, V.n, 2 * n, 2 * n))
            F[:, p, :n, :n] = -rho2 * E
            F[:, p, n:, n:] = -E
            F[:, p, n:, :n] = -PA
            F[:, p, :n, n:] = -PA.transpose(0, 1, 3, 2)
            F0 = np.zeros((J, 2 * n, 2 * n))
            if decay:
                F[:, V.slices['t'], :n, :n] = np.eye(n)
            else:
                F0[:, :n, :n] = QKz
        else:
            AtE = np.einsum('jki,vkl->jvil', Az, E)
            F = np.zeros((J, V.n, n, n))
            F[:, p] = AtE + AtE.transpose(0, 1, 3, 2) + (self.alpha * E if decay else 0.0)
            F0 = np.zeros((J, n, n))
            if decay:
                F[:, V.slices['t']] = np.eye(n)
            else:
                F0[:] = QKz
        groups = (BlockGroup(F0, F, 'points'),
                  BlockGroup(np.zeros((1, n, n)), V.coef('p', -E)[None], 'P >= 0'))
        c = np.zeros(V.n)
        if decay:
            c[V.slices['t']] = -1.0  # max t
            Eq = np.zeros((1, V.n))
            Eq[0, p] = np.einsum('vaa->v', E)
            return SDP(c, groups, Eq, np.array([float(n)])), V
        c[p] = np.einsum('ab,vab->v', self.weight, E)
        return SDP(c, groups), V

    def solver_for(self, lmi: str) -> BoxSolver:
        def solve(pts: PointSet) -> BoxSolve:
            sdp, V = self.program(pts, lmi)
            names = ('clarabel', 'cvxopt') if self.solver == 'auto' else (self.solver,)
            for name in names:
                out = solve_sdp(sdp, name)
                if out.ok:
                    break
            value = -float(out.objective) if out.ok else -math.inf
            P = None
            if out.ok and out.x is not None:
                Pz = sym_from_coords(out.x[V.slices['p']], self.model.n)
                Li = np.linalg.inv(self.L)
                P = Li.T @ Pz @ Li
                P = 0.5 * (P + P.T)
            z = out.z[0] if out.ok and out.z is not None else None
            return BoxSolve(value, out.x, z,
                            lambda q: self.program(q, lmi)[0].groups[0], P)
        return solve


def _largest_box(model: UncertainModel, kind: Certificate, solve: BoxSolver,
                 threshold: float) -> tuple[BoxEval | None, int, str]:
    """Return the best box of the largest certified mass, the solves, and what happened."""
    used = used_parameters(model)
    solves = 0
    start: FloatArray | None = None

    def best_at(excluded: float) -> BoxEval | None:
        nonlocal solves, start
        space = BoxSpace(model, used, excluded, kind)
        search = BoxSearch(space, solve, (1.0 - excluded) * (1.0 - 1e-12))
        search_boxes(search, start)
        solves += len(search.evaluations) + search.finite_differences
        best = search.best()
        if best is not None and best.value >= threshold:
            start = best.x
            return best
        return None

    if not used:
        return best_at(0.0), solves, 'A and B do not depend on Δ'
    if model.bounded:
        whole = best_at(0.0)
        if whole is not None:
            return whole, solves, 'the whole support'
    # A certified excluded mass, by decades upwards from 1e-2 ...
    bad: float | None = None
    e, good = 1e-2, None
    while good is None:
        b = best_at(e)
        if b is not None:
            good = (e, b)
        elif e >= 1.0 - 1e-9:
            return None, solves, 'no box of positive mass is certified'
        else:
            bad, e = e, min(10.0 * e, 1.0 - 1e-9)
    # ... one that is not, by decades downwards ...
    while bad is None:
        e = 0.1 * good[0]
        if e < EXCLUDED_FLOOR:
            return good[1], solves, (f'certified with the excluded mass {good[0]:g}, the '
                                     'least tried')
        b = best_at(e)
        if b is None:
            bad = e
        else:
            good = (e, b)
    # ... and the bisection of its logarithm between them.
    lo, hi = bad, good[0]
    while hi > lo * (1.0 + CERTIFY_RTOL):
        mid = math.sqrt(lo * hi)
        b = best_at(mid)
        if b is not None:
            good, hi = (mid, b), mid
        else:
            lo = mid
    return good[1], solves, f'bisection on the excluded mass to {100 * CERTIFY_RTOL:g} %'


def _box_certificate(model: UncertainModel, K: FloatArray, lmi: str, requirement: str,
                     kind: Certificate, found: tuple[BoxEval | None, int, str],
                     alpha: float, confidence: float) -> BoxCertificate:
    best, solves, how = found
    if best is None:
        return BoxCertificate(lmi, requirement, kind.value, None, 0.0, how, solves=solves,
                              reason=how)
    P = best.solve.payload
    bounds = bounds_list(best.lo, best.hi)
    if kind is not Certificate.SAMPLE:
        return BoxCertificate(lmi, requirement, kind.value, bounds, best.mass,
                              f'exact, the product of the cdf differences; {how}', P,
                              best.value if lmi == 'decay' else -best.value, solves=solves)
    # Enough plants to show the box's own mass, up to 0.999.
    n = certificate_samples(min(max(best.mass, 0.5), 0.999), confidence)
    cert = sampled_certificate(model, P, K, alpha if lmi == 'decay' else 0.0, samples=n,
                               seed=CERTIFICATE_SEED, confidence=confidence,
                               cost=lmi == 'cost')
    holds, lower = cert.holds, cert.lower_bound
    return BoxCertificate(
        lmi, requirement, kind.value, bounds, holds / n,
        f'sample ({n} plants, seed {CERTIFICATE_SEED:#x}); >= {lower:.6g} at {confidence:g} '
        f'confidence (Clopper-Pearson); the LMI imposed on a grid of the box ({how})', P,
        best.value if lmi == 'decay' else -best.value, lower, confidence, solves)


def certify(model: UncertainModel, K: Any, *, decay_rate: float = 0.0,
            cost_bound: float | None = None, x0: Any = None, sample_time: float = 0.0,
            confidence: float = CONFIDENCE, solver: str = 'auto') -> Certification:
    """Return the largest boxes on which a given gain is certified, and their masses.

    Parameters
    ----------
    model
        The uncertain model (independent parameters).
    K
        The gain, m x n (u = K x), from any tool.
    decay_rate
        alpha >= 0 of the stability certificate (0: strict stability).
    cost_bound
        The bound on x₀ᵀPx₀ (on tr P without ``x0``); default: twice the mean
        plant's cost under K.
    x0
        The initial state of the cost bound (n values); None: E[x₀x₀ᵀ] = I, tr P.
    sample_time
        0: the model's own time; T > 0: K as a sampled controller of period T (a
        continuous model held by zero-order hold, whose certificate is sampled).
    confidence
        Of the Clopper-Pearson bound of a sampled certificate.
    solver
        ``auto`` (Clarabel, then cvxopt), ``clarabel``, ``cvxopt`` or ``cvxpy:NAME``.

    Returns
    -------
    Certification
        ``stability`` and ``cost``: each box, its mass, how the mass was obtained,
        and its certificate P.

    Examples
    --------
    >>> from pc_robust_ros.params import load_model
    >>> from pc_robust_ros.core import pc_lqr
    >>> f16 = load_model()
    >>> c = certify(f16, pc_lqr(f16, order=5).K, decay_rate=0.04)
    >>> c.stability.bounds[0][0] < -0.9, c.stability.certificate
    (True, 'vertices')
    """
    model = with_sample_time(model, sample_time)
    K = check_shape(K, model.m, model.n, 'K')
    check_decay_rate(decay_rate)
    conf = check_level(confidence, 'confidence')
    check_solver(solver)
    L = gain_coordinates(model, K)
    Li = np.linalg.inv(L)
    if x0 is None:
        weight, what = Li @ Li.T, 'tr P'
    else:
        x = np.asarray(check_shape(x0, model.n, 1, 'x0'), dtype=float)
        weight, what = Li @ x @ x.T @ Li.T, 'x0^T P x0'
    gain = _Gain(model, K, L, float(decay_rate), weight, solver)
    kind = certificate_kind(model)
    mean = model.mean_point()[None]
    if cost_bound is None:
        # At the mean plant the least bound is its Lyapunov matrix's, P_z = I.
        nominal = gain.solver_for('cost')(PointSet(
            model.structure.coefficients(mean, model.names), mean, 'mean'))
        cost_bound = COST_FACTOR * -nominal.value if nominal.ok else math.inf
    elif isinstance(cost_bound, bool) or not isinstance(cost_bound, (int, float)) or \
            not cost_bound > 0:
        raise DesignError(f'cost_bound must be a number > 0, got {cost_bound!r}')
    margin = STRICT_MARGIN if decay_rate == 0 else 0.0
    rate = (f'exp(-{decay_rate:g} T) a step' if model.discrete else f'{decay_rate:g}')
    stability = _box_certificate(
        model, K, 'decay', f'x^T P x decays at the rate {rate}' if decay_rate else
        'strict stability (x^T P x decreases)', kind,
        _largest_box(model, kind, gain.solver_for('decay'), margin), float(decay_rate), conf)
    if math.isfinite(cost_bound):
        cost = _box_certificate(
            model, K, 'cost', f'cost <= {what} <= {cost_bound:.6g}', kind,
            _largest_box(model, kind, gain.solver_for('cost'), -float(cost_bound)),
            float(decay_rate), conf)
    else:
        cost = BoxCertificate('cost', f'{what} bounded', kind.value, None, 0.0, 'none',
                              reason='the gain does not stabilise the mean plant')
    return Certification(K, model.sample_time, float(decay_rate), float(cost_bound),
                         None if x0 is None else np.asarray(x0, dtype=float).ravel(),
                         stability, cost)
