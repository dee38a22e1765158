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

import json
import math
import threading
from collections import OrderedDict
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pc_robust_ros.core.checks import check_shape
from pc_robust_ros.core.densities import parse_density
from pc_robust_ros.core.errors import PcRobustError
from pc_robust_ros.core.model import RandomParameter, UncertainModel, parse_matrix

from .ros_yaml import ConfigError, parse_ros_scalar, read_parameters
from .share import default_params_file

__all__ = ['MODEL_KEYS', 'REQUIRED_MODEL_KEYS', 'model_parameters', 'parameters_of',
           'model_from_parameters', 'read_model_file', 'resolved_model', 'load_model',
           'ModelCache']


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
            # The record the model hashes: the parameters, and the period once it is one.
            source={**{k: mp[k] for k in sorted(mp) if k != 'model.sample_time'},
                    **({'model.sample_time': T} if T else {})},
            sample_time=T,
        )
    except ConfigError:
        raise
    except PcRobustError as exc:
        raise ConfigError(str(exc)) from None


def parameters_of(model: UncertainModel) -> dict[str, Any]:
    """Return the flat ``model.*`` parameters that describe ``model``.

    Its record when it was built from parameters (``model.source``), else written from
    the model; a model held by zero-order hold adds ``zero_order_hold.sample_time`` (not
    a model key: a held model is the continuous model plus the hold).
    """
    base = model.continuous_model()
    out = dict(base.source) if base.source else {
        'model.states': list(base.states),
        'model.inputs': list(base.inputs),
        'model.uncertainty.names': list(base.names),
        'model.uncertainty.densities': [p.density.spec() for p in base.parameters],
        'model.A': [str(e) for row in base.A for e in row],
        'model.B': [str(e) for row in base.B for e in row],
        'model.Q': base.Q.ravel().tolist(),
        'model.R': base.R.ravel().tolist(),
    }
    if model.hold:
        out['zero_order_hold.sample_time'] = model.sample_time
    elif model.discrete:
        out['model.sample_time'] = model.sample_time
    return out


def read_model_file(path: str | Path, node: str | None = None
                    ) -> tuple[dict[str, Any], UncertainModel]:
    """Read a model file once and build its model once: its ``model.*`` parameters and model.

    Parameters
    ----------
    path
        The model file (its ``/**`` section, and the node's section when ``node``).
    node
        The node that loads it (a fully qualified name), or None.

    Returns
    -------
    parameters : dict
        The file's ``model.*`` parameters (a whole, valid model).
    model : UncertainModel
        The model they describe.

    Raises
    ------
    ConfigError
        Naming the file and the field: unreadable, no model in it, or a bad entry.
    """
    try:
        params = model_parameters(read_parameters(path, node))
    except ConfigError as exc:
        raise ConfigError(f'model_file {path}: {exc}') from None
    if not params:
        raise ConfigError(f'model_file {path}: holds no model.* parameters')
    try:
        return params, model_from_parameters(params)
    except ConfigError as exc:
        raise ConfigError(f'model_file {path}: {exc}') from None


def resolved_model(params: Mapping[str, Any], node: str | None = None) -> UncertainModel:
    """Return the model of a parameter set: that of its ``model_file`` if it names one."""
    path = params.get('model_file')
    if isinstance(path, str) and path:
        return read_model_file(path, node)[1]
    return model_from_parameters(params)


def load_model(path: str | Path | None = None, node: str | None = None) -> UncertainModel:
    """Load the model of a parameter file (the F-16 default when ``path`` is None).

    A ``model_file`` parameter in the file is followed, as the nodes follow it.
    """
    return resolved_model(read_parameters(path or default_params_file(), node), node)


class ModelCache:
    """The models of the last few parameter sets and model files, each read and built once.

    A node expands a ``model_file`` set before judging it, judges the set, and applies it
    after (three callbacks of one set): the file is read once, when it is expanded, and
    the model built then is the one judged and applied (and handed to the solve worker).
    A model is looked up by the content of its ``model.*`` parameters, so the same
    parameters, however they came, are built once. Thread-safe; a few entries are kept.
    """

    def __init__(self, size: int = 4) -> None:
        self._size = size
        self._lock = threading.Lock()
        self._models: OrderedDict[str, UncertainModel] = OrderedDict()
        self._files: OrderedDict[tuple[str, str | None], Any] = OrderedDict()

    @staticmethod
    def _key(params: Mapping[str, Any]) -> str:
        return json.dumps(model_parameters(params), sort_keys=True, default=str)

    def _keep(self, table: OrderedDict[Any, Any], key: Any, value: Any) -> None:
        table[key] = value
        table.move_to_end(key)
        while len(table) > self._size:
            table.popitem(last=False)

    def model(self, params: Mapping[str, Any]) -> UncertainModel:
        """Return the model of flat ``model.*`` parameters, built the first time only.

        Raises
        ------
        ConfigError
            As :func:`model_from_parameters` (a refused set is not kept).
        """
        key = self._key(params)
        with self._lock:
            hit = self._models.get(key)
            if hit is not None:
                self._models.move_to_end(key)
                return hit
        model = model_from_parameters(params)
        with self._lock:
            self._keep(self._models, key, model)
        return model

    def read(self, path: str, node: str | None = None, *, again: bool = True
             ) -> tuple[dict[str, Any], UncertainModel]:
        """Return :func:`read_model_file` of ``path``: read now, or (``again`` False) as last read.

        The outcome is kept, a refusal too: the callback that judges a set reports the
        error of the read that expanded it, without reading the file a second time.

        Raises
        ------
        Exception
            What the read raised (ConfigError for a bad file).
        """
        key = (str(path), node)
        with self._lock:
            kept = None if again else self._files.get(key)
        if kept is None:
            try:
                kept = read_model_file(path, node)
            except Exception as exc:  # noqa: BLE001 - kept, and raised to the judge below
                kept = exc
            with self._lock:
                self._keep(self._files, key, kept)
        if isinstance(kept, BaseException):
            raise kept
        params, model = kept
        with self._lock:
            self._keep(self._models, self._key(params), model)
        return dict(params), model
