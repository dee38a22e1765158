"""The architecture, enforced: core is math, and the layers above it import only downward.

Layers, lowest first (``core`` is installed as ``pc_robust_ros.core``):

    core < params < runs < analysis < sweep < report < nodes < cli

A module may import its own layer's modules and any layer below; never one above.
Every module of the source tree is checked, imports inside functions included, and so
are package imports of a layer (``from pc_robust_ros import cli``) and ``importlib``
loads of a module named by a string. Inside ``core`` the imports form a DAG: a cycle
hidden by a lazy import means a piece sits in the wrong module.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LAYERS = ['core', 'params', 'runs', 'analysis', 'sweep', 'report', 'nodes', 'cli']
RANK = {name: i for i, name in enumerate(LAYERS)}
ROS = {'rclpy', 'rcl_interfaces', 'std_msgs', 'std_srvs', 'diagnostic_msgs',
       'builtin_interfaces', 'launch', 'launch_ros'}
# ament_index_python only locates the installed share directory (params.share): no ROS graph.
#: Third-party modules each layer may not import (beyond what a lower layer forbids).
FORBIDDEN = {
    'core': ROS | {'yaml', 'matplotlib', 'mcap', 'mcap_ros2', 'dask', 'argparse', 'csv'},
    'params': ROS | {'matplotlib', 'mcap', 'mcap_ros2', 'dask', 'argparse'},
    'runs': ROS | {'matplotlib', 'dask', 'argparse'},
    'analysis': ROS | {'matplotlib', 'dask', 'argparse'},
    'sweep': ROS | {'matplotlib', 'argparse'},
    'report': ROS | {'dask', 'argparse'},
    'nodes': {'matplotlib', 'dask', 'argparse'},
    'cli': {'matplotlib', 'dask'},
}


def modules() -> list[tuple[str, Path]]:
    """Return (dotted name, path) of every module of the package, core included."""
    out = []
    for path in sorted((REPO / 'core').glob('*.py')):
        out.append((f'pc_robust_ros.core.{path.stem}', path))
    for path in sorted((REPO / 'pc_robust_ros').rglob('*.py')):
        parts = path.relative_to(REPO).with_suffix('').parts
        out.append(('.'.join(parts), path))
    return out


def layer_of(module: str) -> str | None:
    """Return the layer of an internal module name, or None for the package root."""
    parts = module.split('.')
    if parts[0] != 'pc_robust_ros' or len(parts) < 2 or parts[1] == '__init__':
        return None
    if parts[1] not in RANK:
        raise AssertionError(f'{module} is in no layer; add it to LAYERS in setup.py and here')
    return parts[1]


#: Calls that load a module named by their first argument.
LOADERS = {'import_module', '__import__'}


def _type_checking_only(tree: ast.AST) -> set[int]:
    """Return the ids of the import nodes under ``if TYPE_CHECKING:`` (types, not code)."""
    out: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and ast.unparse(node.test).endswith('TYPE_CHECKING'):
            out |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return out


def imports(module: str, path: Path, *, typing: bool = True
            ) -> list[tuple[int, str, bool]]:
    """Return (line, absolute module, lazy) for every import of a file.

    ``lazy``: the import runs inside a function. With ``typing`` False, the imports
    under ``if TYPE_CHECKING:`` are left out (they are never executed).
    """
    tree = ast.parse(path.read_text(), str(path))
    package = module.split('.')
    if package[-1] == '__init__' or path.name != '__init__.py':
        package = package[:-1]  # a module's package (that of an __init__ is itself)
    skip = set() if typing else _type_checking_only(tree)
    lazy = {id(n) for f in ast.walk(tree)
            if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
            for n in ast.walk(f)}
    out = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        where = (node.lineno if hasattr(node, 'lineno') else 0), id(node) in lazy
        if isinstance(node, ast.Import):
            out.extend((where[0], a.name, where[1]) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                target = '.'.join(base + ([node.module] if node.module else []))
                if node.module is None:  # from . import a, b: each a submodule
                    out.extend((where[0], f'{target}.{a.name}', where[1]) for a in node.names)
                    continue
            else:
                target = node.module or ''
            if target == 'pc_robust_ros':
                # from pc_robust_ros import cli: a layer imported as a package attribute.
                names = [a.name for a in node.names if a.name in RANK]
                out.extend((where[0], f'{target}.{n}', where[1]) for n in names)
                if len(names) == len(node.names):
                    continue
            out.append((where[0], target, where[1]))
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', '')
            if name in LOADERS:
                target = node.args[0].value
                if target.startswith('.'):
                    level = len(target) - len(target.lstrip('.'))
                    rest = target.lstrip('.')
                    target = '.'.join(package[:len(package) - level + 1] + ([rest] if rest
                                                                             else []))
                out.append((where[0], target, where[1]))
    return out


MODULES = modules()


def test_every_layer_is_a_package_of_the_install():
    from setup_names import layers

    assert layers() == LAYERS[1:]
    for name in LAYERS[1:]:
        assert (REPO / 'pc_robust_ros' / name / '__init__.py').is_file()
    assert len(MODULES) > 60  # every module, not a sample


@pytest.mark.parametrize(('module', 'path'), MODULES, ids=[m for m, _ in MODULES])
def test_imports_go_downward(module, path):
    own = layer_of(module)
    bad = []
    for line, target, _ in imports(module, path):
        top = target.split('.')[0]
        if top == 'pc_robust_ros':
            other = layer_of(target)
            if own is None:
                if other is not None:
                    bad.append(f'line {line}: the package root imports {target}')
            elif other is not None and RANK[other] > RANK[own]:
                bad.append(f'line {line}: {own} imports {target} (layer {other} is above it)')
        elif own is not None and top in FORBIDDEN[own]:
            bad.append(f'line {line}: {own} imports {top}')
    assert not bad, f'{path.relative_to(REPO)}: ' + '; '.join(bad)


def test_the_checker_sees_relative_and_lazy_imports(tmp_path):
    f = tmp_path / 'x.py'
    f.write_text('from ..report import tables\n\n\ndef g():\n    import rclpy\n'
                 'from . import plots\n')
    found = sorted((t, lazy) for _, t, lazy in imports('pc_robust_ros.nodes.x', f))
    assert found == [('pc_robust_ros.nodes.plots', False), ('pc_robust_ros.report', False),
                     ('rclpy', True)]


def test_the_checker_sees_package_imports_and_importlib_loads(tmp_path):
    f = tmp_path / 'x.py'
    f.write_text('import importlib\nfrom importlib import import_module\n'
                 'from pc_robust_ros import __version__, cli\n'
                 'from pc_robust_ros import __version__ as v\n\n\n'
                 'def g(name):\n'
                 "    importlib.import_module('pc_robust_ros.sweep.specs')\n"
                 "    import_module('..report.figure', __package__)\n"
                 "    __import__('matplotlib.pyplot')\n"
                 "    importlib.import_module(f'{name}.msg')  # not a literal: unknown\n")
    found = sorted(t for _, t, _ in imports('pc_robust_ros.params.x', f))
    assert found == ['importlib', 'importlib', 'matplotlib.pyplot', 'pc_robust_ros',
                     'pc_robust_ros', 'pc_robust_ros.cli', 'pc_robust_ros.report.figure',
                     'pc_robust_ros.sweep.specs']
    bad = [t for _, t, _ in imports('pc_robust_ros.params.x', f)
           if layer_of(t) is not None and RANK[layer_of(t)] > RANK['params']]
    assert sorted(bad) == ['pc_robust_ros.cli', 'pc_robust_ros.report.figure',
                           'pc_robust_ros.sweep.specs']


def core_graph() -> dict[str, set[str]]:
    """Return core's import graph: module -> the core modules it imports (lazily too)."""
    graph: dict[str, set[str]] = {}
    for module, path in MODULES:
        if not module.startswith('pc_robust_ros.core.'):
            continue
        name = module.rsplit('.', 1)[1]
        graph[name] = set()
        for _, target, _ in imports(module, path, typing=False):
            parts = target.split('.')
            if parts[:2] == ['pc_robust_ros', 'core'] and len(parts) > 2:
                graph[name].add(parts[2])
    return graph


def cycles(graph: dict[str, set[str]]) -> list[set[str]]:
    """Return the strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[set[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1 or v in graph.get(v, ()):
                out.append(comp)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder():
    assert cycles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': {'a'}}) == [{'a', 'b', 'c'}]
    assert cycles({'a': {'b'}, 'b': set()}) == []


def test_core_is_a_dag():
    found = cycles(core_graph())
    assert not found, f'import cycles in core: {[sorted(c) for c in found]} (move the shared piece)'
    assert len(core_graph()) > 30  # every module, not a sample


def test_core_imports_no_core_module_lazily():
    lazy = []
    for module, path in MODULES:
        if module.startswith('pc_robust_ros.core.'):
            name = module.rsplit('.', 1)[1]
            lazy += [(name, line, target) for line, target, is_lazy in
                     imports(module, path, typing=False)
                     if is_lazy and target.startswith('pc_robust_ros.core.')]
    assert not lazy, f'lazy imports inside core (a cycle hidden, or a piece misplaced): {lazy}'


# Every node, solve worker and command starts a Python process (a test run starts over
# 200). scipy.stats alone takes about a second to import there, and scipy.optimize with
# scipy.spatial 0.25 s: scipy.special computes what the densities and bounds need, and
# the hull, the LP and the root finders import where they are used.
def test_no_entry_point_imports_scipy_stats_optimize_or_spatial():
    entries = ['pc_robust_ros.cli.main', 'pc_robust_ros.nodes.synthesis',
               'pc_robust_ros.nodes.simulator', 'pc_robust_ros.nodes.solve_worker',
               'pc_robust_ros.nodes.replay']
    code = (f'import sys\nfor m in {entries!r}:\n    __import__(m)\n'
            f"print(sorted(m for m in sys.modules if m.split('.')[:2] in "
            f"(['scipy', 'stats'], ['scipy', 'optimize'], ['scipy', 'spatial'])))")
    out = subprocess.run([sys.executable, '-P', '-c', code], capture_output=True, text=True,
                         check=True, timeout=120)
    assert out.stdout.strip() == '[]'
