"""Model files: ROS 2 parameter YAML, read the same way by nodes, CLI and tests.

A model file is a ROS parameter file. The model goes under the wildcard
section, shared by every node that loads the file; each node's own settings
go under its name::

    /**:
      ros__parameters:
        model:
          states: [V, alpha, q, theta, T]
          inputs: [delta_e, delta_th]
          uncertainty:
            names: [d]
            densities: ['uniform(-1, 1)']
          A: ['0.1658', '-13.1013', '-7.2748*(1 + 0.4*d)', ...]   # n*n, row-major
          B: [0.0, -0.0706, ...]                                  # n*m, row-major
          Q: [...]                                                # n*n
          R: [...]                                                # m*m
    pc_synthesis:
      ros__parameters:
        method: pc
        order: 5

Values follow ROS typing rules: lists are homogeneous (all strings, all
doubles, ...), nested maps become dotted names (``model.uncertainty.names``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

import yaml

from .densities import parse_density
from .model import RandomParameter, UncertainModel, check_shape, parse_matrix

__all__ = [
    'ConfigError',
    'MODEL_KEYS',
    'read_parameters',
    'model_parameters',
    'model_from_parameters',
    'load_model',
    'default_params_file',
    'PACKAGE',
]

PACKAGE = 'pc_robust_ros'
WILDCARD = '/**'


class ConfigError(ValueError):
    """A model file or parameter set that is malformed; the message names the key."""


#: The model keys, with the ROS type each takes and what it means.
MODEL_KEYS: dict[str, tuple[str, str]] = {
    'model.states': ('string_array', 'names of the n states; n is their number'),
    'model.inputs': ('string_array', 'names of the m inputs; m is their number'),
    'model.uncertainty.names': ('string_array', 'names of the random parameters, usable '
                                'in the entries of A and B'),
    'model.uncertainty.densities': ('string_array', "one density per parameter, e.g. "
                                    "'uniform(-1, 1)'"),
    'model.A': ('string_array|double_array', 'A(Δ), n*n entries, row-major; numbers or '
                'expressions in the parameter names'),
    'model.B': ('string_array|double_array', 'B(Δ), n*m entries, row-major; numbers or '
                'expressions in the parameter names'),
    'model.Q': ('double_array', 'state weight, n*n, row-major, symmetric positive semidefinite'),
    'model.R': ('double_array', 'input weight, m*m, row-major, symmetric positive definite'),
    'model.description': ('string', 'free text (optional)'),
}
_REQUIRED = [k for k in MODEL_KEYS if k != 'model.description']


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


def model_parameters(params: Mapping[str, Any]) -> dict[str, Any]:
    """Return the ``model.*`` entries of a flat parameter set."""
    return {k: v for k, v in params.items() if k.startswith('model.')}


def _strings(params: Mapping[str, Any], key: str) -> list[str]:
    v = params[key]
    if not isinstance(v, list) or not all(isinstance(s, str) and s.strip() for s in v):
        raise ConfigError(f'{key} must be a list of non-empty strings, got {v!r}')
    return [s.strip() for s in v]


def _numbers(params: Mapping[str, Any], key: str) -> list[float]:
    v = params[key]
    if not isinstance(v, list) or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                          for x in v):
        raise ConfigError(f'{key} must be a list of numbers, got {v!r}')
    vals = [float(x) for x in v]
    bad = [i for i, x in enumerate(vals) if not math.isfinite(x)]
    if bad:
        raise ConfigError(f'{key}[{bad[0]}] is not finite ({vals[bad[0]]})')
    return vals


def model_from_parameters(params: Mapping[str, Any]) -> UncertainModel:
    """Build and validate a model from flat ``model.*`` parameters.

    Parameters
    ----------
    params
        Flat parameters; keys that do not start with ``model.`` are ignored.

    Returns
    -------
    UncertainModel

    Raises
    ------
    ConfigError
        Naming the key: unknown or missing keys, wrong types or shapes, bad
        expressions, densities, or weights that are not (semi)definite.
    """
    mp = model_parameters(params)
    unknown = sorted(set(mp) - set(MODEL_KEYS))
    if unknown:
        raise ConfigError(f'unknown model key {unknown[0]!r}; known keys: '
                          f'{", ".join(MODEL_KEYS)}')
    missing = [k for k in _REQUIRED if k not in mp]
    if missing:
        raise ConfigError(f'missing model key {missing[0]!r}')
    states = _strings(mp, 'model.states')
    inputs = _strings(mp, 'model.inputs')
    names = _strings(mp, 'model.uncertainty.names')
    dens_txt = _strings(mp, 'model.uncertainty.densities')
    for key, seq in (('model.states', states), ('model.inputs', inputs),
                     ('model.uncertainty.names', names)):
        if len(set(seq)) != len(seq):
            raise ConfigError(f'{key} has duplicate names: {seq}')
    for nm in names:
        if not nm.isidentifier():
            raise ConfigError(f'model.uncertainty.names: {nm!r} is not a valid name')
    if len(dens_txt) != len(names):
        raise ConfigError(f'model.uncertainty.densities has {len(dens_txt)} entries, but '
                          f'model.uncertainty.names has {len(names)}')
    parameters = []
    for nm, txt in zip(names, dens_txt, strict=True):
        try:
            parameters.append(RandomParameter(nm, parse_density(txt)))
        except ValueError as exc:
            raise ConfigError(f'model.uncertainty.densities[{nm}]: {exc}') from None
    n, m = len(states), len(inputs)
    mats = {}
    for key, rows, cols in (('model.A', n, n), ('model.B', n, m)):
        v = mp[key]
        if not isinstance(v, list):
            raise ConfigError(f'{key} must be a list of {rows * cols} entries, got {v!r}')
        try:
            mats[key] = parse_matrix(v, rows, cols, key, names)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    try:
        Q = check_shape(_numbers(mp, 'model.Q'), n, n, 'model.Q')
        R = check_shape(_numbers(mp, 'model.R'), m, m, 'model.R')
        return UncertainModel(
            parameters=tuple(parameters), A=mats['model.A'], B=mats['model.B'], Q=Q, R=R,
            states=tuple(states), inputs=tuple(inputs),
            source={k: mp[k] for k in sorted(mp)},
        )
    except ConfigError:
        raise
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def default_params_file() -> Path:
    """Return the installed ``config/f16.yaml``, the embedded default of every command.

    Raises
    ------
    ConfigError
        If the package's share directory cannot be found.
    """
    rel = f'share/{PACKAGE}/config/f16.yaml'
    candidates: list[Path] = []
    try:
        dist = metadata.distribution(PACKAGE)
        for f in dist.files or []:
            if str(f).replace('\\', '/').endswith(rel):
                candidates.append(Path(str(dist.locate_file(f))))
    except metadata.PackageNotFoundError:
        pass
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory(PACKAGE)) / 'config' / 'f16.yaml')
    except Exception:  # noqa: BLE001, S110 - ament index absent or not configured
        pass
    candidates.append(Path(__file__).resolve().parents[1] / 'config' / 'f16.yaml')
    for c in candidates:
        if c.is_file():
            return c.resolve()
    raise ConfigError(f'cannot find the default model file {rel}; pass --params FILE')


def load_model(path: str | Path | None = None, node: str | None = None) -> UncertainModel:
    """Load the model of a parameter file (the F-16 default when ``path`` is None)."""
    return model_from_parameters(read_parameters(path or default_params_file(), node))
