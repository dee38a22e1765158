"""The tables setup.py declares (executables, layers), read without running setup.py."""

import ast
from pathlib import Path


def _table(name):
    tree = ast.parse((Path(__file__).resolve().parents[1] / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and getattr(node.targets[0], 'id', '') == name:
            return ast.literal_eval(node.value)
    raise AssertionError(f'setup.py has no {name} table')


def executables():
    """Return the names of the EXECUTABLES table of setup.py."""
    return list(_table('EXECUTABLES'))


def layers():
    """Return the LAYERS of setup.py, lowest first."""
    return list(_table('LAYERS'))
