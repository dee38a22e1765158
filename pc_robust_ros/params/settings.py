"""Parameter tables: one declaration per setting, shared by the nodes and the CLI.

A :class:`Setting` carries what a ROS ``ParameterDescriptor`` needs (type,
description, range) and validates a value with an error that names the field.
The nodes declare their parameters from these tables; the CLI reads the same
tables from the same YAML file, so both accept and reject the same values.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from pc_robust_ros.core.design import check_request
from pc_robust_ros.core.errors import PcRobustError
from pc_robust_ros.core.model import UncertainModel
from pc_robust_ros.core.names import Formulation, Method, Objective, Truncation
from pc_robust_ros.core.sampling import check_sampling
from pc_robust_ros.core.solvers import check_solver
from pc_robust_ros.core.verify import CONFIDENCE

from .ros_yaml import ConfigError, parse_ros_scalar

__all__ = ['Setting', 'MODEL_FILE_SETTING', 'SYNTHESIS_SETTINGS', 'SIM_SETTINGS',
           'NODE_ONLY', 'MAX_STEPS', 'check_setting', 'resolve_settings', 'design_arguments',
           'check_synthesis_settings', 'check_sim_settings']


@dataclass(frozen=True)
class Setting:
    """One node parameter.

    Attributes
    ----------
    name
        Parameter name.
    type
        ROS type: ``bool``, ``integer``, ``double``, ``string``,
        ``string_array`` or ``double_array``.
    default
        Default value (of that type).
    description
        One line for the ParameterDescriptor and ``--help``.
    choices
        Allowed values, when the set is closed.
    low, high
        Inclusive numeric range, when one applies.
    read_only
        Whether the value is fixed at start-up.
    """

    name: str
    type: str
    default: Any
    description: str
    choices: tuple[Any, ...] = ()
    low: float | None = None
    high: float | None = None
    read_only: bool = False
    validate: Callable[[Any], Any] | None = field(default=None, compare=False, repr=False)

    def check(self, value: Any) -> Any:
        """Return ``value`` converted to this setting's type, or raise ConfigError naming it.

        A setting whose default is None is optional: None or ``''`` leave it unset. A
        string for a number or a bool is read as a plain ROS YAML scalar would be
        (``'1e-06'`` is a double): tools that go through PyYAML, such as ``ros2 param
        load`` and ``ros2 param set``, send such values as strings.
        """
        t, name = self.type, self.name
        if self.default is None and (value is None or value == ''):
            return None
        if isinstance(value, str) and t in ('bool', 'integer', 'double'):
            value = parse_ros_scalar(value)
        if t == 'bool':
            if not isinstance(value, bool):
                raise ConfigError(f'{name} must be true or false, got {value!r}')
            return value
        if t == 'integer':
            if isinstance(value, bool) or not isinstance(value, int):
                if isinstance(value, float) and value.is_integer():
                    value = int(value)
                else:
                    raise ConfigError(f'{name} must be an integer, got {value!r}')
        elif t == 'double':
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f'{name} must be a number, got {value!r}')
            value = float(value)
            if not math.isfinite(value):
                raise ConfigError(f'{name} must be finite, got {value!r}')
        elif t == 'string':
            if not isinstance(value, str):
                raise ConfigError(f'{name} must be a string, got {value!r}')
        elif t == 'string_array':
            if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
                raise ConfigError(f'{name} must be a list of strings, got {value!r}')
            value = list(value)
        elif t == 'double_array':
            if not isinstance(value, (list, tuple)) or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
                raise ConfigError(f'{name} must be a list of numbers, got {value!r}')
            value = [float(v) for v in value]
            if not all(math.isfinite(v) for v in value):
                raise ConfigError(f'{name} must hold finite numbers')
        if self.choices and value not in self.choices:
            allowed = ', '.join(str(c) for c in self.choices)
            raise ConfigError(f'{name} must be one of {allowed}, got {value!r}')
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if self.low is not None and value < self.low:
                raise ConfigError(f'{name} must be >= {self.low:g}, got {value!r}')
            if self.high is not None and value > self.high:
                raise ConfigError(f'{name} must be <= {self.high:g}, got {value!r}')
        if self.validate is not None:
            try:
                value = self.validate(value)
            except PcRobustError as exc:  # check_solver's DesignError: a setting's error here
                raise ConfigError(str(exc)) from None
        return value


#: A model file to load whole: its model replaces the ``model.*`` parameters, which then
#: show it. Both nodes have it; the command line reads it from a file too.
MODEL_FILE_SETTING = Setting(
    'model_file', 'string', '',
    "a model file (ROS parameter YAML) whose model replaces the model.* parameters, in one "
    "step and of any size ('': use the model.* parameters)")

#: Settings of the synthesis node (and of ``pc-robust synthesize``).
SYNTHESIS_SETTINGS: tuple[Setting, ...] = (
    MODEL_FILE_SETTING,
    Setting('method', 'string', 'pc',
            'design method: pc (polynomial chaos), mc (Monte-Carlo samples), '
            'worst_case (vertices of the support box), pc_lower_bound (discrete time only: '
            'the lower-bound PC design of Tadiparthi and Bhattacharya, for comparison)',
            choices=Method.settable()),
    Setting('order', 'integer', 5, 'polynomial-chaos order p (method pc)', low=0, high=60),
    Setting('truncation', 'string', 'total',
            'PC basis truncation: total degree or tensor product (method pc)',
            choices=Truncation.values()),
    Setting('samples', 'integer', 200, 'number of sampled plants S (method mc)',
            low=1, high=1_000_000),
    Setting('seed', 'integer', 0, 'seed of the Monte-Carlo samples (method mc)',
            low=0, high=2**63 - 1),
    Setting('objective', 'string', 'trace_y',
            'Theorem 3 objective: trace_y (maximise tr Y, the paper) or trace_p '
            '(minimise tr P, the expected-cost bound)',
            choices=Objective.values()),
    Setting('theorem', 'integer', 3,
            '3: optimal gain (Theorem 3); 2: a gain with a certified decay rate (Theorem 2)',
            choices=(2, 3)),
    Setting('sample_time', 'double', 0.0,
            'controller sample time T in seconds (0: continuous-time design; > 0: discrete '
            'time, the plant held by zero-order hold over T unless the model is already '
            'discrete at T)', low=0.0, high=1e6),
    Setting('decay_rate', 'double', 0.0,
            'certified decay rate alpha of E[V] (0: none; required > 0 for theorem 2 '
            'unless maximize_decay); in discrete time E[V] shrinks by exp(-alpha T) a step',
            low=0.0, high=1e6),
    Setting('maximize_decay', 'bool', False,
            'theorem 2: find the largest certified decay rate instead of meeting decay_rate'),
    Setting('cost_bound', 'double', 10.0,
            'theorem 2 with maximize_decay: bound on tr P, as a multiple of the nominal '
            'LQR tr P', low=1.0, high=1e12),
    Setting('formulation', 'string', 'auto',
            'LMI form: auto, split (exact node blocks), coupled (block-sparse), '
            'dense (the paper as written)',
            choices=Formulation.values()),
    Setting('reduce', 'bool', True,
            'keep only the convex-hull vertices of the nodes or samples where that is exact'),
    Setting('scenario_beta', 'double', 1e-6,
            'confidence parameter beta of the Monte-Carlo scenario bound', low=1e-300, high=0.5),
    Setting('solver', 'string', 'auto',
            'conic solver: auto (Clarabel, then cvxopt), clarabel, cvxopt, or cvxpy:NAME (the '
            'same LMI through cvxpy, e.g. cvxpy:SCS, cvxpy:MOSEK)', validate=check_solver),
    Setting('coverage', 'double', 0.0,
            'coverage-driven design: 0 (off), or c in (0, 1]: the best gain whose certificate '
            'covers a box of probability >= c, whatever PC order that needs (method pc); '
            '1 is the worst case', low=0.0, high=1.0),
    Setting('confidence', 'double', CONFIDENCE,
            'confidence of the Clopper-Pearson bound when a coverage certificate is sampled '
            '(dependence that is not polynomial, every zero-order hold)', low=0.5,
            high=0.999999),
    Setting('worst_case_reference', 'bool', True,
            'also solve the worst-case design, to report how much less conservative this one '
            'is (needs bounded support; costs one more solve)'),
    Setting('synthesize_on_start', 'bool', False,
            'run one synthesis when the node starts (node only)'),
)


def check_setting(table: Sequence[Setting], name: str, value: Any) -> Any:
    """Validate one value against a table; raise ConfigError naming the field."""
    for s in table:
        if s.name == name:
            return s.check(value)
    known = ', '.join(s.name for s in table)
    raise ConfigError(f'unknown parameter {name!r}; known: {known}')


def resolve_settings(table: Sequence[Setting], params: Mapping[str, Any],
                     overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Return every setting of ``table``: defaults, then ``params``, then ``overrides``.

    Keys of ``params`` that start with ``model.`` are skipped (they belong to the
    model); any other key the table does not know is an error.
    """
    out = {s.name: s.default for s in table}
    for source in (params, overrides or {}):
        for k, v in source.items():
            if k.startswith('model.') or v is None and source is overrides:
                continue
            out[k] = check_setting(table, k, v)
    return out


#: Settings of the simulator node ``f16_sim`` (it reads the model keys as well).
SIM_SETTINGS: tuple[Setting, ...] = (
    MODEL_FILE_SETTING,
    Setting('gain_topics', 'string_array',
            ['pc_synthesis/gain', 'mc_synthesis/gain', 'wc_synthesis/gain'],
            'gain topics to follow (std_msgs/Float64MultiArray, rows x cols), relative to the '
            "node's namespace unless absolute; each new gain starts a run for that design"),
    Setting('samples', 'integer', 1000, 'number of sample plants S_sim, drawn once and shared '
            'by every design (common random numbers)', low=1, high=1_000_000),
    Setting('seed', 'integer', 0, 'seed of the plant samples and random initial states',
            low=0, high=2**63 - 1),
    Setting('x0', 'double_array', None, 'initial state (n values), or the mean of random '
            'ones; unset: all ones (fixed), zero (random)'),
    Setting('x0_mode', 'string', 'fixed',
            'fixed: every plant starts at x0; random: x0_s ~ N(x0, x0_cov)',
            choices=('fixed', 'random')),
    Setting('x0_cov', 'double_array', None, 'covariance of random initial states (n*n, '
            'row-major); unset: identity'),
    Setting('dt', 'double', 0.01, 'simulation step in seconds (exact discretisation)',
            low=1e-9, high=1e6),
    Setting('controller_sample_time', 'double', 0.0,
            'run every gain as a sampled controller: read the state, hold u = Kx for this '
            'many seconds (0: a continuous gain acts continuously and a discrete gain at the '
            'sample time of its design); a multiple of dt', low=0.0, high=1e6),
    Setting('duration', 'double', 10.0, 'simulated seconds per run', low=1e-9, high=1e9),
    Setting('publish_rate', 'double', 0.0,
            'steps published per wall-clock second (0: use real_time_factor)', low=0.0,
            high=1e6),
    Setting('real_time_factor', 'double', 1.0,
            'simulated seconds per wall-clock second (1: real time, which ros2 topic hz and '
            'echo can follow; 0: as fast as possible)', low=0.0, high=1e6),
    Setting('divergence', 'double', 1e6, 'a plant diverges when |x| exceeds this multiple '
            'of |x0|', low=1.0 + 1e-12, high=1e300),
    Setting('log_dir', 'string', 'runs', 'directory of the MCAP run logs ("" disables logging)'),
    Setting('max_runs', 'integer', 0, 'exit (code 0) once this many runs are logged, so that '
            'a launch can act on the exit (0: run until stopped)', low=0, high=1_000_000),
)


#: Synthesis settings that are not arguments of ``synthesize``.
NODE_ONLY = frozenset({'method', 'synthesize_on_start', 'model_file'})


def design_arguments(settings: Mapping[str, Any]) -> dict[str, Any]:
    """Return the keyword arguments of ``synthesize`` from resolved synthesis settings.

    Every synthesis setting but :data:`NODE_ONLY` (``method`` is positional).
    """
    return {s.name: settings[s.name] for s in SYNTHESIS_SETTINGS if s.name not in NODE_ONLY}


def check_synthesis_settings(settings: Mapping[str, Any], model: UncertainModel) -> None:
    """Raise ConfigError when resolved synthesis settings conflict (with the model too).

    The rules between settings, as :func:`~pc_robust_ros.core.design.check_request`
    states them (a coverage's included); each value on its own was checked by its
    :class:`Setting`.
    """
    try:
        check_request(model, settings['method'], **design_arguments(settings))
    except PcRobustError as exc:
        raise ConfigError(str(exc)) from None


#: Steps of one simulator run (duration / dt) at most: a run logs every step.
MAX_STEPS = 1_000_000


def check_sim_settings(settings: Mapping[str, Any], model: UncertainModel) -> None:
    """Raise ConfigError when resolved simulator settings conflict (with the model too).

    ``dt`` must divide ``controller_sample_time`` (and be the period of a discrete-time
    model), and a run is at most :data:`MAX_STEPS` steps.
    """
    steps = settings['duration'] / settings['dt']
    if steps > MAX_STEPS + 0.5:
        raise ConfigError(f'duration / dt = {settings["duration"]:g} / {settings["dt"]:g} = '
                          f'{steps:.3g} steps per run, more than the limit of {MAX_STEPS:,}')
    try:
        check_sampling(model, settings['dt'], settings['controller_sample_time'])
    except PcRobustError as exc:
        raise ConfigError(str(exc)) from None
