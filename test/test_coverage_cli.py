"""``pc-robust synthesize --coverage``, ``certify`` and ``tradeoff``, run as a user runs them."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import scipy.stats as st

BIN = Path(sys.prefix) / 'bin' / 'pc-robust'


def run(*args, check=False):
    return subprocess.run([str(BIN), *args], capture_output=True, text=True, timeout=300,
                          check=check, env=os.environ.copy())


@pytest.fixture(scope='module')
def normal_yaml(tmp_path_factory, f16_yaml):
    text = f16_yaml.read_text().replace("densities: ['uniform(-1, 1)']",
                                        "densities: ['normal(0, 0.5)']")
    assert 'normal(0, 0.5)' in text
    path = tmp_path_factory.mktemp('model') / 'f16_normal.yaml'
    path.write_text(text)
    return path


def main(capsys, *args):
    """Run pc-robust in this process (fast): return the exit code, stdout and stderr."""
    from pc_robust_ros.cli.main import main as cli

    try:
        code = cli(list(args))
    except SystemExit as exc:  # argparse: --help, usage errors
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize('sub', ['certify', 'tradeoff'])
def test_help(capsys, sub):
    code, out, _ = main(capsys, sub, '--help')
    assert code == 0 and 'usage: pc-robust ' + sub in out


def test_synthesize_coverage_json(normal_yaml):
    r = run('synthesize', '--params', str(normal_yaml), '--coverage', '0.999', '--json',
            check=True)
    out = json.loads(r.stdout)
    assert out['status'] == 'optimal' and out['method'] == 'coverage'
    (lo, hi), = out['certified_region']['bounds']
    assert st.norm(0, 0.5).cdf(hi) - st.norm(0, 0.5).cdf(lo) >= 0.999
    cov = out['coverage']
    assert cov['requested'] == 0.999 and cov['met'] and cov['certificate'] == 'vertices'
    assert out['trace_y'] > cov['central_box']['trace_y'] > cov['pc']['trace_y']


def test_synthesize_coverage_table(f16_yaml):
    r = run('synthesize', '--params', str(f16_yaml), '--coverage', '0.99', check=True)
    assert 'coverage 0.99, theorem 3, objective trace_y' in r.stdout
    assert '  coverage      asked 0.99: certified mass 0.99, met; certificate vertices' in \
        r.stdout
    assert 'face d lower at -1 (end of the support)' in r.stdout
    assert 'PC order 16 (Gauss-node box mass 0.990575' in r.stdout


@pytest.mark.parametrize(('args', 'fragment'), [
    (['synthesize', '--coverage', '1.5'], 'coverage must be <= 1, got 1.5'),
    (['synthesize', '--coverage', '0.9', '--method', 'mc'],
     'coverage 0.9 designs for a probability in place of method mc'),
    (['synthesize', '--coverage', '0.9', '--confidence', '1'], 'confidence must be <= 0.999999'),
    (['certify', '--gain', '/nonexistent.json'], 'cannot read gain file /nonexistent.json'),
    (['tradeoff', '--points', '1'], '--points must be >= 2, got 1'),
])
def test_bad_input_is_one_line_and_exit_2(capsys, args, fragment):
    code, _, err = main(capsys, *args)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], err


def test_certify_a_gain_from_a_synthesize_json(tmp_path, f16_yaml):
    r = run('synthesize', '--params', str(f16_yaml), '--order', '5', '--json', check=True)
    gain = tmp_path / 'gain.json'
    gain.write_text(r.stdout)
    r = run('certify', '--params', str(f16_yaml), '--gain', str(gain), '--cost-bound', '1500',
            '--json', check=True)
    out = json.loads(r.stdout)
    assert out['status'] == 'optimal' and out['stability']['bounds'] == [[-1.0, 1.0]]
    (lo, hi), = out['cost']['bounds']
    assert out['cost']['mass'] == pytest.approx((hi - lo) / 2, abs=1e-12)
    assert 0.7 < out['cost']['mass'] < 0.8
    r = run('certify', '--params', str(f16_yaml), '--gain', str(gain), check=True)
    assert '  stability     strict stability (x^T P x decreases): [-1, 1], probability 1' in \
        r.stdout


@pytest.mark.slow  # over 5 s
def test_tradeoff_writes_a_csv_and_a_png(tmp_path, normal_yaml):
    out = tmp_path / 'curve'
    done = run('tradeoff', '--params', str(normal_yaml), '--points', '2', '--out', str(out),
               check=True)
    assert (out / 'tradeoff.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    rows = list(csv.DictReader((out / 'tradeoff.csv').open()))
    series = {r['series'] for r in rows}
    assert series == {'coverage', 'pc', 'mc_a_priori', 'mc_wait_and_judge'}  # no worst case
    cov = [r for r in rows if r['series'] == 'coverage' and r['objective'] == 'trace_y']
    assert [float(r['epsilon_target']) for r in cov] == pytest.approx([0.3, 1e-4])
    for r in cov:
        assert float(r['mass']) >= 1 - float(r['epsilon_target'])
    mc = [r for r in rows if r['series'].startswith('mc') and r['objective'] == 'trace_y']
    assert all(float(r['epsilon']) <= float(r['epsilon_target']) for r in mc)
    png, table = out / 'tradeoff.png', out / 'tradeoff.csv'
    assert done.stdout.splitlines()[-1] == f'written: {png}, {table}'
