"""Hostile input to the command line, as a separate process: one line, exit 2, no traceback.

Each case once ended in a traceback, was accepted silently, or named nothing.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from test_parameters import hostile_files
from test_runlog import write_run

PC_ROBUST = Path(sys.prefix) / 'bin' / 'pc-robust'


def run(*args):
    return subprocess.run([str(PC_ROBUST), *map(str, args)], capture_output=True, text=True,
                          timeout=120)


def one_error_line(r, words):
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and words in lines[0], (r.returncode,
                                                                         r.stderr)


def test_hostile_model_files_are_one_line(tmp_path, f16_yaml, capsys):
    # In-process (main() as the console script calls it), one file after another: the
    # same files are refused by a running node across processes in test_parameters.py,
    # and a start of pc-robust costs a second and a half of imports.
    from pc_robust_ros.cli.main import main

    for path, words in hostile_files(tmp_path, f16_yaml):
        code = main(['model', '--params', path])
        err = capsys.readouterr().err
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and words in lines[0] and path in lines[0], err


def test_deep_yaml_and_expressions_are_one_line(tmp_path, f16_yaml):
    (tmp_path / 'brackets.yaml').write_text('[' * 10000)
    one_error_line(run('model', '--params', tmp_path / 'brackets.yaml'), 'not valid YAML')
    A = '(' * 180 + 'd' + ')' * 180 + ' + ' + 'x' * 30
    text = f16_yaml.read_text().replace("'-7.2748*(1 + 0.4*d)'", f"'{A}'")
    (tmp_path / 'deep.yaml').write_text(text)
    one_error_line(run('model', '--params', tmp_path / 'deep.yaml'),
                   'nested deeper than 50 levels')
    # A 66 KB expression is not echoed whole on its error line.
    text = f16_yaml.read_text().replace("'-7.2748*(1 + 0.4*d)'", "'" + 'd+' * 33000 + "d'")
    (tmp_path / 'long.yaml').write_text(text)
    r = run('model', '--params', tmp_path / 'long.yaml')
    one_error_line(r, 'expression of 66001 characters, longer than the limit of 2000')
    assert len(r.stderr) < 400


@pytest.mark.parametrize(('args', 'words'), [
    (['model', '--order', '5000'], 'order must be <= 60, got 5000'),
    (['synthesize', '--order', '61'], 'order must be <= 60'),
    (['synthesize', '--sample-time', 'nan'], "sample_time must be a number, got 'nan'"),
    (['synthesize', '--sample-time', '1e6'],
     'sample_time 1e+06 s is too long for this plant: the zero-order hold e^(A T) overflows'),
    (['replay', 'RUN', '--rate', 'nan'], "argument --rate: expected a finite number, got 'nan'"),
    (['replay', 'RUN', '--ack-timeout', '-5'], 'argument --ack-timeout: must be > 0, got -5'),
    (['replay', 'RUN', '--wait-for-subscribers', '-1'],
     'argument --wait-for-subscribers: must be >= 0, got -1'),
])
def test_flags_are_checked_where_they_enter(args, words):
    one_error_line(run(*args), words)


def test_reindex_names_what_is_wrong_and_leaves_nothing_behind(tmp_path):
    # metadata.yaml a directory: refused, no temporary file left.
    w, _, _ = write_run(tmp_path / 'dir')
    (w.path / 'metadata.yaml').unlink()
    (w.path / 'metadata.yaml').mkdir()
    r = run('reindex', w.path)
    one_error_line(r, 'metadata.yaml: cannot be written: ')
    assert sorted(p.name for p in w.path.iterdir()) == sorted([w.mcap_path.name,
                                                               'metadata.yaml'])
    # A wrong message_count is not "agrees": it is rewritten.
    w, _, _ = write_run(tmp_path / 'count')
    meta = w.path / 'metadata.yaml'
    doc = yaml.safe_load(meta.read_text())
    true_count = doc['rosbag2_bagfile_information']['message_count']
    doc['rosbag2_bagfile_information']['message_count'] = 5
    meta.write_text(yaml.safe_dump(doc))
    r = run('reindex', w.path)
    assert r.returncode == 0 and 'metadata.yaml written' in r.stdout, r.stdout + r.stderr
    assert yaml.safe_load(meta.read_text())['rosbag2_bagfile_information'][
        'message_count'] == true_count
    # A binary metadata.yaml is named, and repaired.
    w, _, _ = write_run(tmp_path / 'binary')
    (w.path / 'metadata.yaml').write_bytes(bytes(range(256)))
    r = run('reindex', w.path)
    assert r.returncode == 0 and 'metadata.yaml written' in r.stdout, r.stdout + r.stderr
    assert yaml.safe_load((w.path / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']['message_count'] == true_count
