"""The error base holds: every deliberate raise is typed, and the entry points catch the base.

Every error the package raises on purpose derives from ``PcRobustError``, so the
command line and the nodes catch that base alone, and a bare ``ValueError`` that
reaches them is a bug that surfaces as one. The source tree is read as text (every
module, imports inside functions included); the classes are checked on the install.
"""

from __future__ import annotations

import ast
import builtins
import importlib
import inspect
from pathlib import Path

import pytest

from pc_robust_ros.core.errors import (
    ArgumentError,
    DesignError,
    ModelError,
    PcRobustError,
    SynthesisError,
)

REPO = Path(__file__).resolve().parents[1]

#: Builtin exceptions that are not raised on purpose for bad input: the abstract method
#: (NotImplementedError), control flow, and the OSError family, which the I/O helpers
#: of the run logs raise as the operating system would (their callers name the path).
ALLOWED_BUILTINS = frozenset({
    'NotImplementedError', 'KeyboardInterrupt', 'SystemExit', 'StopIteration',
    'StopAsyncIteration', 'GeneratorExit', 'OSError', 'IsADirectoryError',
    'FileNotFoundError', 'FileExistsError', 'PermissionError',
})
FORBIDDEN_BUILTINS = frozenset(
    name for name, obj in vars(builtins).items()
    if isinstance(obj, type) and issubclass(obj, Exception)) - ALLOWED_BUILTINS

#: The error modules: they define the types (they raise none of the builtins either).
ERROR_MODULES = frozenset({'core/errors.py', 'pc_robust_ros/runs/errors.py'})

def sources() -> list[Path]:
    """Return every module of the package's source tree, core included."""
    return sorted([*(REPO / 'core').glob('*.py'), *(REPO / 'pc_robust_ros').rglob('*.py')])


def builtin_raises(text: str, filename: str = '<text>') -> list[tuple[int, str]]:
    """Return (line, name) of every ``raise`` of a forbidden builtin exception.

    A module's or class's ``__getattr__`` raises AttributeError by protocol (PEP 562).
    """
    tree = ast.parse(text, filename)
    protocol = {id(n) for f in ast.walk(tree)
                if isinstance(f, ast.FunctionDef) and f.name == '__getattr__'
                for n in ast.walk(f)}
    out = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Raise) or node.exc is None:
            continue
        exc = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
        if isinstance(exc, ast.Name) and exc.id in FORBIDDEN_BUILTINS and not (
                exc.id == 'AttributeError' and id(node) in protocol):
            out.append((node.lineno, exc.id))
    return sorted(out)


def test_the_checker_sees_builtin_raises():
    text = ('def f(x):\n'
            '    if x:\n'
            "        raise ValueError(f'x must be > 0, got {x}')\n"
            '    raise TypeError\n'
            'def g():\n'
            '    try:\n'
            '        pass\n'
            '    except ValueError as exc:\n'
            "        raise ConfigError('named') from exc\n"
            '    raise\n'
            'def h():\n'
            '    raise NotImplementedError\n'
            'def k(exc):\n'
            '    raise exc\n'
            'def m():\n'
            "    raise RuntimeError('no')\n"
            'def __getattr__(name):\n'
            '    raise AttributeError(name)\n'
            'def n():\n'
            '    raise AttributeError\n')
    assert builtin_raises(text) == [(3, 'ValueError'), (4, 'TypeError'), (16, 'RuntimeError'),
                                    (20, 'AttributeError')]


@pytest.mark.parametrize('path', sources(), ids=lambda p: str(p.relative_to(REPO)))
def test_no_deliberate_raise_of_a_builtin_exception(path):
    rel = str(path.relative_to(REPO))
    if rel in ERROR_MODULES:
        return
    found = builtin_raises(path.read_text(), rel)
    assert not found, f'{rel}: ' + ', '.join(f'line {ln}: raise {name}' for ln, name in found) \
        + ' (raise a PcRobustError subclass that names the field)'


def _modules() -> list[str]:
    out = []
    for path in sources():
        rel = path.relative_to(REPO).with_suffix('')
        parts = ('pc_robust_ros', *rel.parts) if rel.parts[0] == 'core' else rel.parts
        if parts[-1] == '__main__':
            continue  # it runs the command line when imported
        if parts[-1] == '__init__':
            parts = parts[:-1]
        out.append('.'.join(parts))
    return out


def test_every_error_class_of_the_package_derives_from_the_base():
    found = {}
    for name in _modules():
        module = importlib.import_module(name)
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if issubclass(cls, BaseException) and cls.__module__ == name:
                found[f'{name}.{cls.__name__}'] = cls
    assert len(found) >= 12, sorted(found)  # every kind, not a sample
    outside = sorted(k for k, cls in found.items() if not issubclass(cls, PcRobustError))
    assert not outside, f'errors outside the base: {outside}'
    # Each is also the builtin a caller expects: input errors are ValueError, failures of
    # a computation or of a file RuntimeError.
    neither = sorted(k for k, cls in found.items()
                     if not issubclass(cls, (ValueError, RuntimeError)) and cls is not
                     PcRobustError)
    assert not neither, neither


def test_the_kinds_of_core():
    assert issubclass(DesignError, ArgumentError) and issubclass(ArgumentError, ValueError)
    assert issubclass(ModelError, ValueError) and issubclass(SynthesisError, RuntimeError)
    for kind in (ArgumentError, DesignError, ModelError, SynthesisError):
        assert issubclass(kind, PcRobustError)


def test_the_cli_reports_ours_and_lets_a_bug_surface(monkeypatch, capsys):
    from pc_robust_ros.cli import model as cli_model
    from pc_robust_ros.cli.main import main

    def refuse(args):
        raise ModelError('model.Q must be 5x5, got 5x4')

    monkeypatch.setattr(cli_model, 'run', refuse)
    assert main(['model']) == 2
    assert capsys.readouterr().err == 'pc-robust model: error: model.Q must be 5x5, got 5x4\n'

    def bug(args):
        raise ValueError('a bug, not bad input')

    monkeypatch.setattr(cli_model, 'run', bug)
    with pytest.raises(ValueError, match='a bug, not bad input'):
        main(['model'])


def test_the_solve_worker_reports_ours_and_lets_a_bug_surface(monkeypatch, f16):
    import pc_robust_ros.core as core
    from pc_robust_ros.nodes.solve_worker import solve_job
    from pc_robust_ros.params import SYNTHESIS_SETTINGS

    settings = {s.name: s.default for s in SYNTHESIS_SETTINGS}

    def refuse(*args, **kwargs):
        raise DesignError('theorem 2 needs decay_rate > 0, or maximize_decay')

    monkeypatch.setattr(core, 'design', refuse)
    out = solve_job(f16, settings)
    assert out == {'status': 'error', 'K': None,
                   'reason': 'theorem 2 needs decay_rate > 0, or maximize_decay'}

    def bug(*args, **kwargs):
        raise ValueError('a bug, not bad input')

    monkeypatch.setattr(core, 'design', bug)
    with pytest.raises(ValueError, match='a bug'):
        solve_job(f16, settings)
