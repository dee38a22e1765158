"""Shared fixtures. Tests run against the installed package, never the source tree."""

from __future__ import annotations

import os
import random
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
PREFIX = Path(sys.prefix)

# Isolate every test run on the ROS graph: its own domain, loopback only, and the
# ament index of the venv the package is installed in.
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))
# Under pytest-xdist (`make test` runs three workers), each worker is a graph of its own:
# the nodes of its tests have the same names as the other workers'.
if os.environ.get('PYTEST_XDIST_WORKER', '').startswith('gw'):
    os.environ['ROS_DOMAIN_ID'] = str((int(os.environ['ROS_DOMAIN_ID'])
                                       + int(os.environ['PYTEST_XDIST_WORKER'][2:])) % 102)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('AMENT_PREFIX_PATH', str(PREFIX))
os.environ.setdefault('MPLBACKEND', 'Agg')


def _unlocked_versions() -> list[str]:
    """Return 'name installed (locked version)' for every pin of constraints.txt not met."""
    from importlib import metadata

    out = []
    lock = REPO / 'constraints.txt'
    for line in lock.read_text().splitlines() if lock.is_file() else []:
        name, sep, locked = line.partition('==')
        if line.startswith('#') or not sep:
            continue
        try:
            have = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
        if have != locked:
            out.append(f'{name} {have} (locked {locked})')
    return out


def pytest_report_header(config):
    """Say when the installed versions are not the ones constraints.txt records."""
    off = _unlocked_versions()
    if not off:
        return 'dependencies: the versions of constraints.txt'
    return f'dependencies not as locked in constraints.txt: {", ".join(off)}'


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    """After a failure with versions other than the lock, name them: they may be why."""
    off = _unlocked_versions()
    if exitstatus != 0 and off:
        terminalreporter.write_line(
            'note: this run used versions other than those of constraints.txt, with which '
            f'the suite passed: {", ".join(off)}. `make test` installs the locked ones; '
            '`make lock` refreshes the lock once the suite passes with the newest.')


@pytest.fixture(scope='session')
def f16_yaml() -> Path:
    """The repository's F-16 model file."""
    return REPO / 'config' / 'f16.yaml'


@pytest.fixture(scope='session')
def nodes_yaml() -> Path:
    """The repository's node settings (method, order, ... of the package's nodes)."""
    return REPO / 'config' / 'nodes.yaml'


@pytest.fixture(scope='session')
def f16(f16_yaml):
    """The F-16 model of the seed paper."""
    from pc_robust_ros.params import load_model

    return load_model(f16_yaml)


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator, passed explicitly (the global RNG is never seeded)."""
    return np.random.default_rng(20240601)


@pytest.fixture(scope='session')
def ros():
    """An initialised rclpy context for the tests that talk over ROS 2."""
    import rclpy

    rclpy.init()
    yield
    rclpy.try_shutdown()
