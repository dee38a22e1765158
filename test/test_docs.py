"""The README and the manual in docs/: links that resolve, and examples that run as shown."""

import re
import subprocess
import sys
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / 'README.md', *sorted((REPO / 'docs').glob('*.md'))]
LINK = re.compile(r'\]\(([^)\s]+)\)')


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to dashes."""
    text = re.sub(r'[^\w\- ]', '', heading.strip().lower())
    return text.replace(' ', '-')


def anchors(page: Path) -> set[str]:
    fence = False
    out = set()
    for line in page.read_text().splitlines():
        if line.startswith('```'):
            fence = not fence
        elif not fence and line.startswith('#'):
            out.add(slug(line.lstrip('#')))
    return out


def code_block(page: Path, marker: str, lang: str = 'python') -> str:
    """Return the first ``lang`` block of ``page`` that contains ``marker``."""
    blocks = re.findall(rf'```{lang}\n(.*?)```', page.read_text(), flags=re.S)
    return next(b for b in blocks if marker in b)


@pytest.mark.parametrize('page', PAGES, ids=[p.name for p in PAGES])
def test_every_relative_link_resolves(page):
    for target in LINK.findall(page.read_text()):
        if target.startswith(('http://', 'https://', 'mailto:')):
            continue
        path, _, anchor = target.partition('#')
        dest = (page.parent / path).resolve() if path else page
        assert dest.exists(), f'{page.name}: {target}: no such file'
        if anchor and dest.suffix == '.md':
            assert anchor in anchors(dest), f'{page.name}: {target}: no such heading'


def test_the_readme_is_a_front_door():
    assert len((REPO / 'README.md').read_text().splitlines()) <= 250


def test_the_readmes_library_example_prints_what_it_says():
    code = code_block(REPO / 'README.md', 'pc_lqr')
    said = re.search(r'# (optimal [\d.]+ [\d.]+)', code).group(1)
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         cwd=REPO / 'test', check=True).stdout
    assert out.strip() == said


def test_the_readmes_log_reader_reads_a_simulator_run(tmp_path, f16):
    from test_compare import write_sim_run

    from pc_robust_ros.core import synthesize
    from pc_robust_ros.runs import RunReader

    rng = np.random.default_rng(3)
    deltas = rng.uniform(-1, 1, size=(20, 1))
    x0 = rng.normal(size=(20, f16.n))
    pc = synthesize(f16, 'pc', order=5, worst_case_reference=False)
    run, _ = write_sim_run(tmp_path, f16, pc.K, deltas, x0, report=pc.to_dict(), steps=50,
                           dt=0.05)
    script = tmp_path / 'read_run.py'
    script.write_text(code_block(REPO / 'README.md', 'rosbags.rosbag2'))
    out = subprocess.run([sys.executable, str(script), str(run)], capture_output=True,
                         text=True, check=True).stdout.splitlines()
    with RunReader(run) as reader:
        ms = reader.series('/f16_sim/mean_square').values
        assert out[0] == (f'{reader.message_count} messages: '
                          + ', '.join(sorted(reader.topics)))
    assert out[1] == (f'E|x|^2: {ms[0]:.4g} at the first step, {ms[-1]:.4g} at the last '
                      f'({len(ms)} steps)')


def test_the_readmes_coverage_session_is_what_the_command_prints(capsys, monkeypatch):
    from pc_robust_ros.cli.main import main

    block = code_block(REPO / 'README.md', '--coverage 0.999', lang='console')
    command, *shown = block.splitlines()
    argv = command.split()[2:]  # '$ .venv/bin/pc-robust synthesize ...'
    monkeypatch.chdir(REPO)
    assert main(argv) == 0
    printed = capsys.readouterr().out.splitlines()
    for line in shown:
        if '(...)' in line:  # cut in the README: the start and the end are the command's
            head, *_, tail = line.split('(...)')
            assert any(same_text(p[:len(head)], head) and p.endswith(tail)
                       for p in printed), line
        elif not line.lstrip().startswith('solve '):  # the time varies
            assert any(same_text(p, line) for p in printed), line


NUMBER = re.compile(r'-?\d+\.\d+(?:e[-+]?\d+)?')


def same_text(printed: str, shown: str) -> bool:
    """Return True when two lines have the same words and numbers within one unit of the
    shown number's last digit: a box-search bound near a rounding edge (-1.7435251 here,
    -1.7435249 on another machine) prints either way at 6 digits."""
    if NUMBER.sub('#', printed) != NUMBER.sub('#', shown):
        return False
    for p, q in zip(NUMBER.findall(printed), NUMBER.findall(shown), strict=True):
        unit = 10.0 ** Decimal(q).as_tuple().exponent  # of the shown number's last digit
        if abs(float(p) - float(q)) > unit * 1.0000001:
            return False
    return True
