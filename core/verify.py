"""Checks made after every synthesis: stability over the support and the expected cost.

A PC or MC certificate holds at (the hull of) its nodes or samples, not for
every Δ. These checks look at the gain itself over the whole support: the
largest real part of eig(A(Δ) + B(Δ)K) on a dense grid (d = 1) or a large
seeded sample (d > 1), and the exact expected cost E[tr P_Δ(K)] from the
per-Δ Lyapunov equations, by high-order Gauss quadrature.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.special as sc
from numpy.typing import NDArray

from .budget import Budget, BudgetError
from .model import UncertainModel
from .pc import generate_expansion

__all__ = ['VerificationSet', 'verification_points', 'verification_set', 'max_real_eig',
           'lyapunov_solutions', 'stein_solutions', 'decay_rates', 'stability_measure',
           'expected_cost', 'verify_gain', 'SampledCertificate', 'sampled_certificate',
           'certified_support_box', 'certificate_lmi', 'certifies',
           'clopper_pearson_lower', 'GRID_POINTS', 'SAMPLE_POINTS', 'SAMPLE_SEED',
           'CERTIFICATE_SAMPLES', 'CERTIFICATE_SEED', 'CONFIDENCE', 'cost_lmi_max']

FloatArray = NDArray[np.float64]

GRID_POINTS = 2001
SAMPLE_POINTS = 20_000
SAMPLE_SEED = 0xC0DE
#: Tail probability left out at each unbounded end of a support.
TAIL = 1e-6
#: Plants of the seeded sample on which a certificate without a hull argument is checked.
CERTIFICATE_SAMPLES = 20_000
CERTIFICATE_SEED = 0xCE27
#: Confidence of the Clopper-Pearson lower bound on the certified mass.
CONFIDENCE = 0.99
#: Box vertices join the verification sample up to this many parameters (2^12 vertices).
MAX_CORNER_DIM = 12
#: Expected-cost quadrature nodes at most (fewer nodes per parameter beyond).
COST_NODES = 50_000
#: Matrix entries processed at once by the checks on many plants.
CHUNK_ENTRIES = 1 << 22


def verification_points(model: UncertainModel) -> tuple[FloatArray, str]:
    """Return the points the gain is checked on, and a description of them."""
    if model.d == 1:
        dens = model.parameters[0].density
        if dens.bounded:
            lo, hi = dens.support
            pts = np.linspace(lo, hi, GRID_POINTS)
            return pts[:, None], f'grid of {GRID_POINTS} points on [{lo:g}, {hi:g}]'
        lo, hi = float(dens.ppf(TAIL)), float(dens.ppf(1 - TAIL))
        pts = np.linspace(lo, hi, GRID_POINTS)
        return pts[:, None], (f'grid of {GRID_POINTS} points on [{lo:.4g}, {hi:.4g}] (the '
                              f'{TAIL:g} and {1 - TAIL:g} quantiles; the support is unbounded)')
    rng = np.random.default_rng(SAMPLE_SEED)
    pts = np.column_stack([p.density.sample(rng, SAMPLE_POINTS) for p in model.parameters])
    corners = _box_corners(model)
    if corners is not None:
        pts = np.vstack([corners, pts])
        return pts, f'sample of {SAMPLE_POINTS} (seed {SAMPLE_SEED:#x}) plus the box vertices'
    return pts, f'sample of {SAMPLE_POINTS} (seed {SAMPLE_SEED:#x})'


def _box_corners(model: UncertainModel) -> FloatArray | None:
    if not model.bounded or model.d > MAX_CORNER_DIM:
        return None
    sup = [p.density.support for p in model.parameters]
    return np.array([[sup[k][b] for k, b in enumerate(bits)]
                     for bits in np.ndindex(*(2,) * model.d)], dtype=float)


def max_real_eig(model: UncertainModel, K: FloatArray, points: FloatArray) -> FloatArray:
    """Return max Re eig(A(Δ) + B(Δ)K) at each point."""
    return np.linalg.eigvals(model.closed_loop(K, points)).real.max(axis=1)


def decay_rates(P: FloatArray, Acl: FloatArray, sample_time: float = 0.0) -> FloatArray:
    """Return the decay rate of E[xᵀPx] that P certifies for each closed loop of a batch.

    Continuous time: ``-λ_max(P^-½ (A_clᵀ P + P A_cl) P^-½)``. Discrete time (period
    T): ``-ln(λ_max(P^-½ A_clᵀ P A_cl P^-½)) / T``, so that xᵀPx shrinks by at least
    exp(-rate T) a step; the same units (1/s) as in continuous time.
    """
    w, V = np.linalg.eigh(0.5 * (P + P.T))
    Ph = (V / np.sqrt(w)) @ V.T
    if sample_time > 0:
        S = Ph @ Acl.transpose(0, 2, 1) @ P @ Acl @ Ph
        lam = np.linalg.eigvalsh(0.5 * (S + S.transpose(0, 2, 1))).max(axis=1)
        with np.errstate(divide='ignore'):
            return -np.log(np.maximum(lam, 0.0)) / sample_time
    S = Ph @ (Acl.transpose(0, 2, 1) @ P + P @ Acl) @ Ph
    return -np.linalg.eigvalsh(0.5 * (S + S.transpose(0, 2, 1))).max(axis=1)


def stability_measure(Acl: FloatArray, discrete: bool) -> FloatArray:
    """Return max Re λ (continuous) or the spectral radius (discrete) of each closed loop."""
    lam = np.linalg.eigvals(Acl)
    return np.abs(lam).max(axis=1) if discrete else lam.real.max(axis=1)


def stein_solutions(Acl: FloatArray, QK: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Solve P = A^T P A + QK (the discrete Lyapunov, or Stein, equation) for each stable A.

    Returns
    -------
    P, stable : numpy.ndarray
        ``P`` of shape ``(q, n, n)`` (NaN where A is not Schur stable) and which A are.
    """
    q, n, _ = Acl.shape
    P = np.full((q, n, n), math.nan)
    stable = stability_measure(Acl, True) < 1
    if not stable.any():
        return P, stable
    As = Acl[stable]
    if n <= 12:
        # vec(A^T P A) = (A^T ⊗ A^T) vec(P), row-major vec, batched.
        At = As.transpose(0, 2, 1)
        L = np.eye(n * n) - np.einsum('qij,qkl->qikjl', At, At).reshape(-1, n * n, n * n)
        rhs = np.broadcast_to(QK.reshape(n * n), (As.shape[0], n * n))
        P[stable] = np.linalg.solve(L, rhs[..., None])[..., 0].reshape(-1, n, n)
    else:
        P[stable] = np.stack([sla.solve_discrete_lyapunov(a.T, QK) for a in As])
    return P, stable


def lyapunov_solutions(Acl: FloatArray, QK: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Solve A^T P + P A + QK = 0 for each stable A of a batch.

    Returns
    -------
    P, stable : numpy.ndarray
        ``P`` of shape ``(q, n, n)`` (NaN where A is not Hurwitz) and which A are.
    """
    q, n, _ = Acl.shape
    P = np.full((q, n, n), math.nan)
    stable = np.linalg.eigvals(Acl).real.max(axis=1) < 0
    if not stable.any():
        return P, stable
    As = Acl[stable]
    if n <= 12:
        eye = np.eye(n)
        # vec(A^T P + P A) = (I ⊗ A^T + A^T ⊗ I) vec(P), row-major vec, batched.
        At = As.transpose(0, 2, 1)
        L = np.einsum('ij,qkl->qikjl', eye, At).reshape(-1, n * n, n * n) + \
            np.einsum('qij,kl->qikjl', At, eye).reshape(-1, n * n, n * n)
        rhs = np.broadcast_to(-QK.reshape(n * n), (As.shape[0], n * n))
        P[stable] = np.linalg.solve(L, rhs[..., None])[..., 0].reshape(-1, n, n)
    else:
        P[stable] = np.stack([sla.solve_continuous_lyapunov(a.T, -QK) for a in As])
    return P, stable


def expected_cost(model: UncertainModel, K: FloatArray, nodes_per_dim: int | None = None,
                  budget: Budget | None = None) -> tuple[float, str]:
    """Return E[tr P_Δ(K)], the expected cost for E[x0 x0^T] = I, and how it was computed.

    ``P_Δ`` solves ``(A + BK)^T P + P (A + BK) + Q + K^T R K = 0`` at each Δ (in
    discrete time ``P = (A + BK)^T P (A + BK) + Q + K^T R K``, the cost
    ``Σ_k x_kᵀQx_k + u_kᵀRu_k``). The
    expectation uses a tensor Gauss rule of the model's density (64 nodes for
    one parameter). Infinite when the gain destabilises any quadrature node.

    Raises
    ------
    BudgetError
        When ``budget`` runs out between chunks of nodes.
    """
    QK = model.Q + K.T @ model.R @ K
    if nodes_per_dim is None:
        nodes_per_dim = {1: 64, 2: 24, 3: 12}.get(model.d, 6)
        # At most COST_NODES nodes: 6 per parameter up to d = 6, then fewer (2 at least).
        nodes_per_dim = max(2, min(nodes_per_dim, int(COST_NODES ** (1.0 / model.d))))
    pc = generate_expansion(0, model.densities, 'tensor')
    nodes, weights = pc.quadrature(nodes_per_dim)
    n = model.n
    step = chunk_size(n ** 4 + 4 * n * n)
    traces = np.empty(nodes.shape[0])
    for i in range(0, nodes.shape[0], step):
        if budget is not None:
            budget.check('the expected cost', i, nodes.shape[0])
        solve = stein_solutions if model.discrete else lyapunov_solutions
        P, stable = solve(model.closed_loop(K, nodes[i:i + step]), QK)
        traces[i:i + step] = np.where(stable, np.trace(np.nan_to_num(P), axis1=1, axis2=2),
                                      math.inf)
    how = f'Gauss quadrature, {nodes_per_dim} nodes per parameter ({nodes.shape[0]} in all)'
    if not np.all(np.isfinite(traces)):
        return math.inf, how + '; unstable at a node'
    return float(weights @ traces), how


@dataclass(frozen=True)
class VerificationSet:
    """The points a gain is checked on, whose plants are formed a chunk at a time.

    Attributes
    ----------
    model
        The model.
    points
        Δ, shape ``(q, d)``.
    description
        What the points are (a grid, a seeded sample, ...).
    """

    model: UncertainModel
    points: FloatArray
    description: str

    def batches(self) -> Iterator[tuple[FloatArray, FloatArray]]:
        """Yield A(Δ) and B(Δ) for consecutive chunks of the points.

        Memory stays within ``CHUNK_ENTRIES`` matrix entries (and their products)
        whatever the number of points and the size of the model.
        """
        n, m = self.model.n, self.model.m
        step = chunk_size(4 * n * (n + m))
        for i in range(0, self.points.shape[0], step):
            yield self.model.matrices(self.points[i:i + step])


def verification_set(model: UncertainModel) -> VerificationSet:
    """Return the verification points (shared by the checks of the gain and certificate)."""
    pts, desc = verification_points(model)
    return VerificationSet(model, pts, desc)


def verify_gain(model: UncertainModel, K: FloatArray, vset: VerificationSet | None = None,
                budget: Budget | None = None) -> dict[str, Any]:
    """Check a gain over the model's support (on ``vset``, from :func:`verification_set`).

    With a ``budget``, the stability check stops (:class:`BudgetError`) when it runs out,
    and the expected cost is then left out (None, its method saying why, and
    ``skipped['expected_cost']``).

    Returns
    -------
    dict
        ``max_real_eig`` (largest real part of the closed-loop eigenvalues; None in
        discrete time), ``max_spectral_radius`` (discrete time; None in continuous
        time), ``argmax_delta`` (where), ``robustly_stable``, ``verification_set``,
        ``expected_cost`` (E[tr P_Δ(K)]) and ``expected_cost_method``.
    """
    vset = vset if vset is not None else verification_set(model)
    discrete = model.discrete
    parts = []
    for A, B in vset.batches():
        if budget is not None:
            budget.check('the verification', sum(p.size for p in parts), vset.points.shape[0])
        parts.append(stability_measure(A + B @ K, discrete))
    mre = np.concatenate(parts)
    i = int(np.argmax(mre))
    skipped = {}
    try:
        cost, how = expected_cost(model, K, budget=budget)
    except BudgetError as exc:
        cost, how = None, f'skipped: {exc}'
        skipped['expected_cost'] = str(exc)
    limit = 1.0 if discrete else 0.0
    out = {
        'max_real_eig': None if discrete else float(mre[i]),
        'max_spectral_radius': float(mre[i]) if discrete else None,
        'argmax_delta': vset.points[i].tolist(),
        'robustly_stable': bool(mre[i] < limit),
        'unstable_fraction': float(np.mean(mre >= limit)),
        'verification_set': vset.description,
        'expected_cost': cost,
        'expected_cost_method': how,
    }
    if skipped:
        out['skipped'] = skipped
    return out


def chunk_size(per_item: int) -> int:
    """Return how many items of ``per_item`` matrix entries to process at once."""
    return max(1, CHUNK_ENTRIES // max(per_item, 1))


def clopper_pearson_lower(successes: int, trials: int, confidence: float) -> float:
    """Return the one-sided Clopper-Pearson lower bound on a success probability.

    The bound p_lo with ``P(Binomial(trials, p_lo) >= successes) = 1 - confidence``,
    i.e. the ``1 - confidence`` quantile of Beta(successes, trials - successes + 1).
    """
    if successes <= 0:
        return 0.0
    return float(sc.betaincinv(successes, trials - successes + 1, 1.0 - confidence))


@dataclass(frozen=True)
class SampledCertificate:
    """Where a certificate P holds on a seeded sample of plants.

    Attributes
    ----------
    holds
        Plants with ``A_cl^T P + P A_cl + alpha P ⪯ 0`` (the decay certificate; in
        discrete time ``A_cl^T P A_cl ⪯ exp(-alpha T) P``).
    stable
        Plants whose closed loop is stable (Hurwitz, or Schur in discrete time).
    samples, seed
        The sample: ``samples`` draws of Δ from the model's density with
        ``numpy.random.default_rng(seed)``.
    confidence
        Of :attr:`lower_bound`.
    """

    holds: int
    stable: int
    samples: int
    seed: int
    confidence: float
    discrete: bool = False
    cost: bool = False

    @property
    def fraction(self) -> float:
        """Return the fraction of the sample on which the certificate holds."""
        return self.holds / self.samples

    @property
    def lower_bound(self) -> float:
        """Return the Clopper-Pearson lower bound on the certified mass."""
        return clopper_pearson_lower(self.holds, self.samples, self.confidence)

    @property
    def lmi(self) -> str:
        """Return the inequality checked, in words."""
        return certificate_lmi(self.discrete, self.cost)

    def region(self, why: str) -> dict[str, Any]:
        """Return the certified region's description (see ``SynthesisResult``)."""
        return {
            'kind': 'sample',
            'description': f'{why}; the plants of a seeded sample on which {self.lmi} holds',
            'mass_method': (f'sample ({self.samples} plants, seed {self.seed:#x}); '
                            f'>= {self.lower_bound:.6g} at {self.confidence:g} confidence '
                            '(Clopper-Pearson)'),
            'mass_lower_bound': self.lower_bound,
            'confidence': self.confidence,
            'samples': self.samples,
            'robustly_stable_fraction': self.stable / self.samples,
        }


def cost_lmi_max(model: UncertainModel, P: FloatArray, K: FloatArray, alpha: float,
                 Acl: FloatArray) -> FloatArray:
    """Return λ_max of Theorem 3's LMI in P for each closed loop, relative to ‖P‖.

    ``A_clᵀP + P A_cl + alpha P + Q + KᵀRK`` (discrete time: ``A_clᵀ P A_cl -
    exp(-alpha T) P + Q + KᵀRK``): ⪯ 0 where P bounds the cost by xᵀPx and proves
    the decay rate alpha.
    """
    QK = model.Q + K.T @ model.R @ K
    if model.discrete:
        M = Acl.transpose(0, 2, 1) @ P @ Acl - math.exp(-alpha * model.sample_time) * P + QK
    else:
        M = Acl.transpose(0, 2, 1) @ P + P @ Acl + alpha * P + QK
    return np.linalg.eigvalsh(0.5 * (M + M.transpose(0, 2, 1))).max(axis=1) / \
        float(np.linalg.norm(P, 2))


def certificate_lmi(discrete: bool, cost: bool = False) -> str:
    """Return the inequality a certificate P of a gain K satisfies at a plant, in words."""
    if cost:
        return ('A_cl^T P A_cl - exp(-alpha T) P + Q + K^T R K ⪯ 0' if discrete else
                'A_cl^T P + P A_cl + alpha P + Q + K^T R K ⪯ 0')
    return ('A_cl^T P A_cl ⪯ exp(-alpha T) P' if discrete else
            'A_cl^T P + P A_cl + alpha P ⪯ 0')


def certifies(rate: FloatArray, alpha: float) -> NDArray[np.bool_]:
    """Return where a certified decay rate (:func:`decay_rates`) meets ``alpha``, to 1e-9."""
    return rate >= alpha - 1e-9 * max(1.0, alpha)


def certified_support_box(model: UncertainModel, P: FloatArray, K: FloatArray, alpha: float
                          ) -> dict[str, Any] | None:
    """Return the whole support box as the certified region when its vertices prove it.

    For A(Δ) and B(Δ) affine in Δ the closed loop A_cl(Δ) is affine in Δ, and so is the
    certificate's inequality: ``A_cl^T P + P A_cl + alpha P ⪯ 0`` directly, and in
    discrete time ``A_cl^T P A_cl ⪯ exp(-alpha T) P`` in its Schur form
    ``[[exp(-alpha T) P, A_cl^T P], [P A_cl, P]] ⪰ 0``. Where it holds at the 2^d
    vertices of a bounded support (to the tolerance of :func:`certifies`), it
    holds on the whole box, exactly: mass 1. None when the model is not affine, the
    support is unbounded or of more than ``MAX_CORNER_DIM`` parameters, or a vertex fails.
    """
    corners = _box_corners(model) if model.affine else None
    if corners is None:
        return None
    rate = decay_rates(P, model.closed_loop(K, corners), model.sample_time)
    if not np.all(certifies(rate, alpha)):
        return None
    return {'kind': 'box', 'bounds': [list(p.density.support) for p in model.parameters],
            'description': (f'the whole support box: {certificate_lmi(model.discrete)} holds '
                            f'at its {len(corners)} vertices, and is affine in Δ'),
            'mass_method': 'exact'}


def sampled_certificate(model: UncertainModel, P: FloatArray, K: FloatArray, alpha: float,
                        samples: int = CERTIFICATE_SAMPLES, seed: int = CERTIFICATE_SEED,
                        confidence: float = CONFIDENCE, cost: bool = False
                        ) -> SampledCertificate:
    """Check a certificate P of a gain K on a seeded sample of plants, in chunks.

    The certificate holds at Δ when ``A_cl^T P + P A_cl + alpha P ⪯ 0`` with
    ``A_cl = A(Δ) + B(Δ) K``, i.e. when the decay rate it certifies there,
    ``-λ_max(P^-½ (A_cl^T P + P A_cl) P^-½)`` (:func:`decay_rates`, which also
    covers discrete time), is at least ``alpha`` (to 1e-9). With ``cost``, when
    Theorem 3's LMI holds there (:func:`cost_lmi_max` <= 1e-9): the cost bound too.
    """
    rng = np.random.default_rng(seed)
    delta = np.column_stack([p.density.sample(rng, samples) for p in model.parameters])
    n = model.n
    holds = stable = 0
    step = chunk_size(4 * n * n)
    limit = 1.0 if model.discrete else 0.0
    for i in range(0, samples, step):
        Acl = model.closed_loop(K, delta[i:i + step])
        rate = decay_rates(P, Acl, model.sample_time)
        if cost:
            holds += int(np.sum(cost_lmi_max(model, P, K, alpha, Acl) <= 1e-9))
        else:
            holds += int(np.sum(certifies(rate, alpha)))
        # A positive certified rate proves the plant stable; the others need eigenvalues.
        proved = rate > 0
        stable += int(proved.sum()) + int(np.sum(
            stability_measure(Acl[~proved], model.discrete) < limit))
    return SampledCertificate(holds, stable, samples, seed, confidence, model.discrete, cost)
