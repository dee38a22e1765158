"""Polynomial-chaos bases and the Galerkin projection of the model."""

import math

import numpy as np
import pytest
from models import coupled_model, flat_model
from truth import jacobi_matrix

from pc_robust_ros.core.densities import Beta, Normal, Uniform
from pc_robust_ros.core.galerkin import galerkin
from pc_robust_ros.core.pc import gauss_rule, generate_expansion, multi_indices
from pc_robust_ros.params import model_from_parameters


@pytest.mark.parametrize(('d', 'p'), [(1, 0), (1, 20), (2, 4), (3, 4), (4, 3)])
def test_truncation_sizes(d, p):
    assert multi_indices(d, p, 'total').shape == (math.comb(p + d, d), d)
    assert multi_indices(d, p, 'tensor').shape == ((p + 1) ** d, d)
    idx = multi_indices(d, p, 'total')
    assert (idx[0] == 0).all() and (np.diff(idx.sum(axis=1)) >= 0).all()


def test_multivariate_orthonormality():
    pc = generate_expansion(4, [Uniform(-1, 1), Beta(2, 3, 0, 2), Normal(0, 2)])
    assert pc.size == 35
    nodes, w = pc.quadrature(6)
    phi = pc.evaluate(nodes)
    assert np.abs(phi.T @ (w[:, None] * phi) - np.eye(35)).max() < 1e-12


def test_one_parameter_galerkin_is_the_jacobi_matrix(f16):
    pc = generate_expansion(7, f16.densities)
    gal = galerkin(f16, pc)
    np.testing.assert_allclose(gal.T[0], jacobi_matrix(f16.densities[0], 8), atol=1e-14)
    # Exact split: the blocks sit at the Gauss nodes.
    np.testing.assert_allclose(gal.block_nodes()[:, 0], gauss_rule(f16.densities[0], 8)[0],
                               atol=1e-13)


def _two_parameter_model(f16, extra_a02):
    p = dict(f16.source)
    p['model.uncertainty.names'] = ['d', 'e']
    p['model.uncertainty.densities'] = ['uniform(-1, 1)', 'beta(2, 3, -1, 1)']
    A = list(p['model.A'])
    A[2] = extra_a02
    A[7] = '0.9276*(1 + 0.4*e)'
    p['model.A'] = A
    return model_from_parameters(p)


def _brute_force_abar(model, pc, points):
    """Ā = E[Phi_n A Phi_n^T] by a quadrature far above the exact one."""
    nodes, w = pc.quadrature(points)
    phi = pc.evaluate(nodes)
    A, B = model.matrices(nodes)
    Abar = sum(wq * np.kron(np.outer(f, f), Aq) for wq, f, Aq in zip(w, phi, A, strict=True))
    Bbar = sum(wq * np.kron(np.outer(f, f), Bq) for wq, f, Bq in zip(w, phi, B, strict=True))
    return Abar, Bbar


@pytest.mark.parametrize('truncation', ['total', 'tensor'])
def test_galerkin_matches_brute_force(f16, truncation):
    # Non-affine (d**2, d*e) as well as affine terms.
    model = _two_parameter_model(f16, '-7.2748*(1 + 0.4*d + 0.1*d**2*e)')
    pc = generate_expansion(3, model.densities, truncation)
    gal = galerkin(model, pc)
    Abar, Bbar = _brute_force_abar(model, pc, 12)
    np.testing.assert_allclose(gal.Abar, Abar, atol=1e-12)
    np.testing.assert_allclose(gal.Bbar, Bbar, atol=1e-12)
    np.testing.assert_allclose(gal.Qbar, np.kron(np.eye(pc.size), model.Q))
    np.testing.assert_allclose(gal.Rbar, np.kron(np.eye(pc.size), model.R))


def test_non_polynomial_entries_project_accurately(f16):
    model = _two_parameter_model(f16, '-7.2748*exp(0.3*d)')
    pc = generate_expansion(2, model.densities)
    gal = galerkin(model, pc)
    Abar, _ = _brute_force_abar(model, pc, 60)
    np.testing.assert_allclose(gal.Abar, Abar, atol=1e-12)
    assert not model.affine and not model.structure.polynomial


def test_commutation_decides_the_split(f16):
    model = _two_parameter_model(f16, '-7.2748*(1 + 0.4*d)')
    assert model.affine
    tot = galerkin(model, generate_expansion(3, model.densities, 'total'))
    ten = galerkin(model, generate_expansion(3, model.densities, 'tensor'))
    assert tot.commutator > 0.1 and not tot.commuting and tot.block_nodes() is None
    assert ten.commuting
    grid = ten.block_nodes()
    assert grid.shape == (16, 2)
    g1, g2 = gauss_rule(Uniform(-1, 1), 4)[0], gauss_rule(Beta(2, 3, -1, 1), 4)[0]
    expected = np.array([(a, b) for a in g1 for b in g2])

    def rows(a):
        r = np.round(a, 9)
        return a[np.lexsort((r[:, 1], r[:, 0]))]

    np.testing.assert_allclose(rows(grid), rows(expected), atol=1e-12)


def test_three_parameters_of_one_density_split_on_a_tensor_basis():
    # Three affine terms with one spectrum: the generic combination that diagonalises
    # them must have simple eigenvalues (weights with w0 = w1 + w2 gave none).
    model = coupled_model(nonaffine=False, d=3)
    gal = galerkin(model, generate_expansion(2, model.densities, 'tensor'))
    g = gauss_rule(Uniform(-1, 1), 3)[0]
    nodes = gal.block_nodes()
    assert nodes.shape == (27, 3)
    np.testing.assert_allclose(np.sort(nodes[:, 0]), np.repeat(g, 9), atol=1e-12)


@pytest.mark.parametrize(('order', 'truncation', 'corners'),
                         [(6, 'total', 2), (3, 'tensor', 8)])
def test_node_directions_are_the_extreme_gauss_nodes(order, truncation, corners):
    model = (coupled_model(nonaffine=True, d=3) if corners == 8
             else flat_model([['-exp(0.3*d)']], [[1.0]], [[1.0]], [[1.0]]))
    pc = generate_expansion(order, model.densities, truncation)
    V = galerkin(model, pc).node_directions
    assert V.shape == (pc.size, corners)
    np.testing.assert_allclose(V.T @ V, np.eye(corners), atol=1e-12)
    # Each is an eigenvector of every E[Phi Phi^T d_i] at the largest Gauss node, +-.
    top = gauss_rule(Uniform(-1, 1), order + 1)[0].max()
    nodes, w = pc.quadrature(order + 2)
    phi = pc.evaluate(nodes)
    for i in range(pc.d):
        J = phi.T @ ((w * nodes[:, i])[:, None] * phi)
        values = np.einsum('ak,ab,bk->k', V, J, V)
        np.testing.assert_allclose(np.abs(values), top, atol=1e-12)
        np.testing.assert_allclose(J @ V, V * values, atol=1e-12)


def test_node_directions_need_commuting_parameter_matrices():
    model = coupled_model(nonaffine=True, d=3)
    assert galerkin(model, generate_expansion(2, model.densities, 'total')).node_directions \
        is None


def test_affine_detection(f16):
    s = f16.structure
    assert f16.affine and [t.label for t in s.terms] == ['d']
    np.testing.assert_allclose(s.terms[0].A[0, 2], -7.2748 * 0.4)
    np.testing.assert_allclose(s.terms[0].A[1, 2], 0.9276 * 0.4)
    assert all(affine_entry(f16, i, j) for i in range(f16.n) for j in range(f16.n))
    model = _two_parameter_model(f16, '-7.2748*(1 + 0.4*d**2)')
    assert not model.affine
    assert not affine_entry(model, 0, 2) and affine_entry(model, 1, 2)


def affine_entry(model, i, j):
    """Whether A[i, j] is affine in Δ: every dependence term that touches it has degree 1."""
    return all(t.A[i, j] == 0.0 or (t.exponents is not None and sum(t.exponents) == 1)
               for t in model.structure.terms)
