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
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('AMENT_PREFIX_PATH', str(PREFIX))
os.environ.setdefault('MPLBACKEND', 'Agg')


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
