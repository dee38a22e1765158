"""Densities, their recurrences, Gauss rules and orthonormal polynomials."""

import math

import numpy as np
import pytest
import scipy.special as sps
import scipy.stats as st
from truth import jacobi_matrix

from pc_robust_ros.core.densities import (
    Beta,
    Gamma,
    Normal,
    Tabulated,
    TruncatedNormal,
    Uniform,
    parse_density,
)
from pc_robust_ros.core.errors import ModelError
from pc_robust_ros.core.pc import gauss_rule, orthonormal_polynomials

WIENER_ASKEY = [Uniform(-1, 1), Uniform(2, 5), Normal(0, 1), Normal(1.5, 0.3),
                Beta(2, 3, -1, 1), Beta(0.5, 0.5, 0, 1), Beta(4, 1.5, -2, 3),
                Gamma(1, 1), Gamma(3.5, 0.5)]


def _gram(density, order, n_points):
    x, w = gauss_rule(density, n_points)
    V = orthonormal_polynomials(density, order, x)
    return V.T @ (w[:, None] * V)


@pytest.mark.parametrize('density', WIENER_ASKEY, ids=str)
def test_orthonormal_to_order_20(density):
    # A 30-point rule integrates degree 59 exactly, beyond the degree-40 products.
    G = _gram(density, 20, 30)
    assert np.abs(G - np.eye(21)).max() < 1e-12


@pytest.mark.parametrize(('density', 'roots'), [
    (Uniform(-1, 1), lambda n: sps.roots_legendre(n)),
    (Normal(0, 1), lambda n: sps.roots_hermitenorm(n)),
    (Beta(3, 2, -1, 1), lambda n: sps.roots_jacobi(n, 1.0, 2.0)),   # (1-x)^(b-1) (1+x)^(a-1)
    (Gamma(2.5, 1), lambda n: sps.roots_genlaguerre(n, 1.5)),
], ids=['legendre', 'hermite', 'jacobi', 'laguerre'])
def test_jacobi_eigenvalues_are_gauss_nodes(density, roots):
    for n in (1, 2, 5, 12, 20):
        eig = np.linalg.eigvalsh(jacobi_matrix(density, n))
        ref_x, ref_w = roots(n)
        np.testing.assert_allclose(eig, np.sort(ref_x), rtol=1e-11, atol=1e-12)
        x, w = gauss_rule(density, n)
        order = np.argsort(ref_x)
        np.testing.assert_allclose(x, ref_x[order], rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(w, ref_w[order] / ref_w.sum(), rtol=1e-9, atol=1e-15)


def _double_factorial(n):
    return math.prod(range(n, 0, -2)) if n > 0 else 1


def _normal_moment(mu, sigma, k):
    return sum(math.comb(k, j) * mu ** (k - j) * sigma**j * _double_factorial(j - 1)
               for j in range(0, k + 1, 2))


def _beta_moment(al, be, a, b, k):
    unit = [math.prod((al + r) / (al + be + r) for r in range(j)) for j in range(k + 1)]
    return sum(math.comb(k, j) * a ** (k - j) * (b - a) ** j * unit[j] for j in range(k + 1))


@pytest.mark.parametrize(('density', 'moment'), [
    (Uniform(-1, 2), lambda k: (2.0 ** (k + 1) - (-1.0) ** (k + 1)) / ((k + 1) * 3.0)),
    (Normal(0.7, 1.3), lambda k: _normal_moment(0.7, 1.3, k)),
    (Beta(2, 5, -1, 3), lambda k: _beta_moment(2, 5, -1, 3, k)),
    (Gamma(2.5, 0.8), lambda k: 0.8**k * math.exp(sps.gammaln(2.5 + k) - sps.gammaln(2.5))),
], ids=['uniform', 'normal', 'beta', 'gamma'])
def test_known_moments(density, moment):
    x, w = gauss_rule(density, 8)  # exact to degree 15
    for k in range(11):
        assert float(w @ x**k) == pytest.approx(moment(k), rel=1e-11, abs=1e-12)
    assert density.mean() == pytest.approx(moment(1), rel=1e-12, abs=1e-14)
    assert density.var() == pytest.approx(moment(2) - moment(1) ** 2, rel=1e-12)


def test_against_chaospy():
    """Basis values and Gauss rules agree with an independent implementation."""
    cp = pytest.importorskip('chaospy')
    pairs = [(Uniform(-1, 1), cp.Uniform(-1, 1)), (Normal(0.5, 2.0), cp.Normal(0.5, 2.0)),
             (Beta(2, 3, -1, 1), cp.Beta(2, 3, -1, 1)), (Gamma(2.0, 1.5), cp.Gamma(2.0, 1.5))]
    x = np.linspace(-0.9, 0.9, 7) + 1.0  # inside every support above
    for ours, theirs in pairs:
        order = 8
        ref = cp.generate_expansion(order, theirs, normed=True)
        np.testing.assert_allclose(orthonormal_polynomials(ours, order, x), ref(x).T,
                                   rtol=1e-9, atol=1e-9)
        nodes, weights = cp.generate_quadrature(9, theirs, rule='gaussian')
        xo, wo = gauss_rule(ours, 10)
        np.testing.assert_allclose(xo, np.sort(nodes[0]), rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(wo, weights[np.argsort(nodes[0])], rtol=1e-8, atol=1e-13)


# -- bounded densities beyond Wiener-Askey -------------------------------------

def test_stieltjes_reproduces_legendre_and_jacobi():
    flat = Tabulated(-1.0, 1.0, (1.0, 1.0, 1.0))
    a1, b1 = flat.recurrence(16)
    a2, b2 = Uniform(-1, 1).recurrence(16)
    np.testing.assert_allclose(a1, a2, atol=1e-13)
    np.testing.assert_allclose(b1, b2, rtol=1e-12)
    # The discretised Stieltjes procedure on the exact beta(2, 3) pdf must give
    # the closed-form Jacobi recurrence.
    from pc_robust_ros.core.densities import _Discretised

    class BetaPdf(_Discretised):
        kind = 'beta_pdf'
        family = 'stieltjes'
        support = (-1.0, 1.0)
        params = ()

        def _pdf_raw(self, x):
            return (1 + x) * (1 - x) ** 2  # beta(2, 3) on [-1, 1]

    a3, b3 = BetaPdf().recurrence(16)
    a4, b4 = Beta(2, 3, -1, 1).recurrence(16)
    np.testing.assert_allclose(a3, a4, atol=1e-13)
    np.testing.assert_allclose(b3, b4, rtol=1e-12)


@pytest.mark.parametrize('density', [TruncatedNormal(0, 1, -2, 2), TruncatedNormal(1, 0.5, 0, 3),
                                     Tabulated(-1, 1, (0.2, 1.0, 0.5, 0.2))], ids=str)
def test_stieltjes_orthonormal_to_order_15(density):
    # Check against an independent fine quadrature of the pdf, not the discretisation.
    lo, hi = density.support
    t, w = np.polynomial.legendre.leggauss(200)
    edges = np.linspace(lo, hi, 61)
    if isinstance(density, Tabulated):
        edges = np.union1d(edges, np.linspace(lo, hi, len(density.values)))
    mid, half = 0.5 * (edges[1:] + edges[:-1]), 0.5 * np.diff(edges)
    x = (mid[:, None] + half[:, None] * t).ravel()
    wx = (half[:, None] * w).ravel() * density.pdf(x)
    assert wx.sum() == pytest.approx(1.0, abs=1e-13)
    V = orthonormal_polynomials(density, 15, x)
    G = V.T @ (wx[:, None] * V)
    assert np.abs(G - np.eye(16)).max() < 1e-12


def test_truncated_normal_moments():
    d = TruncatedNormal(0.3, 0.8, -1.0, 2.0)
    x, w = gauss_rule(d, 10)
    for k in range(1, 8):
        assert float(w @ x**k) == pytest.approx(
            st.truncnorm(-1.625, 2.125, loc=0.3, scale=0.8).moment(k), rel=1e-11)
    assert d.moment(5) == pytest.approx(float(w @ x**5), rel=1e-12)


# The densities evaluate through scipy.special and draw through numpy's generator
# (scipy.stats takes a second to import, in every node and command). scipy.stats is
# the independent reference: the same values, and the same draws from the same seed.
SCIPY_PAIRS = [
    (Uniform(-1.5, 2.0), st.uniform(-1.5, 3.5)),
    (Normal(0.3, 0.5), st.norm(0.3, 0.5)),
    (Beta(2, 3, -1, 1), st.beta(2, 3, loc=-1, scale=2)),
    (Beta(0.5, 0.7, 0, 2), st.beta(0.5, 0.7, loc=0, scale=2)),
    (Gamma(2, 1.5), st.gamma(2, scale=1.5)),
    (Gamma(0.6, 1), st.gamma(0.6)),
    (TruncatedNormal(0, 1, -2, 2), st.truncnorm(-2, 2)),
    (TruncatedNormal(1, 0.5, 2, 4), st.truncnorm(2, 6, loc=1, scale=0.5)),
    (TruncatedNormal(0, 1, -9, -7), st.truncnorm(-9, -7)),
    (TruncatedNormal(0, 1, 7, 9), st.truncnorm(7, 9)),
]


@pytest.mark.parametrize(('density', 'reference'), SCIPY_PAIRS,
                         ids=[str(d) for d, _ in SCIPY_PAIRS])
def test_values_and_draws_agree_with_scipy_stats(density, reference):
    lo, hi = density.support
    lo, hi = max(lo, reference.ppf(1e-9)), min(hi, reference.ppf(1 - 1e-9))
    x = np.linspace(lo - 0.5, hi + 0.5, 1001)
    q = np.r_[-0.1, np.linspace(0, 1, 501), 1.1]
    np.testing.assert_allclose(density.pdf(x), reference.pdf(x), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(density.cdf(x), reference.cdf(x), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(density.ppf(q), reference.ppf(q), rtol=1e-9, atol=1e-12)
    assert density.mean() == pytest.approx(reference.mean(), rel=1e-12, abs=1e-12)
    assert density.var() == pytest.approx(reference.var(), rel=1e-11)
    draws = density.sample(np.random.default_rng(7), 1000)
    expected = reference.rvs(size=1000, random_state=np.random.default_rng(7))
    np.testing.assert_allclose(draws, expected, rtol=1e-12, atol=1e-13)


def test_tabulated_cdf_ppf_and_sampling(rng):
    d = Tabulated(-1, 1, (0.2, 1.0, 0.5, 0.2))
    q = np.linspace(0, 1, 101)
    np.testing.assert_allclose(d.cdf(d.ppf(q)), q, atol=1e-12)
    s = d.sample(rng, 200_000)
    assert s.min() >= -1 and s.max() <= 1
    assert s.mean() == pytest.approx(d.mean(), abs=5e-3)


@pytest.mark.parametrize(('text', 'expected'), [
    ('uniform(-1, 1)', Uniform(-1, 1)), ('normal(0, 0.5)', Normal(0, 0.5)),
    ('beta(2, 3, -1, 1)', Beta(2, 3, -1, 1)), ('gamma(2, 1)', Gamma(2, 1)),
    ('truncated_normal(0, 1, -2, 2)', TruncatedNormal(0, 1, -2, 2)),
    ('tabulated(-1, 1, 0.2, 1, 0.2)', Tabulated(-1, 1, (0.2, 1.0, 0.2))),
])
def test_parse_density(text, expected):
    assert parse_density(text) == expected
    assert parse_density(expected.spec()) == expected


@pytest.mark.parametrize(('text', 'fragment'), [
    ('uniform(1, -1)', 'finite a < b'),
    ('normal(0, -1)', 'sigma > 0'),
    ('normal(0)', 'takes 2 arguments'),
    ('cauchy(0, 1)', "unknown density 'cauchy'"),
    ('uniform(-1, x)', "'x' is not a number"),
    ('uniform', 'cannot read density'),
    ('beta(0, 1, 0, 1)', 'alpha > 0'),
    ('tabulated(-1, 1, 1)', 'at least two pdf values'),
    ('tabulated(-1, 1, -1, 1)', 'non-negative'),
    ('truncated_normal(0, 1, 10, 11)', 'no probability mass'),
])
def test_parse_density_errors(text, fragment):
    with pytest.raises(ModelError, match=fragment.replace('(', r'\(')):
        parse_density(text)
