"""Results are types end to end: every result round-trips through JSON exactly.

``to_dict -> JSON -> from_dict -> to_dict`` gives the same JSON text (key order
included) and equal arrays, for every method the package has. Reports logged by an
older version, or published by another tool, read (their missing keys as None) and
write back unchanged; a value of the wrong type is refused, naming its key.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from pc_robust_ros.core import SynthesisResult, analyze, coverage_lqr, synthesize
from pc_robust_ros.core.errors import ResultError
from pc_robust_ros.core.names import Certificate, Lmi, Method, Status
from pc_robust_ros.core.result import RESULT_KEYS
from pc_robust_ros.core.result_parts import Blocks, CertifiedRegion, Coverage, Verification
from pc_robust_ros.runs.report import GainModel, SynthesisReport

T = 0.4


@pytest.fixture(scope='module')
def results(f16):
    """One result of each kind: every method, an analysis in both times, failures."""
    pc = synthesize(f16, 'pc', order=5)
    pcd = synthesize(f16, 'pc', order=2, sample_time=T, worst_case_reference=False)
    return {
        'pc': pc,
        'mc': synthesize(f16, 'mc', samples=40, seed=3),
        'worst_case': synthesize(f16, 'worst_case'),
        'coverage': coverage_lqr(f16, 0.99),
        'pc_lower_bound': synthesize(f16, 'pc_lower_bound', order=2, sample_time=T),
        'discrete_pc': pcd,
        'discrete_mc': synthesize(f16, 'mc', samples=5, seed=1, sample_time=T,
                                  worst_case_reference=False),
        'analysis': analyze(f16, pc.K, 'pc', order=5),
        'discrete_analysis': analyze(f16, pcd.K, 'pc', order=2, sample_time=T),
        'failed': synthesize(f16, 'pc', order=3, decay_rate=100.0),
        'infeasible': analyze(f16, np.zeros((f16.m, f16.n)), 'pc', order=3),
        'error': SynthesisResult.error('worst_case needs bounded support'),
    }


def _json(d):
    return json.dumps(d, allow_nan=False)


@pytest.mark.parametrize('kind', ['pc', 'mc', 'worst_case', 'coverage', 'pc_lower_bound',
                                  'discrete_pc', 'discrete_mc', 'analysis',
                                  'discrete_analysis', 'failed', 'infeasible', 'error'])
def test_every_result_round_trips_exactly(results, kind):
    r = results[kind]
    text = _json(r.to_dict())
    back = SynthesisResult.from_dict(json.loads(text))
    assert _json(back.to_dict()) == text
    for name in ('K', 'P', 'Y', 'W'):
        a, b = getattr(r, name), getattr(back, name)
        assert (a is None) == (b is None), name
        if a is not None:
            assert b.dtype == np.float64 and np.array_equal(a, b), name
    assert back.ok == r.ok and back.status is r.status and back.rho == r.rho
    assert isinstance(back.verification, Verification) and isinstance(back.blocks, Blocks)
    assert isinstance(back.certified_region, CertifiedRegion)


def test_the_kinds_cover_what_they_claim(results):
    assert [results[k].status for k in ('pc', 'failed', 'infeasible', 'error')] == [
        Status.OPTIMAL, Status.FAILED, Status.INFEASIBLE, Status.ERROR]
    assert results['coverage'].method is Method.COVERAGE
    assert results['coverage'].coverage.certificate is Certificate.VERTICES
    assert results['mc'].scenario.a_priori_epsilon == results['mc'].scenario_epsilon
    assert results['discrete_pc'].sample_time == T and results['discrete_pc'].rho < 1
    assert results['analysis'].verification.bisection_solves > 0
    assert results['pc_lower_bound'].verification.lower_bound_trace_p > 0
    assert results['pc'].verification.lmi is Lmi.COST


def test_a_result_made_in_code_writes_the_documented_keys(results):
    for kind in ('pc', 'coverage', 'failed', 'infeasible'):
        assert tuple(results[kind].to_dict()) == RESULT_KEYS
    # A design that raised before it was posed says only that.
    assert results['error'].to_dict() == {'status': 'error', 'K': None,
                                          'reason': 'worst_case needs bounded support'}
    assert tuple(results['error'].to_dict()) == ('status', 'reason', 'K')
    # A failure has empty parts: {} as before, and they read as empty.
    fail = results['failed'].to_dict()
    assert fail['certified_region'] == {} and fail['verification'] == {}
    assert not results['failed'].certified_region and results['failed'].K is None


def test_the_parts_are_typed(results):
    r = results['coverage']
    assert r.certified_region.bounds == ((-1.0, pytest.approx(0.98, abs=1e-9)),)
    lower, upper = r.coverage.face_costs
    assert lower.face == 'lower' and upper.face == 'upper' and lower.at_support_end
    assert r.coverage.central_box.mass == pytest.approx(0.99)
    assert r.blocks.count == 2 and r.blocks.shared == {'cost': 12, 'Y >= 0': 5}


def test_an_older_report_reads_and_writes_back_unchanged(results):
    """A report logged before sample_time, rho, scenario and coverage existed."""
    old = {k: v for k, v in results['pc'].to_dict().items()
           if k not in ('scenario', 'sample_time', 'rho', 'coverage')}
    old['verification'] = {'max_real_eig': -0.11, 'robustly_stable': True, 'retired': [1, 2]}
    r = SynthesisResult.from_dict(old)
    assert r.sample_time is None and r.rho is None and r.coverage is None
    assert r.verification.robustly_stable is True and r.verification.expected_cost is None
    assert r.verification.extra == {'retired': [1, 2]}
    assert _json(r.to_dict()) == _json(old)


def test_a_partial_report_reads_with_its_missing_keys_as_none():
    r = SynthesisResult.from_dict({'method': 'pc', 'order': 5, 'K': [[1.0, 2.0]]})
    assert r.method is Method.PC and r.order == 5 and r.status is None
    assert r.K.shape == (1, 2) and r.P is None and r.blocks.count is None
    assert r.to_dict() == {'method': 'pc', 'order': 5, 'K': [[1.0, 2.0]]}


@pytest.mark.parametrize(('change', 'message'), [
    ({'K': 'abc'}, "K must be a matrix (a list of rows of numbers) or null, got 'abc'"),
    ({'K': [1.0, 2.0]}, 'K must be a matrix (a list of rows of numbers) or null, got [1.0, 2.0]'),
    ({'status': 'done'}, 'status must be one of optimal, infeasible, unbounded, inaccurate, '
                         "failed, error or null, got 'done'"),
    ({'sample_time': '0.4'}, "sample_time must be a number or null, got '0.4'"),
    ({'order': True}, 'order must be an integer or null, got True'),
    ({'verification': {'expected_cost': 'x'}},
     "verification.expected_cost must be a number or null, got 'x'"),
    ({'certified_region': {'bounds': [[0, 'b']]}},
     "certified_region.bounds[0][1] must be a number or null, got 'b'"),
    ({'coverage': {'face_costs': [{'tail_mass': []}]}},
     'coverage.face_costs[0].tail_mass must be a number or null, got []'),
    ({'blocks': [1]}, 'blocks must be an object, got [1]'),
    ({'verification': None}, 'verification must be an object, got None'),
    ({'scenario': 3}, 'scenario must be an object or null, got 3'),
])
def test_a_value_of_the_wrong_type_is_refused_by_name(results, change, message):
    d = {**results['pc'].to_dict(), **change}
    with pytest.raises(ResultError) as err:
        SynthesisResult.from_dict(d)
    assert str(err.value) == message
    assert isinstance(err.value, ValueError)


def test_the_node_report_round_trips_with_its_own_keys(results):
    r = results['pc']
    published = SynthesisReport.of(
        r, parameters={'method': 'pc', 'order': 5}, model_hash='618388350978fb7d',
        node='/pc_synthesis', wall_time_s=0.25, gain_published=True, gain_unchanged=None,
        gain_model=GainModel(model_hash='618388350978fb7d', description='F-16'))
    d = published.to_dict()
    assert tuple(d) == (*RESULT_KEYS, 'parameters', 'model_hash', 'node', 'wall_time_s',
                        'gain_published', 'gain_model')
    assert d['gain_model'] == {'model_hash': '618388350978fb7d', 'description': 'F-16'}
    back = SynthesisReport.from_dict(json.loads(_json(d)))
    assert _json(back.to_dict()) == _json(d)
    assert back.node == '/pc_synthesis' and back.gain_model.description == 'F-16'
    assert np.array_equal(back.result.K, r.K) and back.result.verification == r.verification
    # A refused solve says whether an earlier gain stays latched.
    refused = SynthesisReport.of(
        results['failed'], parameters={}, model_hash='h', node='/n', wall_time_s=0.1,
        gain_published=False, gain_unchanged=True, gain_model=None).to_dict()
    assert list(refused)[-3:] == ['gain_published', 'gain_unchanged', 'gain_model']
    assert refused['gain_model'] is None


def test_a_report_keeps_the_keys_it_does_not_name():
    d = {'K': [[1.0]], 'status': 'optimal', 'node': '/x', 'tool': {'name': 'other'}}
    rep = SynthesisReport.from_dict(d)
    assert rep.result.status is Status.OPTIMAL and rep.node == '/x'
    assert rep.extra == {'tool': {'name': 'other'}} and rep.to_dict() == d


def test_an_mc_analysis_reports_its_seed(f16, results):
    a = analyze(f16, results['pc'].K, 'mc', samples=20, seed=3)
    assert a.seed == 3


def test_parts_compare_by_value():
    a = Coverage.from_dict({'requested': 0.99, 'met': True})
    assert a == Coverage.from_dict({'requested': 0.99, 'met': True})
    assert a.to_dict() == {'requested': 0.99, 'met': True} and a.face_costs is None
