"""Linters as tests: ruff with the pycodestyle, pyflakes, pydocstyle (numpy) rules."""

import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_ruff():
    ruff = shutil.which('ruff', path=str(Path(sys.prefix) / 'bin')) or shutil.which('ruff')
    assert ruff, 'ruff is not installed (pip install .[test])'
    r = subprocess.run([ruff, 'check', '--no-cache', str(REPO)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
