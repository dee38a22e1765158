"""ROS 2 parameter YAML, read as a node reads it: sections, flat dotted names, ROS types.

A parameter file maps node names (or the wildcard ``/**``) to a ``ros__parameters:``
map. Nested maps become dotted names (``model.uncertainty.names``); values follow
ROS typing rules: lists are homogeneous (all strings, all doubles, ...), a plain
``1e2`` is a double, quoted scalars are strings.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from pc_robust_ros.core.errors import PcRobustError

__all__ = ['ConfigError', 'WILDCARD', 'read_parameters']

WILDCARD = '/**'


class ConfigError(PcRobustError, ValueError):
    """A model file or parameter set that is malformed; the message names the key."""


class _RosLoader(yaml.SafeLoader):
    """YAML loader that types plain scalars as ROS does (``1e2`` is a double)."""


# PyYAML follows YAML 1.1, where ``1.0e2`` (no exponent sign) is a string; ROS's
# parser reads it as a double. Quoted scalars stay strings, as in ROS.
_RosLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:\d+\.\d*|\.\d+|\d+)[eE][-+]?\d+$|^[-+]?(?:\d+\.\d*|\.\d+)$'),
    list('-+0123456789.'),
)


def _ros_type(key: str, value: Any) -> str:
    """Return the ROS parameter type of a YAML value, enforcing ROS's rules."""
    if value is None:
        raise ConfigError(f'{key}: has no value')
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, int):
        return 'integer'
    if isinstance(value, float):
        return 'double'
    if isinstance(value, str):
        return 'string'
    if isinstance(value, list):
        if not value:
            raise ConfigError(f'{key}: empty lists have no ROS type; remove the key '
                              'or give values')
        kinds = {_ros_type(key, v) for v in value}
        if any(k.endswith('_array') for k in kinds):
            raise ConfigError(f'{key}: nested lists are not ROS parameters')
        if len(kinds) != 1:
            raise ConfigError(f'{key}: list mixes {" and ".join(sorted(kinds))} values; ROS needs '
                              'one type (write 0.0, not 0, in a list of doubles)')
        return f'{kinds.pop()}_array'
    raise ConfigError(f'{key}: unsupported value {value!r}')


def _flatten(prefix: str, tree: Any, out: dict[str, Any]) -> None:
    if isinstance(tree, dict):
        for k, v in tree.items():
            if not isinstance(k, str) or not k:
                raise ConfigError(f'{prefix or "<root>"}: parameter names must be strings')
            _flatten(f'{prefix}.{k}' if prefix else k, v, out)
        return
    _ros_type(prefix, tree)
    out[prefix] = tree


def read_parameters(path: str | Path, node: str | None = None) -> dict[str, Any]:
    """Read a ROS parameter file and return the flat parameters a node would get.

    Parameters
    ----------
    path
        The YAML file.
    node
        Node name whose section is merged over the wildcard ``/**`` section;
        None returns the wildcard section alone.

    Returns
    -------
    dict
        Dotted parameter names to values.

    Raises
    ------
    ConfigError
        If the file is not valid ROS parameter YAML, or the node section is
        named but absent.
    """
    path = Path(path)
    try:
        doc = yaml.load(path.read_text(), Loader=_RosLoader)  # noqa: S506 - safe subclass
    except OSError as exc:
        raise ConfigError(f'cannot read parameter file {path}: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise ConfigError(f'{path}: not valid YAML: {exc}') from None
    if not isinstance(doc, dict):
        raise ConfigError(f'{path}: expected node sections such as "/**:" at the top level')
    sections: dict[str, dict[str, Any]] = {}
    for name, body in doc.items():
        if not isinstance(body, dict) or 'ros__parameters' not in body:
            raise ConfigError(f'{path}: section {name!r} needs a "ros__parameters:" map')
        extra = set(body) - {'ros__parameters'}
        if extra:
            raise ConfigError(f'{path}: section {name!r} has unknown keys {sorted(extra)}')
        flat: dict[str, Any] = {}
        params = body['ros__parameters']
        if params is None:
            params = {}
        if not isinstance(params, dict):
            raise ConfigError(f'{path}: {name}.ros__parameters must be a map')
        _flatten('', params, flat)
        sections[str(name)] = flat
    merged = dict(sections.get(WILDCARD, {}))
    if node is not None:
        keys = [k for k in sections if k.lstrip('/').split('/')[-1] == node and k != WILDCARD]
        if not keys and node not in ('', WILDCARD):
            available = ', '.join(k for k in sections if k != WILDCARD) or 'none'
            raise ConfigError(f'{path}: no section for node {node!r} (sections: {available})')
        for k in keys:
            merged.update(sections[k])
    return merged
