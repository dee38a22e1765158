"""The executables setup.py declares, read without running setup.py."""

import ast
from pathlib import Path


def executables():
    """Return the names of the EXECUTABLES table of setup.py."""
    tree = ast.parse((Path(__file__).resolve().parents[1] / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and getattr(node.targets[0], 'id', '') == 'EXECUTABLES':
            return list(ast.literal_eval(node.value))
    raise AssertionError('setup.py has no EXECUTABLES table')
