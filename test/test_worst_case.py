"""The worst-case (vertex) design, PC and MC converging to it, and densities beyond Wiener-Askey."""

import numpy as np
import pytest
from models import flat_model
from truth import references

from pc_robust_ros.core import SynthesisError, synthesize
from pc_robust_ros.params import model_from_parameters

WC = references()['f16']['worst_case']


def test_f16_worst_case_reference(f16):
    r = synthesize(f16, 'worst_case')
    assert r.status == 'optimal' and r.solver == 'clarabel'
    assert r.trace_y == pytest.approx(WC['trace_y'], rel=1e-6)
    assert r.p_norm == pytest.approx(WC['p_norm'], rel=1e-3)
    assert r.blocks.count == 2 and r.blocks.points == 2
    # The LMI holds on a dense grid of the whole support [-1, 1].
    v = r.verification
    assert v.verification_set.startswith('grid of 2001 points on [-1, 1]')
    assert v.lmi_max_eig_on_set <= 1e-7 and v.lmi_holds_fraction == 1.0
    assert v.max_real_eig == pytest.approx(WC['max_real_eig'], abs=2e-5)
    assert r.certified_region.kind == 'box' and r.certified_mass == 1.0
    assert r.worst_case_gap is None  # it is the reference


def test_pc_and_mc_are_never_more_conservative_than_the_worst_case(f16):
    wc = synthesize(f16, 'worst_case').trace_y
    for order in range(1, 21):
        r = synthesize(f16, 'pc', order=order, verify=False)
        assert r.trace_y >= wc - 1e-9 * abs(wc), order
        assert r.worst_case_gap == pytest.approx((r.trace_y - wc) / wc, rel=1e-6, abs=1e-12)
    for S in (5, 50, 500):
        for seed in range(4):
            r = synthesize(f16, 'mc', samples=S, seed=seed, verify=False)
            assert r.trace_y >= wc - 1e-9 * abs(wc), (S, seed)
            assert r.worst_case_gap >= -1e-9


def test_pc_order_20_is_within_0p1_percent_of_the_worst_case(f16):
    r = synthesize(f16, 'pc', order=20)
    assert 0 <= r.worst_case_gap < 1e-3


def test_unbounded_density_is_refused_by_name(f16):
    p = dict(f16.source)
    p['model.uncertainty.densities'] = ['normal(0, 0.5)']
    with pytest.raises(SynthesisError, match="parameter 'd' ~ normal\\(0, 0.5\\) is unbounded"):
        synthesize(model_from_parameters(p), 'worst_case')


def test_non_affine_worst_case_is_a_grid_not_a_proof():
    model = flat_model([['0.5*d**2 - 1', '1'], ['0', '-2']], [[0.0], [1.0]], np.eye(2), [[1.0]])
    r = synthesize(model, 'worst_case')
    assert r.status == 'optimal' and r.blocks.points == 401
    assert 'grid' in r.reason and 'not proven' in r.reason
    # What the grid design certifies is measured on a seeded sample of plants.
    assert r.certified_region.kind == 'sample' and 'not affine' in \
        r.certified_region.description


def test_truncated_normal_gives_a_converging_pc_design(f16):
    # With N(0, 1) the Hermite nodes spread (docs/numerics.md §5) and the design keeps getting
    # more conservative; truncated to [-1, 1] it converges to the worst case.
    p = dict(f16.source)
    p['model.uncertainty.densities'] = ['truncated_normal(0, 1, -1, 1)']
    model = model_from_parameters(p)
    wc = synthesize(model, 'worst_case').trace_y
    ys = [synthesize(model, 'pc', order=o, verify=False).trace_y for o in (1, 5, 10, 20)]
    assert all(np.diff(ys) < 0) and ys[-1] >= wc - 1e-9 * wc
    assert (ys[-1] - wc) / wc < 2e-3
    assert wc == pytest.approx(WC['trace_y'], rel=1e-6)  # same support box as U[-1, 1]
