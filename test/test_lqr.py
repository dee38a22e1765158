"""The verbs on arrays: from_arrays, pc_lqr, mc_lqr, worst_case_lqr, ems_decay_rate."""

import numpy as np
import pytest
import scipy.linalg as sla
from truth import f16_pc, references

from pc_robust_ros.core import (
    ModelError,
    PcRobustError,
    UncertainModel,
    ems_decay_rate,
    mc_lqr,
    pc_lqr,
    synthesize,
    worst_case_lqr,
)
from pc_robust_ros.core.errors import ArgumentError

F16 = references()['f16']['matrices']


@pytest.fixture(scope='module')
def f16_arrays():
    """The F-16 of the paper built from its matrices (not from the model file)."""
    return UncertainModel.from_arrays([F16['A0'], F16['A1']], [F16['B']], F16['Q'], F16['R'],
                                      ['uniform(-1, 1)'],
                                      states=['V', 'alpha', 'q', 'theta', 'T'],
                                      inputs=['delta_e', 'delta_th'])


def test_from_arrays_is_the_model_file(f16_arrays, f16):
    for M, N in ((f16_arrays.structure.A0, f16.structure.A0),
                 (f16_arrays.structure.terms[0].A, f16.structure.terms[0].A),
                 (f16_arrays.structure.B0, f16.structure.B0), (f16_arrays.Q, f16.Q),
                 (f16_arrays.R, f16.R)):
        np.testing.assert_allclose(M, N, rtol=1e-15, atol=0)
    assert f16_arrays.affine and f16_arrays.names == ('d',)
    assert [t.label for t in f16_arrays.structure.terms] == ['d']


def test_pc_lqr_on_arrays_gives_the_reference(f16_arrays, f16):
    r = pc_lqr(f16_arrays, order=5)
    tr, pn = f16_pc(5)
    assert r.ok and r.trace_y == pytest.approx(tr, rel=1e-6)
    assert round(r.trace_y, 4) == 733.0808
    assert r.p_norm == pytest.approx(pn, rel=1e-3)
    same = synthesize(f16, 'pc', order=5)
    assert r.trace_y == pytest.approx(same.trace_y, rel=1e-12)


def test_the_sign_convention_is_u_equals_k_x(f16_arrays):
    # Order 0 is the nominal LQR. scipy/python-control give K for u = -K x; ours is u = K x.
    A0, B0 = f16_arrays.nominal()
    P = sla.solve_continuous_are(A0, B0, f16_arrays.Q, f16_arrays.R)
    K_minus = np.linalg.solve(f16_arrays.R, B0.T @ P)  # python-control's lqr K
    r = pc_lqr(f16_arrays, order=0)
    assert np.linalg.norm(r.K + K_minus) <= 1e-3 * np.linalg.norm(K_minus)
    assert np.linalg.eigvals(A0 + B0 @ r.K).real.max() < 0


def test_mc_and_worst_case_verbs(f16_arrays):
    wc = worst_case_lqr(f16_arrays)
    assert wc.ok and wc.trace_y == pytest.approx(references()['f16']['worst_case']['trace_y'],
                                                 rel=1e-6)
    mc = mc_lqr(f16_arrays, samples=50, seed=3)
    same = synthesize(f16_arrays, 'mc', samples=50, seed=3)
    assert mc.ok and mc.trace_y == same.trace_y and mc.samples == 50 and mc.seed == 3
    assert mc.trace_y >= wc.trace_y - 1e-9 * wc.trace_y


def test_ems_decay_rate_certifies_the_pc_gain(f16_arrays):
    r = pc_lqr(f16_arrays, order=5)
    a = ems_decay_rate(f16_arrays, r.K, order=5)
    assert a.ok and a.alpha >= r.alpha * (1 - 1e-6)
    with pytest.raises(ArgumentError, match='K must be 2x5, got 5x2'):
        ems_decay_rate(f16_arrays, r.K.T)


def test_shorter_lists_mean_fewer_parameters_enter():
    # B depends on the first parameter only; A on both.
    m = UncertainModel.from_arrays(
        [[[0.0, 1.0], [-1.0, -0.5]], [[0.0, 0.0], [-0.2, 0.0]], [[0.0, 0.0], [0.0, -0.1]]],
        [[[0.0], [1.0]], [[0.0], [0.1]]], np.eye(2), [[1.0]],
        ['uniform(-1, 1)', 'beta(2, 2, -1, 1)'])
    assert m.names == ('d1', 'd2') and m.states == ('x1', 'x2') and m.inputs == ('u1',)
    A, B = m.matrices(np.array([[0.5, -1.0]]))
    np.testing.assert_allclose(A[0], [[0.0, 1.0], [-1.1, -0.4]])
    np.testing.assert_allclose(B[0], [[0.0], [1.05]])
    assert pc_lqr(m, order=2).ok


@pytest.mark.parametrize(('args', 'fragment'), [
    (([np.eye(2), np.eye(3)], [np.ones((2, 1))], np.eye(2), [[1.0]], ['uniform(-1, 1)']),
     'A[1] must be 2x2, got 3x3'),
    (([np.eye(2)] * 3, [np.ones((2, 1))], np.eye(2), [[1.0]], ['uniform(-1, 1)']),
     'A must list 1 to 2 matrices'),
    (([np.eye(2)], [np.ones((2, 1))], np.eye(3), [[1.0]], ['uniform(-1, 1)']),
     'Q must be 2x2, got 3x3'),
    (([np.eye(2)], [np.ones((2, 1))], np.eye(2), [[1.0]], ['uniform(1, -1)']), 'uniform'),
    (([np.eye(2)], [np.ones((2, 1))], np.eye(2), [[-1.0]], ['uniform(-1, 1)']),
     'model.R must be positive definite'),
])
def test_from_arrays_errors_name_the_argument(args, fragment):
    with pytest.raises(ModelError, match=fragment.replace('[', r'\[').replace('(', r'\(')) as e:
        UncertainModel.from_arrays(*args)
    assert isinstance(e.value, PcRobustError) and isinstance(e.value, ValueError)
