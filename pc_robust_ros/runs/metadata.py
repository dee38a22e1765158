"""The MCAP metadata records of a run: the model, the software versions."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

from pc_robust_ros.core.errors import ArgumentError
from pc_robust_ros.core.model import UncertainModel
from pc_robust_ros.params import parameters_of

__all__ = ['model_metadata', 'versions_metadata', 'check_metadata', 'as_str']


def as_str(value: Any) -> str:
    """Return a metadata value: a str as it is, anything else as JSON."""
    return value if isinstance(value, str) else json.dumps(value, sort_keys=True, default=str)


def model_metadata(model: UncertainModel) -> dict[str, str]:
    """Return a model as an MCAP metadata record: its hash, sizes and flat parameters.

    Values that are not strings are JSON (``model.A`` is a JSON list of entries).
    """
    out = {'hash': model.hash, 'n': str(model.n), 'm': str(model.m), 'd': str(model.d)}
    out.update({k: as_str(v) for k, v in parameters_of(model).items()})
    return out


def versions_metadata() -> dict[str, str]:
    """Return the versions of Python and of the packages a run depends on."""
    import platform
    from importlib import metadata as md

    out = {'python': platform.python_version()}
    for dist in ('pc_robust_ros', 'numpy', 'scipy', 'mcap', 'mcap-ros2-support'):
        try:
            out[dist] = md.version(dist)
        except md.PackageNotFoundError:
            out[dist] = 'not installed'
    return out


def check_metadata(name: Any, data: Any) -> dict[str, str]:
    """Return a metadata record as str -> str, or raise ArgumentError naming the bad key."""
    if not isinstance(name, str) or not name:
        raise ArgumentError(f'metadata name must be a non-empty str, got {name!r}')
    if not isinstance(data, Mapping):
        raise ArgumentError(f'metadata[{name!r}] must be a mapping of str to str, '
                            f'got {type(data).__name__}')
    out = {}
    for k, v in data.items():
        if not isinstance(k, str):
            raise ArgumentError(f'metadata[{name!r}] keys must be str, got {k!r}')
        out[k] = as_str(v)
    return out
