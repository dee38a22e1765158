"""The architecture, enforced: core is math, and the layers above it import only downward.

Layers, lowest first (``core`` is installed as ``pc_robust_ros.core``):

    core < params < runs < analysis < sweep < report < nodes < cli

A module may import its own layer's modules and any layer below; never one above.
Every module of the source tree is checked, imports inside functions included.
"""

from __future__ import annotations

import ast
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


def imports(module: str, path: Path) -> list[tuple[int, str]]:
    """Return (line, absolute module) for every import statement of a file."""
    tree = ast.parse(path.read_text(), str(path))
    package = module.split('.')
    if path.name != '__init__.py':
        package = package[:-1]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.extend((node.lineno, a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                target = '.'.join(base + ([node.module] if node.module else []))
                if node.module is None:  # from . import a, b: each a submodule
                    out.extend((node.lineno, f'{target}.{a.name}') for a in node.names)
                    continue
            else:
                target = node.module or ''
            out.append((node.lineno, target))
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
    for line, target in imports(module, path):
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
    found = sorted(t for _, t in imports('pc_robust_ros.nodes.x', f))
    assert found == ['pc_robust_ros.nodes.plots', 'pc_robust_ros.report', 'rclpy']
