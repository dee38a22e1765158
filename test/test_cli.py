"""The pc-robust command line, run as a user runs it: a separate process."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from truth import references

BIN = Path(sys.prefix) / 'bin' / 'pc-robust'
SUBCOMMANDS = ['model', 'synthesize', 'analyze', 'compare', 'figure', 'replay', 'demo']


def run(*args, check=False):
    return subprocess.run([str(BIN), *args], capture_output=True, text=True, timeout=300,
                          check=check, env=os.environ.copy())


@pytest.mark.parametrize('sub', SUBCOMMANDS)
def test_help_on_every_subcommand(sub):
    r = run(sub, '--help')
    assert r.returncode == 0 and 'usage: pc-robust ' + sub in r.stdout


def test_model_json(f16_yaml):
    r = run('model', '--params', str(f16_yaml), '--order', '5', '--json', check=True)
    out = json.loads(r.stdout)
    assert out['basis_terms'] == 6
    assert out['Abar_shape'] == [30, 30] and out['Bbar_shape'] == [30, 12]
    assert out['Qbar_shape'] == [30, 30] and out['Rbar_shape'] == [12, 12]
    assert out['dependence'] == 'affine' and out['splits_exactly'] is True
    assert out['dense_lmi_size'] == 72 and out['split_lmi_blocks'] == 6


@pytest.mark.parametrize(('args', 'fragment'), [
    (['model', '--order', 'x'], "argument --order: order must be an integer, got 'x'"),
    (['model', '--order', '-1'], 'argument --order: order must be >= 0, got -1'),
    (['model', '--params', '/nonexistent.yaml'], 'cannot read parameter file'),
    (['model', '--truncation', 'sparse'], 'invalid choice'),
    (['nosuch'], 'invalid choice'),
    (['synthesize', '--solver', 'cvxpy:NOSUCH'],
     "solver 'cvxpy:NOSUCH': cvxpy has no SDP solver 'NOSUCH' installed here"),
])
def test_bad_input_is_one_line_and_exit_2(args, fragment):
    r = run(*args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], r.stderr


@pytest.mark.slow  # over 5 s
def test_synthesize_json_feeds_analyze(tmp_path, f16_yaml):
    r = run('synthesize', '--params', str(f16_yaml), '--order', '3', '--json', check=True)
    out = json.loads(r.stdout)
    assert out['status'] == 'optimal' and out['order'] == 3
    assert out['trace_y'] == pytest.approx(740.1519, rel=1e-6)
    gain = tmp_path / 'gain.json'
    gain.write_text(r.stdout)
    a = json.loads(run('analyze', '--params', str(f16_yaml), '--gain', str(gain), '--order',
                       '3', '--json', check=True).stdout)
    assert a['status'] == 'optimal' and a['alpha'] > 0 and a['K'] == out['K']
    # A plain matrix file works too; a wrong shape is a one-line error.
    (tmp_path / 'K.txt').write_text('\n'.join(' '.join(map(str, row)) for row in out['K']))
    assert run('analyze', '--gain', str(tmp_path / 'K.txt')).returncode == 0
    (tmp_path / 'bad.txt').write_text('1 2\n3 4\n')
    bad = run('analyze', '--gain', str(tmp_path / 'bad.txt'))
    assert bad.returncode == 2 and 'K must be 2x5 (inputs x states), got 2x2' in bad.stderr


@pytest.mark.slow  # over 5 s
def test_synthesize_methods_and_errors(f16_yaml, nodes_yaml):
    wc = json.loads(run('synthesize', '--method', 'worst_case', '--json', check=True).stdout)
    assert wc['trace_y'] == pytest.approx(references()['f16']['worst_case']['trace_y'],
                                          rel=1e-6)
    assert wc['certified_mass'] == 1.0
    mc = json.loads(run('synthesize', '--params', str(f16_yaml), '--params', str(nodes_yaml),
                        '--node', 'mc_synthesis', '--json', check=True).stdout)
    assert mc['samples'] == 200 and mc['seed'] == 0
    assert mc['scenario_epsilon'] == pytest.approx(
        references()['scenario_epsilon']['samples'][200], abs=1e-4)
    r = run('synthesize', '--theorem', '2')
    assert r.returncode == 2 and 'theorem 2 needs decay_rate > 0' in r.stderr


def test_a_resource_failure_is_one_line_and_exit_2(monkeypatch, capsys):
    import importlib
    design = importlib.import_module('pc_robust_ros.cli.design')
    cli = importlib.import_module('pc_robust_ros.cli.main')

    def out_of_memory(*args, **kwargs):
        raise MemoryError('Unable to allocate 15.8 GiB for an array with shape (200000, 10624)')

    monkeypatch.setattr(design, 'design', out_of_memory)
    assert cli.main(['synthesize', '--order', '2']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ['pc-robust synthesize: error: out of memory: Unable to allocate 15.8 GiB '
                   'for an array with shape (200000, 10624)']


def test_header_names_the_objective_solved_and_the_reference_can_be_skipped():
    r = run('synthesize', '--order', '2', '--decay-rate', '0.5', '--no-worst-case-reference',
            check=True)
    head = r.stdout.splitlines()[0]
    assert head.endswith('objective trace_p (asked: trace_y)'), head
    assert 'worst case' not in r.stdout
    j = json.loads(run('synthesize', '--order', '2', '--no-worst-case-reference', '--json',
                       check=True).stdout)
    assert j['worst_case_gap'] is None
