"""The pc-robust command line, run as a user runs it: a separate process."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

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
    (['model', '--order', 'x'], "argument --order: invalid int value: 'x'"),
    (['model', '--order', '-1'], 'order must be an integer >= 0'),
    (['model', '--params', '/nonexistent.yaml'], 'cannot read parameter file'),
    (['model', '--truncation', 'sparse'], 'invalid choice'),
    (['nosuch'], 'invalid choice'),
])
def test_bad_input_is_one_line_and_exit_2(args, fragment):
    r = run(*args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], r.stderr
