"""Exact hull reduction, the certified region and its mass, and the scenario bound."""

import numpy as np
import pytest
from models import flat_model, two_parameter_f16
from truth import references

from pc_robust_ros.core import synthesize
from pc_robust_ros.core.errors import DesignError
from pc_robust_ros.core.problem import sample_parameters
from pc_robust_ros.core.region import hull_vertices
from pc_robust_ros.core.scenario import scenario_epsilon
from pc_robust_ros.core.verify import cost_lmi_max


@pytest.mark.parametrize(('method', 'kw'), [('pc', {'order': 5}), ('pc', {'order': 20}),
                                            ('mc', {'samples': 200, 'seed': 3})])
def test_f16_reduced_against_full(f16, method, kw):
    red = synthesize(f16, method, **kw)
    full = synthesize(f16, method, reduce=False, **kw)
    assert red.status == full.status == 'optimal'
    assert red.trace_y == pytest.approx(full.trace_y, rel=1e-7)
    assert red.blocks.count == 2 and red.blocks.hull_vertices == 2
    assert red.blocks.points == full.blocks.count == full.blocks.points
    assert full.blocks.reduced is False and red.blocks.reduced is True


def test_f16_mc_2000_reduced_is_optimal_for_all_2000_samples(f16):
    # The reduced program keeps the 2 hull vertices of 2000 samples: a relaxation, so its
    # optimum bounds the full one from above. Its answer satisfies Theorem 3's LMI at
    # every one of the 2000 samples (in P = Y^-1, K = W Y^-1, by congruence and Schur),
    # so it is feasible for the full program and the two optima are equal. (The full
    # 2000-block solve itself is bench_synthesis's f16_mc with reduced: false.)
    red = synthesize(f16, 'mc', samples=2000, seed=11)
    assert (red.blocks.points, red.blocks.hull_vertices, red.blocks.count) == (2000, 2, 2)
    assert red.status == 'optimal'
    delta = sample_parameters(f16, 2000, 11)
    K, P = np.asarray(red.K), np.asarray(red.P)
    lam = cost_lmi_max(f16, P, K, 0.0, f16.closed_loop(K, delta))
    assert lam.shape == (2000,) and lam.max() <= 1e-12


def test_tensor_grid_reduces_to_its_four_corners(f16):
    model = two_parameter_f16(f16)
    red = synthesize(model, 'pc', order=3, truncation='tensor')
    full = synthesize(model, 'pc', order=3, truncation='tensor', reduce=False)
    assert red.blocks.points == 16 and red.blocks.hull_vertices == 4
    assert red.trace_y == pytest.approx(full.trace_y, rel=1e-7)
    # The box spanned by the extreme Gauss nodes; its mass is the product of intervals.
    assert red.certified_region.kind == 'box' and red.certified_region.mass_method == 'exact'
    lam = references()['f16']['pc_certified_mass']['orders'][3]  # largest 4-point node
    assert red.certified_mass == pytest.approx(lam * lam, rel=1e-12)


def test_mc_in_two_dimensions_reduces_to_the_hull(f16):
    model = two_parameter_f16(f16)
    red = synthesize(model, 'mc', samples=300, seed=2)
    full = synthesize(model, 'mc', samples=300, seed=2, reduce=False, verify=False,
                      worst_case_reference=False)
    idx, _ = hull_vertices(sample_parameters(model, 300, 2))
    assert red.blocks.hull_vertices == idx.size < 30
    assert red.trace_y == pytest.approx(full.trace_y, rel=1e-7)
    assert red.certified_region.kind == 'hull' and 'sample' in \
        red.certified_region.mass_method
    assert 0.9 < red.certified_mass < 1.0


@pytest.mark.parametrize(('order', 'lam'), [
    (o, references()['f16']['pc_certified_mass']['orders'][o]) for o in (1, 5, 20)])
def test_certified_mass_of_pc_is_the_extreme_node(f16, order, lam):
    r = synthesize(f16, 'pc', order=order)
    assert r.certified_mass == pytest.approx(lam, abs=1e-5)
    assert r.certified_region.kind == 'interval'
    assert r.certified_region.bounds[0] == pytest.approx([-lam, lam], abs=1e-5)


def test_certified_mass_of_mc_is_the_sample_range(f16):
    for S, seed in ((10, 1), (200, 0), (2000, 5)):
        r = synthesize(f16, 'mc', samples=S, seed=seed, verify=False)
        d = sample_parameters(f16, S, seed)
        assert r.certified_mass == pytest.approx((d.max() - d.min()) / 2, rel=1e-12)
        assert r.scenario_epsilon == pytest.approx(scenario_epsilon(25, S, 1e-6))


def test_scenario_epsilon():
    for S, eps in references()['scenario_epsilon']['samples'].items():
        assert scenario_epsilon(25, S, 1e-6) == pytest.approx(eps, abs=1e-5)
    assert scenario_epsilon(25, 20, 1e-6) == 1.0
    with pytest.raises(DesignError, match='scenario_beta'):
        scenario_epsilon(25, 100, 0.0)


def test_no_reduction_for_coupled_or_non_affine(f16):
    model = two_parameter_f16(f16)
    r = synthesize(model, 'pc', order=2)  # total degree, d = 2: coupled
    assert r.formulation == 'coupled' and r.blocks.reduced is False
    assert 'not applicable' in r.blocks.reduction
    # No set of Δ by a hull argument: the certificate is measured on a seeded sample.
    assert r.certified_region.kind == 'sample' and 0.0 < r.certified_mass <= 1.0
    assert 'do not commute' in r.certified_region.description
    # d and d**2 both present: the Galerkin matrices do not commute either.
    nonaff = flat_model([['-1 + 0.3*d + 0.2*d**2', '1'], ['0', '-2']], [[0.0], [1.0]],
                        np.eye(2), [[1.0]])
    r = synthesize(nonaff, 'pc', order=4)
    assert r.formulation == 'coupled' and r.blocks.reduced is False
