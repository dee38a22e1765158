"""Probability densities of the random parameters and their orthogonal polynomials.

Each density knows the three-term recurrence of its orthonormal polynomials in
the *physical* variable (not a standardised one), so Jacobi matrices and Gauss
nodes come out directly in the units of the parameter:

==================  ==========  ==========================================
density             family      recurrence
==================  ==========  ==========================================
uniform(a, b)       Legendre    closed form
normal(mu, sigma)   Hermite     closed form (probabilists')
beta(al, be, a, b)  Jacobi      closed form
gamma(k, theta)     Laguerre    closed form (generalised, shape k)
truncated_normal    Stieltjes   discretised Stieltjes/Lanczos
tabulated(a, b, p)  Stieltjes   discretised Stieltjes/Lanczos
==================  ==========  ==========================================

The recurrence is the monic one, ``p_{k+1}(x) = (x - alpha_k) p_k(x) -
beta_k p_{k-1}(x)``, with ``beta_0 = 1`` (a probability measure).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.special as sc
from numpy.typing import NDArray

from .errors import ModelError

__all__ = [
    'Density',
    'Uniform',
    'Normal',
    'Beta',
    'Gamma',
    'TruncatedNormal',
    'Tabulated',
    'parse_density',
    'DENSITY_NAMES',
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Density:
    """Base class: a univariate probability density with its PC family."""

    #: Name of the polynomial family (Wiener-Askey scheme or 'stieltjes').
    family = ''
    #: Name of the density, as written in a model file.
    kind = ''

    # -- to be provided by subclasses ---------------------------------------
    @property
    def params(self) -> tuple[float, ...]:
        """Return the numeric parameters, in the order of the model file."""
        raise NotImplementedError

    @property
    def support(self) -> tuple[float, float]:
        """Return the support interval (bounds may be infinite)."""
        raise NotImplementedError

    def recurrence(self, n: int) -> tuple[FloatArray, FloatArray]:
        """Return the first ``n`` monic recurrence coefficients.

        Parameters
        ----------
        n
            Number of coefficients.

        Returns
        -------
        alpha, beta : numpy.ndarray
            Arrays of length ``n``, with ``beta[0] = 1``.
        """
        raise NotImplementedError

    def pdf(self, x: FloatArray | float) -> FloatArray:
        """Evaluate the probability density."""
        raise NotImplementedError

    def cdf(self, x: FloatArray | float) -> FloatArray:
        """Evaluate the cumulative distribution."""
        raise NotImplementedError

    def ppf(self, q: FloatArray | float) -> FloatArray:
        """Evaluate the quantile function (inverse of the cdf)."""
        raise NotImplementedError

    def sample(self, rng: np.random.Generator, size: int) -> FloatArray:
        """Draw ``size`` samples with the given generator."""
        raise NotImplementedError

    # -- shared -------------------------------------------------------------
    @property
    def bounded(self) -> bool:
        """Return True when both ends of the support are finite."""
        lo, hi = self.support
        return math.isfinite(lo) and math.isfinite(hi)

    def spec(self) -> str:
        """Return the density as written in a model file, e.g. ``uniform(-1, 1)``."""
        return f'{self.kind}({", ".join(_fmt(p) for p in self.params)})'

    def __str__(self) -> str:
        return self.spec()

    # The recurrence carries the first two moments: alpha_0 is the mean, beta_1 the
    # variance. Higher moments: core.pc.gauss_rule(density, k // 2 + 1) integrates x**k
    # exactly.
    def mean(self) -> float:
        """Return the mean."""
        return float(self.recurrence(1)[0][0])

    def var(self) -> float:
        """Return the variance."""
        return float(self.recurrence(2)[1][1])


_SQRT_2PI = math.sqrt(2 * math.pi)


def _quantile(q: FloatArray | float, x: FloatArray) -> FloatArray:
    # A quantile is defined for q in [0, 1] only: NaN elsewhere.
    q = np.asarray(q, dtype=float)
    return np.where((q >= 0) & (q <= 1), x, np.nan)


def _fmt(v: float) -> str:
    return repr(int(v)) if float(v).is_integer() and abs(v) < 1e15 else repr(float(v))


def _require(cond: bool, msg: str) -> None:
    if not cond:
        raise ModelError(msg)


def _finite(*vals: float) -> bool:
    return all(math.isfinite(v) for v in vals)


@dataclass(frozen=True)
class Uniform(Density):
    """Uniform density on ``[a, b]``: Legendre polynomials."""

    a: float = -1.0
    b: float = 1.0
    family = 'legendre'
    kind = 'uniform'

    def __post_init__(self) -> None:
        _require(_finite(self.a, self.b) and self.a < self.b,
                 f'uniform(a, b) needs finite a < b, got a={self.a}, b={self.b}')

    @property
    def params(self) -> tuple[float, ...]:
        return (self.a, self.b)

    @property
    def support(self) -> tuple[float, float]:
        return (self.a, self.b)

    def recurrence(self, n: int) -> tuple[FloatArray, FloatArray]:
        c, h = 0.5 * (self.a + self.b), 0.5 * (self.b - self.a)
        k = np.arange(n, dtype=float)
        beta = np.where(k == 0, 1.0, h * h * k * k / np.maximum(4 * k * k - 1, 1))
        return np.full(n, c), beta

    def pdf(self, x: FloatArray | float) -> FloatArray:
        x = np.asarray(x, dtype=float)
        return np.where((x >= self.a) & (x <= self.b), 1.0 / (self.b - self.a), 0.0)

    def cdf(self, x: FloatArray | float) -> FloatArray:
        return np.clip((np.asarray(x, dtype=float) - self.a) / (self.b - self.a), 0.0, 1.0)

    def ppf(self, q: FloatArray | float) -> FloatArray:
        return _quantile(q, self.a + np.asarray(q, dtype=float) * (self.b - self.a))

    def sample(self, rng: np.random.Generator, size: int) -> FloatArray:
        return rng.uniform(0.0, 1.0, size) * (self.b - self.a) + self.a


@dataclass(frozen=True)
class Normal(Density):
    """Normal density N(mu, sigma**2): probabilists' Hermite polynomials."""

    mu: float = 0.0
    sigma: float = 1.0
    family = 'hermite'
    kind = 'normal'

    def __post_init__(self) -> None:
        _require(_finite(self.mu, self.sigma) and self.sigma > 0,
                 f'normal(mu, sigma) needs sigma > 0, got sigma={self.sigma}')

    @property
    def params(self) -> tuple[float, ...]:
        return (self.mu, self.sigma)

    @property
    def support(self) -> tuple[float, float]:
        return (-math.inf, math.inf)

    def recurrence(self, n: int) -> tuple[FloatArray, FloatArray]:
        k = np.arange(n, dtype=float)
        return np.full(n, self.mu), np.where(k == 0, 1.0, self.sigma**2 * k)

    def pdf(self, x: FloatArray | float) -> FloatArray:
        z = (np.asarray(x, dtype=float) - self.mu) / self.sigma
        return np.exp(-0.5 * z * z) / (_SQRT_2PI * self.sigma)

    def cdf(self, x: FloatArray | float) -> FloatArray:
        return sc.ndtr((np.asarray(x, dtype=float) - self.mu) / self.sigma)

    def ppf(self, q: FloatArray | float) -> FloatArray:
        return _quantile(q, self.mu + self.sigma * sc.ndtri(np.asarray(q, dtype=float)))

    def sample(self, rng: np.random.Generator, size: int) -> FloatArray:
        return rng.standard_normal(size) * self.sigma + self.mu


@dataclass(frozen=True)
class Beta(Density):
    """Beta(alpha, beta) density stretched to ``[a, b]``: Jacobi polynomials.

    The density is proportional to ``(x - a)**(alpha - 1) * (b - x)**(beta - 1)``.
    """

    alpha: float = 2.0
    beta: float = 2.0
    a: float = 0.0
    b: float = 1.0
    family = 'jacobi'
    kind = 'beta'

    def __post_init__(self) -> None:
        _require(_finite(self.alpha, self.beta) and self.alpha > 0 and self.beta > 0,
                 f'beta(alpha, beta, a, b) needs alpha > 0 and beta > 0, '
                 f'got alpha={self.alpha}, beta={self.beta}')
        _require(_finite(self.a, self.b) and self.a < self.b,
                 f'beta(alpha, beta, a, b) needs finite a < b, got a={self.a}, b={self.b}')

    @property
    def params(self) -> tuple[float, ...]:
        return (self.alpha, self.beta, self.a, self.b)

    @property
    def support(self) -> tuple[float, float]:
        return (self.a, self.b)

    def recurrence(self, n: int) -> tuple[FloatArray, FloatArray]:
        # Jacobi weight (1 - t)**p (1 + t)**q on [-1, 1], with x = c + h t.
        p, q = self.beta - 1.0, self.alpha - 1.0
        k = np.arange(n, dtype=float)
        s = 2 * k + p + q
        with np.errstate(divide='ignore', invalid='ignore'):
            at = np.where(k == 0, (q - p) / (p + q + 2), (q * q - p * p) / (s * (s + 2)))
            bt = 4 * k * (k + p) * (k + q) * (k + p + q) / (s * s * (s + 1) * (s - 1))
        if n > 1:
            bt[1] = 4 * (1 + p) * (1 + q) / ((2 + p + q) ** 2 * (3 + p + q))
        if n > 0:
            bt[0] = 1.0
            if abs(p + q) < 1e-300:  # 0/0 in the closed form when p = -q
                at[1:] = 0.0
        c, h = 0.5 * (self.a + self.b), 0.5 * (self.b - self.a)
        beta = h * h * bt
        beta[:1] = 1.0
        return c + h * at, beta

    def pdf(self, x: FloatArray | float) -> FloatArray:
        h = self.b - self.a
        t = (np.asarray(x, dtype=float) - self.a) / h
        inside = (t >= 0) & (t <= 1)
        tc = np.clip(t, 0.0, 1.0)
        with np.errstate(divide='ignore'):
            log = (sc.xlogy(self.alpha - 1, tc) + sc.xlog1py(self.beta - 1, -tc)
                   - sc.betaln(self.alpha, self.beta))
        return np.where(inside, np.exp(log) / h, 0.0)

    def cdf(self, x: FloatArray | float) -> FloatArray:
        t = np.clip((np.asarray(x, dtype=float) - self.a) / (self.b - self.a), 0.0, 1.0)
        return sc.betainc(self.alpha, self.beta, t)

    def ppf(self, q: FloatArray | float) -> FloatArray:
        t = sc.betaincinv(self.alpha, self.beta, np.asarray(q, dtype=float))
        return _quantile(q, self.a + t * (self.b - self.a))

    def sample(self, rng: np.random.Generator, size: int) -> FloatArray:
        return rng.beta(self.alpha, self.beta, size) * (self.b - self.a) + self.a


@dataclass(frozen=True)
class Gamma(Density):
    """Gamma density with shape ``k`` and scale ``theta``: generalised Laguerre."""

    k: float = 1.0
    theta: float = 1.0
    family = 'laguerre'
    kind = 'gamma'

    def __post_init__(self) -> None:
        _require(_finite(self.k, self.theta) and self.k > 0 and self.theta > 0,
                 f'gamma(k, theta) needs k > 0 and theta > 0, got k={self.k}, theta={self.theta}')

    @property
    def params(self) -> tuple[float, ...]:
        return (self.k, self.theta)

    @property
    def support(self) -> tuple[float, float]:
        return (0.0, math.inf)

    def recurrence(self, n: int) -> tuple[FloatArray, FloatArray]:
        j = np.arange(n, dtype=float)
        alpha = self.theta * (2 * j + self.k)
        beta = np.where(j == 0, 1.0, self.theta**2 * j * (j + self.k - 1))
        return alpha, beta

    def pdf(self, x: FloatArray | float) -> FloatArray:
        t = np.asarray(x, dtype=float) / self.theta
        tc = np.maximum(t, 0.0)
        with np.errstate(divide='ignore'):
            log = sc.xlogy(self.k - 1, tc) - tc - sc.gammaln(self.k)
        return np.where(t >= 0, np.exp(log) / self.theta, 0.0)

    def cdf(self, x: FloatArray | float) -> FloatArray:
        return sc.gammainc(self.k, np.maximum(np.asarray(x, dtype=float), 0.0) / self.theta)

    def ppf(self, q: FloatArray | float) -> FloatArray:
        return _quantile(q, self.theta * sc.gammaincinv(self.k, np.asarray(q, dtype=float)))

    def sample(self, rng: np.random.Generator, size: int) -> FloatArray:
        return rng.standard_gamma(self.k, size) * self.theta


# -- bounded densities beyond the Wiener-Askey scheme -------------------------

_PANELS = 64
_PANEL_POINTS = 64
_MAX_STIELTJES = 250


class _Discretised(Density):
    """A bounded density whose recurrence comes from a discretised Stieltjes procedure.

    The measure is replaced by a composite Gauss-Legendre rule with
    ``_PANELS`` panels of ``_PANEL_POINTS`` points (more panels where the pdf
    has kinks); Lanczos with full reorthogonalisation then gives the
    recurrence of the discrete measure, which matches the continuous one to
    rounding error for degrees far below the number of points.
    """

    def _pdf_raw(self, x: FloatArray) -> FloatArray:
        raise NotImplementedError

    def _breakpoints(self) -> FloatArray:
        lo, hi = self.support
        return np.linspace(lo, hi, _PANELS + 1)

    @cached_property
    def _discrete(self) -> tuple[FloatArray, FloatArray]:
        edges = self._breakpoints()
        t, w = np.polynomial.legendre.leggauss(_PANEL_POINTS)
        mid, half = 0.5 * (edges[1:] + edges[:-1]), 0.5 * (edges[1:] - edges[:-1])
        x = (mid[:, None] + half[:, None] * t[None, :]).ravel()
        wx = (half[:, None] * w[None, :]).ravel() * self._pdf_raw(x)
        keep = wx > 0
        x, wx = x[keep], wx[keep]
        return x, wx / wx.sum()

    @cached_property
    def _normaliser(self) -> float:
        edges = self._breakpoints()
        t, w = np.polynomial.legendre.leggauss(_PANEL_POINTS)
        mid, half = 0.5 * (edges[1:] + edges[:-1]), 0.5 * (edges[1:] - edges[:-1])
        x = (mid[:, None] + half[:, None] * t[None, :]).ravel()
        return float(((half[:, None] * w[None, :]).ravel() * self._pdf_raw(x)).sum())

    @cached_property
    def _lanczos(self) -> tuple[FloatArray, FloatArray]:
        x, w = self._discrete
        n = min(_MAX_STIELTJES, x.size - 1)
        V = np.zeros((n + 1, x.size))
        alpha = np.zeros(n)
        beta = np.zeros(n)
        beta[0] = 1.0
        V[0] = np.sqrt(w)
        for k in range(n):
            u = x * V[k]
            if k > 0:
                u -= math.sqrt(beta[k]) * V[k - 1]
            alpha[k] = V[k] @ u
            u -= alpha[k] * V[k]
            # Full reorthogonalisation, twice: keeps the basis orthonormal to rounding.
            for _ in range(2):
                u -= V[: k + 1].T @ (V[: k + 1] @ u)
            nrm = float(np.linalg.norm(u))
            if k + 1 < n:
                beta[k + 1] = nrm * nrm
            V[k + 1] = u / nrm
        return alpha, beta

    def recurrence(self, n: int) -> tuple[FloatArray, FloatArray]:
        if n > _MAX_STIELTJES:
            raise ModelError(
                f'{self.kind}: at most {_MAX_STIELTJES} recurrence coefficients, asked for {n}'
            )
        alpha, beta = self._lanczos
        return alpha[:n].copy(), beta[:n].copy()

    def pdf(self, x: FloatArray | float) -> FloatArray:
        x = np.asarray(x, dtype=float)
        lo, hi = self.support
        inside = (x >= lo) & (x <= hi)
        return np.where(inside, self._pdf_raw(np.clip(x, lo, hi)) / self._normaliser, 0.0)

    def moment(self, k: int) -> float:
        x, w = self._discrete
        return float(w @ x**k)

    def mean(self) -> float:
        return self.moment(1)

    def var(self) -> float:
        return self.moment(2) - self.moment(1) ** 2


@dataclass(frozen=True)
class TruncatedNormal(_Discretised):
    """Normal N(mu, sigma**2) truncated to ``[a, b]``."""

    mu: float = 0.0
    sigma: float = 1.0
    a: float = -2.0
    b: float = 2.0
    family = 'stieltjes'
    kind = 'truncated_normal'

    def __post_init__(self) -> None:
        _require(_finite(self.mu, self.sigma) and self.sigma > 0,
                 f'truncated_normal(mu, sigma, a, b) needs sigma > 0, got sigma={self.sigma}')
        _require(_finite(self.a, self.b) and self.a < self.b,
                 f'truncated_normal(mu, sigma, a, b) needs finite a < b, '
                 f'got a={self.a}, b={self.b}')
        za, zb = (self.a - self.mu) / self.sigma, (self.b - self.mu) / self.sigma
        _require(float(sc.ndtr(zb) - sc.ndtr(za)) > 1e-12,
                 f'truncated_normal: [a, b] = [{self.a}, {self.b}] holds no probability mass')

    @property
    def params(self) -> tuple[float, ...]:
        return (self.mu, self.sigma, self.a, self.b)

    @property
    def support(self) -> tuple[float, float]:
        return (self.a, self.b)

    def _pdf_raw(self, x: FloatArray) -> FloatArray:
        return np.exp(-0.5 * ((x - self.mu) / self.sigma) ** 2)

    @cached_property
    def _tail(self) -> tuple[float, float, float]:
        # The cdf in the tail where the mass lies: reflected (sign -1) when the
        # interval's mass is on the right, so that ndtr keeps its relative precision.
        za, zb = (self.a - self.mu) / self.sigma, (self.b - self.mu) / self.sigma
        sign = -1.0 if za + zb > 0 else 1.0
        lo, hi = sorted((sign * za, sign * zb))
        return sign, float(sc.ndtr(lo)), float(sc.ndtr(hi) - sc.ndtr(lo))

    def cdf(self, x: FloatArray | float) -> FloatArray:
        sign, p_lo, mass = self._tail
        z = (np.clip(np.asarray(x, dtype=float), self.a, self.b) - self.mu) / self.sigma
        below = np.clip((sc.ndtr(sign * z) - p_lo) / mass, 0.0, 1.0)
        return below if sign > 0 else 1.0 - below

    def ppf(self, q: FloatArray | float) -> FloatArray:
        sign, p_lo, mass = self._tail
        qq = np.asarray(q, dtype=float)
        u = qq if sign > 0 else 1.0 - qq
        z = sign * sc.ndtri(p_lo + u * mass)
        return _quantile(q, np.clip(self.mu + self.sigma * z, self.a, self.b))

    def sample(self, rng: np.random.Generator, size: int) -> FloatArray:
        return self.ppf(rng.uniform(size=size))


@dataclass(frozen=True)
class Tabulated(_Discretised):
    """A user-given density on ``[a, b]``: pdf values at equispaced points.

    The pdf is the piecewise-linear interpolant of ``values`` (at least two,
    non-negative, not all zero) on an equispaced grid from ``a`` to ``b``,
    normalised to unit mass.
    """

    a: float = -1.0
    b: float = 1.0
    values: tuple[float, ...] = field(default=(1.0, 1.0))
    family = 'stieltjes'
    kind = 'tabulated'

    def __post_init__(self) -> None:
        _require(_finite(self.a, self.b) and self.a < self.b,
                 f'tabulated(a, b, p...) needs finite a < b, got a={self.a}, b={self.b}')
        v = np.asarray(self.values, dtype=float)
        _require(v.ndim == 1 and v.size >= 2,
                 f'tabulated(a, b, p...) needs at least two pdf values, got {v.size}')
        _require(bool(np.all(np.isfinite(v))) and bool(np.all(v >= 0)) and v.sum() > 0,
                 'tabulated(a, b, p...) pdf values must be finite, non-negative, not all zero')

    @property
    def params(self) -> tuple[float, ...]:
        return (self.a, self.b, *self.values)

    @property
    def support(self) -> tuple[float, float]:
        return (self.a, self.b)

    @cached_property
    def _grid(self) -> FloatArray:
        return np.linspace(self.a, self.b, len(self.values))

    def _breakpoints(self) -> FloatArray:
        # Panels never straddle a kink of the interpolant.
        g = self._grid
        per = max(1, math.ceil(_PANELS / (g.size - 1)))
        return np.concatenate(
            [np.linspace(g[i], g[i + 1], per + 1)[:-1] for i in range(g.size - 1)] + [g[-1:]]
        )

    def _pdf_raw(self, x: FloatArray) -> FloatArray:
        return np.interp(x, self._grid, np.asarray(self.values, dtype=float))

    @cached_property
    def _cdf_table(self) -> FloatArray:
        g, p = self._grid, np.asarray(self.values, dtype=float)
        seg = 0.5 * (p[1:] + p[:-1]) * np.diff(g)
        return np.concatenate([[0.0], np.cumsum(seg)]) / seg.sum()

    def cdf(self, x: FloatArray | float) -> FloatArray:
        x = np.clip(np.asarray(x, dtype=float), self.a, self.b)
        g, p = self._grid, np.asarray(self.values, dtype=float) / self._normaliser
        i = np.clip(np.searchsorted(g, x, side='right') - 1, 0, g.size - 2)
        t = x - g[i]
        slope = (p[i + 1] - p[i]) / (g[i + 1] - g[i])
        return np.clip(self._cdf_table[i] + p[i] * t + 0.5 * slope * t * t, 0.0, 1.0)

    def ppf(self, q: FloatArray | float) -> FloatArray:
        q = np.clip(np.asarray(q, dtype=float), 0.0, 1.0)
        g, p = self._grid, np.asarray(self.values, dtype=float) / self._normaliser
        c = self._cdf_table
        i = np.clip(np.searchsorted(c, q, side='right') - 1, 0, g.size - 2)
        slope = (p[i + 1] - p[i]) / (g[i + 1] - g[i])
        r = q - c[i]
        with np.errstate(divide='ignore', invalid='ignore'):
            disc = np.sqrt(np.maximum(p[i] ** 2 + 2 * slope * r, 0.0))
            # Stable root of 0.5 s t^2 + p t - r = 0.
            t = np.where(np.abs(slope) > 1e-300, 2 * r / (p[i] + disc), r / p[i])
        t = np.where(np.isfinite(t), t, 0.0)
        return np.clip(g[i] + t, self.a, self.b)

    def sample(self, rng: np.random.Generator, size: int) -> FloatArray:
        return self.ppf(rng.uniform(size=size))


# -- model-file syntax --------------------------------------------------------

_CONSTRUCTORS: dict[str, tuple[type[Density], int | None]] = {
    'uniform': (Uniform, 2),
    'normal': (Normal, 2),
    'beta': (Beta, 4),
    'gamma': (Gamma, 2),
    'truncated_normal': (TruncatedNormal, 4),
    'tabulated': (Tabulated, None),
}

#: Density names accepted in a model file.
DENSITY_NAMES = tuple(_CONSTRUCTORS)

_SPEC = re.compile(r'^\s*([a-z_]+)\s*\((.*)\)\s*$', re.S)
_NUMBER = re.compile(r'^[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?$')


def parse_density(text: str) -> Density:
    """Parse a density written as in a model file.

    Parameters
    ----------
    text
        For example ``'uniform(-1, 1)'``, ``'normal(0, 0.5)'``,
        ``'beta(2, 3, -1, 1)'``, ``'gamma(2, 1)'``,
        ``'truncated_normal(0, 1, -2, 2)'`` or ``'tabulated(-1, 1, 0.2, 1, 0.2)'``.

    Returns
    -------
    Density

    Raises
    ------
    ModelError
        On an unknown name, a wrong number of arguments or invalid values.
    """
    if not isinstance(text, str):
        raise ModelError(f'a density must be a string such as "uniform(-1, 1)", got {text!r}')
    m = _SPEC.match(text)
    if not m:
        raise ModelError(f'cannot read density {text!r}; write it as name(arg, ...), '
                         f'one of: {", ".join(DENSITY_NAMES)}')
    name, body = m.group(1), m.group(2)
    if name not in _CONSTRUCTORS:
        raise ModelError(f'unknown density {name!r}; use one of: {", ".join(DENSITY_NAMES)}')
    parts = [p.strip() for p in body.split(',')] if body.strip() else []
    for p in parts:
        if not _NUMBER.match(p):
            raise ModelError(f'density {text!r}: argument {p!r} is not a number')
    args = [float(p) for p in parts]
    cls, nargs = _CONSTRUCTORS[name]
    if nargs is None:
        if len(args) < 4:
            raise ModelError(f'density {text!r}: tabulated(a, b, p0, p1, ...) needs a, b '
                             f'and at least two pdf values')
        return Tabulated(args[0], args[1], tuple(args[2:]))
    if len(args) != nargs:
        raise ModelError(f'density {text!r}: {name} takes {nargs} arguments, got {len(args)}')
    return cls(*args)

