"""Zero-order hold: the discrete-time plant that a sampled controller sees.

A controller that reads x every T seconds and holds u = K x_k until the next
sample sees

    x_{k+1} = A_d(Δ) x_k + B_d(Δ) u_k,   [[A_d, B_d], [0, I]] = expm([[A, B], [0, 0]] T),

which is not affine in Δ even when A(Δ) and B(Δ) are. Its dependence is written
in the model's own form, ``A_d(Δ) = A_d(Δ̄) + Σ_ij g_ij(Δ) E_ij`` with one term per
entry of A_d and B_d that varies with Δ, ``g_ij(Δ) = [A_d(Δ) - A_d(Δ̄)]_ij``
(Δ̄ the mean), so that Galerkin projection, sampling and verification treat it
as any non-polynomial model. The entries are entire functions of Δ; their
Galerkin matrices come from Gauss rules grown until they stop changing
(:func:`pc_robust_ros.core.galerkin.galerkin`).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .errors import ModelError
from .expm import expm_batched
from .structure import DependenceTerm, Structure

if TYPE_CHECKING:
    from .model import UncertainModel

__all__ = ['zoh', 'zoh_structure', 'ZohTerm', 'ZOH_CHUNK']

FloatArray = NDArray[np.float64]

#: Plants discretised at once (bounds the memory of the batched expm).
ZOH_CHUNK = 1 << 14
#: Points whose entries are kept per model (the Galerkin rules and checks reuse them).
_CACHE = 4
#: Seeded probes that tell the entries that vary with Δ from the constant ones.
_PROBES = 6
_PROBE_SEED = 0x20E


def zoh(A: FloatArray, B: FloatArray, T: float) -> tuple[FloatArray, FloatArray]:
    """Return ``A_d = e^{AT}`` and ``B_d = ∫_0^T e^{As} ds B`` for a batch of plants.

    Parameters
    ----------
    A, B
        Shapes ``(q, n, n)`` and ``(q, n, m)`` (or one plant, 2-D).
    T
        The sample time in seconds, > 0.

    Returns
    -------
    A_d, B_d : numpy.ndarray
        The shapes of ``A`` and ``B``.

    Raises
    ------
    ModelError
        When ``e^{AT}`` overflows (a sample time far too long for the plant).

    Examples
    --------
    >>> Ad, Bd = zoh(np.array([[-1.0]]), np.array([[1.0]]), 0.5)
    >>> round(float(Ad[0, 0]), 6), round(float(Bd[0, 0]), 6)
    (0.606531, 0.393469)
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    single = A.ndim == 2
    if single:
        A, B = A[None], B[None]
    q, n, m = B.shape
    Ad = np.empty((q, n, n))
    Bd = np.empty((q, n, m))
    for i in range(0, q, ZOH_CHUNK):
        M = np.zeros((min(ZOH_CHUNK, q - i), n + m, n + m))
        M[:, :n, :n] = A[i:i + ZOH_CHUNK] * T
        M[:, :n, n:] = B[i:i + ZOH_CHUNK] * T
        with np.errstate(over='ignore', invalid='ignore'):
            E = expm_batched(M)
        if not np.all(np.isfinite(E)):
            # Left to the solvers, this surfaced as 'Array must not contain infs or NaNs'.
            raise ModelError(f'sample_time {T:g} s is too long for this plant: the zero-order '
                             f'hold e^(A T) overflows (max |A T| entry '
                             f'{float(np.abs(M).max()):.3g}); use a shorter sample time')
        Ad[i:i + ZOH_CHUNK] = E[:, :n, :n]
        Bd[i:i + ZOH_CHUNK] = E[:, :n, n:]
    return (Ad[0], Bd[0]) if single else (Ad, Bd)


@dataclass(eq=False)
class _Entries:
    """The entries of [A_d B_d] of one held model, evaluated at points (a small cache)."""

    model: UncertainModel
    sample_time: float
    cache: OrderedDict[tuple[tuple[int, ...], bytes], FloatArray] = field(
        default_factory=OrderedDict)

    def at(self, points: FloatArray) -> FloatArray:
        """Return ``[vec A_d(Δ), vec B_d(Δ)]`` (row-major) at each point, shape ``(q, n(n+m))``."""
        pts = np.ascontiguousarray(points, dtype=float)
        key = (pts.shape, pts.tobytes())
        hit = self.cache.get(key)
        if hit is not None:
            self.cache.move_to_end(key)
            return hit
        A, B = self.model.matrices(pts)
        Ad, Bd = zoh(A, B, self.sample_time)
        out = np.concatenate([Ad.reshape(len(pts), -1), Bd.reshape(len(pts), -1)], axis=1)
        self.cache[key] = out
        if len(self.cache) > _CACHE:
            self.cache.popitem(last=False)
        return out


@dataclass(frozen=True)
class ZohTerm(DependenceTerm):
    """One entry of A_d or B_d that varies with Δ: ``g(Δ) = entry(Δ) - entry(Δ̄)``.

    Attributes
    ----------
    entries
        The held model's entry evaluator (shared by all its terms).
    index
        The entry, in ``[vec A_d, vec B_d]``.
    base
        The entry at the mean of Δ.
    variables
        The parameters the continuous model depends on (the entry may depend on all).
    """

    entries: _Entries | None = field(default=None, compare=False, repr=False)
    index: int = 0
    base: float = 0.0
    variables: tuple[int, ...] = ()

    def evaluate(self, points: FloatArray, names: Sequence[str]) -> FloatArray:
        """Evaluate ``g`` at points of shape ``(q, d)``."""
        assert self.entries is not None
        pts = np.asarray(points, dtype=float).reshape(-1, len(names))
        return self.entries.at(pts)[:, self.index] - self.base


def zoh_structure(continuous: UncertainModel, sample_time: float) -> Structure:
    """Return the dependence of the held plant on Δ, one term per varying entry.

    Parameters
    ----------
    continuous
        The continuous-time model.
    sample_time
        The hold period T, > 0.
    """
    n, m = continuous.n, continuous.m
    entries = _Entries(continuous, float(sample_time))
    mean = continuous.mean_point()
    base = entries.at(mean[None])[0]
    rng = np.random.default_rng(_PROBE_SEED)
    probes = np.column_stack([p.density.sample(rng, _PROBES) for p in continuous.parameters])
    spread = np.abs(entries.at(probes) - base).max(axis=0)
    scale = max(float(np.abs(base).max()), 1e-300)
    s = continuous.structure
    used = set()
    for t in s.terms:
        if t.exponents is not None:
            used |= {k for k, e in enumerate(t.exponents) if e}
        elif t.expr is not None:
            used |= {k for k, name in enumerate(continuous.names) if name in t.expr.names()}
    variables = tuple(sorted(used))
    terms = []
    for i in np.flatnonzero(spread > 1e-15 * scale):
        A, B = np.zeros((n, n)), np.zeros((n, m))
        if i < n * n:
            A.flat[i] = 1.0
            label = f'zoh A[{i // n},{i % n}]'
        else:
            B.flat[i - n * n] = 1.0
            label = f'zoh B[{(i - n * n) // m},{(i - n * n) % m}]'
        terms.append(ZohTerm(label=label, exponents=None, expr=None, A=A, B=B,
                             entries=entries, index=int(i), base=float(base[i]),
                             variables=variables))
    return Structure(A0=base[:n * n].reshape(n, n).copy(), B0=base[n * n:].reshape(n, m).copy(),
                     terms=tuple(terms))
