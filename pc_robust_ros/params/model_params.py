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
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pc_robust_ros.core.checks import check_shape
from pc_robust_ros.core.densities import parse_density
from pc_robust_ros.core.errors import PcRobustError
from pc_robust_ros.core.model import RandomParameter, UncertainModel, parse_matrix

from .ros_yaml import ConfigError, parse_ros_scalar, read_parameters
from .share import default_params_file

__all__ = ['MODEL_KEYS', 'REQUIRED_MODEL_KEYS', 'model_parameters', 'model_from_parameters',
           'model_file_parameters', 'resolved_model_parameters', 'load_model']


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
    'model.sample_time': ('double', 'optional: > 0 marks A and B as the discrete-time A_d, B_d '
                          'of period T seconds (default 0: continuous time)'),
}
#: Every model key but the optional ones.
REQUIRED_MODEL_KEYS = tuple(k for k in MODEL_KEYS
                            if k not in ('model.description', 'model.sample_time'))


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
    missing = [k for k in REQUIRED_MODEL_KEYS if k not in mp]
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
        except PcRobustError as exc:
            raise ConfigError(f'model.uncertainty.densities[{nm}]: {exc}') from None
    n, m = len(states), len(inputs)
    mats = {}
    for key, rows, cols in (('model.A', n, n), ('model.B', n, m)):
        v = mp[key]
        if not isinstance(v, list):
            raise ConfigError(f'{key} must be a list of {rows * cols} entries, got {v!r}')
        try:
            mats[key] = parse_matrix(v, rows, cols, key, names)
        except PcRobustError as exc:
            raise ConfigError(str(exc)) from None
    try:
        Q = check_shape(_numbers(mp, 'model.Q'), n, n, 'model.Q')
        R = check_shape(_numbers(mp, 'model.R'), m, m, 'model.R')
        T = mp.get('model.sample_time', '')
        if isinstance(T, str):
            # '' is unset (as a node declares it); tools that go through PyYAML send '0.1'.
            T = 0.0 if T.strip() == '' else parse_ros_scalar(T)
        if isinstance(T, int) and not isinstance(T, bool):
            T = float(T)
        return UncertainModel(
            parameters=tuple(parameters), A=mats['model.A'], B=mats['model.B'], Q=Q, R=R,
            states=tuple(states), inputs=tuple(inputs),
            source={k: mp[k] for k in sorted(mp) if k != 'model.sample_time'},
            sample_time=T,
        )
    except ConfigError:
        raise
    except PcRobustError as exc:
        raise ConfigError(str(exc)) from None


def model_file_parameters(path: str | Path, node: str | None = None) -> dict[str, Any]:
    """Return the ``model.*`` parameters of a model file, checked: a whole, valid model.

    Parameters
    ----------
    path
        The model file (its ``/**`` section, and the node's section when ``node``).
    node
        The node that loads it (a fully qualified name), or None.

    Raises
    ------
    ConfigError
        Naming the file and the field: unreadable, no model in it, or a bad entry.
    """
    try:
        model = model_parameters(read_parameters(path, node))
    except ConfigError as exc:
        raise ConfigError(f'model_file {path}: {exc}') from None
    if not model:
        raise ConfigError(f'model_file {path}: holds no model.* parameters')
    try:
        model_from_parameters(model)
    except ConfigError as exc:
        raise ConfigError(f'model_file {path}: {exc}') from None
    return model


def resolved_model_parameters(params: Mapping[str, Any], node: str | None = None
                              ) -> dict[str, Any]:
    """Return the model keys of a parameter set: those of its ``model_file`` if it names one."""
    path = params.get('model_file')
    if isinstance(path, str) and path:
        return model_file_parameters(path, node)
    return model_parameters(params)


def load_model(path: str | Path | None = None, node: str | None = None) -> UncertainModel:
    """Load the model of a parameter file (the F-16 default when ``path`` is None).

    A ``model_file`` parameter in the file is followed, as the nodes follow it.
    """
    params = read_parameters(path or default_params_file(), node)
    return model_from_parameters(resolved_model_parameters(params, node))
