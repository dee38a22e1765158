"""What the nodes share: their parameters (the model keys and a settings table), and main().

:class:`NodeParameters` declares a node's parameters from one table and keeps
them valid: it judges every proposed set in the node's on-set callback (naming
the field and the rule), applies it after, and in the pre-set callback

- turns a string that ROS tools sent for a number or a bool into its type
  (``ros2 param set`` and ``ros2 param load`` go through PyYAML, which reads
  ``1e-06`` as a string; rcl reads it as a double), so that a node's own
  ``ros2 param dump`` loads back;
- expands ``model_file`` into every ``model.*`` key of that file, so that a model
  of any size is swapped in one atomic set (and a set of the ``model.*`` keys by
  hand clears ``model_file``: the model is no longer that file's).
"""

from __future__ import annotations

import faulthandler
import signal
import sys
import threading
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter

from pc_robust_ros.core.errors import PcRobustError
from pc_robust_ros.core.model import UncertainModel
from pc_robust_ros.params import (
    MODEL_KEYS,
    ConfigError,
    ModelCache,
    Setting,
    check_not_dropped,
    check_setting,
    command_line_sections,
    default_params_file,
    is_ros_own,
    read_parameters,
)

from .messages import descriptor, plain

__all__ = ['NodeParameters', 'Snapshot', 'proposed_model', 'run_node']

_MODEL_FILE = 'model_file'


@dataclass(frozen=True)
class Snapshot:
    """A node's parameters at one moment: the model keys, the model, the settings."""

    model_parameters: dict[str, Any]
    model: UncertainModel
    settings: dict[str, Any]


def _current_model_parameters(node: Node) -> dict[str, Any]:
    out = {}
    for key in MODEL_KEYS:
        v = plain(node.get_parameter(key).value)
        if v not in ('', None):
            out[key] = v
    return out


def proposed_model(current: Mapping[str, Any], params: Iterable[Parameter]
                   ) -> dict[str, Any] | None:
    """Return the model keys after a proposed set, or None if it touches none of them."""
    out = dict(current)
    changed = False
    for p in params:
        if p.name in MODEL_KEYS:
            changed = True
            v = plain(p.value)
            if v in ('', None):
                out.pop(p.name, None)
            else:
                out[p.name] = v
    return out if changed else None


class NodeParameters:
    """The model keys and a settings table of a node: declared, judged, applied.

    Parameters
    ----------
    node
        The node (its name and namespace select the sections of a model file).
    table
        Its settings.
    fixed
        Names (besides the model, when ``model_fixed``) that a running node refuses
        to change, with ``fixed_reason``.
    model_fixed
        Whether the model (``model.*``, ``model_file``) is fixed while the node runs.
    on_model_change
        Called (with the lock held) after the model changed.
    rules
        The rules between settings (and the model), ``rules(settings, model)``
        raising ConfigError: checked at start-up and on every proposed set, so that a
        conflict is refused when it is set. Settings set together in one atomic call
        are judged together.
    load
        Validate the start-up values and start judging sets now (a managed node
        declares at construction and loads when it is configured).

    Raises
    ------
    ConfigError
        When the start-up parameters are bad: an unknown name, a bad value, a bad
        model or model file, conflicting settings (naming the field).
    """

    def __init__(self, node: Node, table: Iterable[Setting], *, fixed: Iterable[str] = (),
                 fixed_reason: str = '', model_fixed: bool = False,
                 on_model_change: Callable[[UncertainModel], None] | None = None,
                 rules: Callable[[Mapping[str, Any], UncertainModel], None] | None = None,
                 load: bool = True) -> None:
        self.node = node
        self.table = tuple(table)
        self.names = {s.name for s in self.table}
        self.fixed = frozenset(fixed)
        self.fixed_reason = fixed_reason
        self.model_fixed = model_fixed
        self.lock = threading.Lock()
        self._on_model_change = on_model_change
        self._rules = rules
        # One read of a model file and one build of a model per change (judged, applied
        # and handed to the solve worker as the same object).
        self._models = ModelCache()
        self._callbacks: list[tuple[Callable[..., Any], Callable[..., Any]]] = []
        self._declare()
        if load:
            self.load()

    def load(self) -> None:
        """Validate the current values as one set, then judge every set from now on.

        Raises
        ------
        ConfigError
            Naming the bad field (the parameters are left as they are).
        """
        node = self.node
        # Validate the start-up values as one set: a bad file stops the node here, with
        # the bad field named, before anything is advertised.
        settings = {s.name: check_setting(self.table, s.name,
                                          plain(node.get_parameter(s.name).value))
                    for s in self.table}
        path = settings.get(_MODEL_FILE) or ''
        if path:
            loaded, _ = self._models.read(path, node.get_fully_qualified_name())
            node.set_parameters([Parameter(k, value=loaded.get(k, '')) for k in MODEL_KEYS])
        model_parameters = _current_model_parameters(node)
        model = self._models.model(model_parameters)
        if self._rules is not None:
            self._rules(settings, model)
        with self.lock:
            self.settings, self.model_parameters, self.model = settings, model_parameters, model
        if not self._callbacks:
            for add, remove, cb in (
                    (node.add_pre_set_parameters_callback,
                     node.remove_pre_set_parameters_callback, self._pre_set),
                    (node.add_on_set_parameters_callback,
                     node.remove_on_set_parameters_callback, self._on_set),
                    (node.add_post_set_parameters_callback,
                     node.remove_post_set_parameters_callback, self._after_set)):
                add(cb)
                self._callbacks.append((remove, cb))

    def unload(self) -> None:
        """Stop judging sets (a managed node's cleanup); the parameters stay declared."""
        for remove, cb in self._callbacks:
            remove(cb)
        self._callbacks.clear()

    def _declare(self) -> None:
        node = self.node
        # rcl drops a value of another type than an earlier file's for the same section,
        # without a word (measured): read the command line's files as rcl did, and refuse.
        check_not_dropped(command_line_sections(sys.argv), node.get_fully_qualified_name())
        unknown = sorted(k for k in getattr(node, '_parameter_overrides', {})
                         if k not in MODEL_KEYS and k not in self.names and not is_ros_own(k))
        if unknown:
            raise ConfigError(f'unknown parameter {unknown[0]!r} for {node.get_name()}; '
                              'known: model.* keys and ' + ', '.join(sorted(self.names)))
        defaults = read_parameters(default_params_file())
        try:
            for key, (_, text) in MODEL_KEYS.items():
                node.declare_parameter(key, defaults.get(key, ''), ParameterDescriptor(
                    description=text, dynamic_typing=True))
            for s in self.table:
                # An optional setting (default None) is declared as '' and may be given any
                # type.
                node.declare_parameter(s.name, '' if s.default is None else s.default,
                                       descriptor(s))
        except (ParameterException, TypeError) as exc:
            # rclpy refuses a start-up value of another type than the declared one, or one
            # that no parameter can hold: at this edge, a ConfigError with rclpy's words.
            raise ConfigError(str(exc)) from None

    def snapshot(self) -> Snapshot:
        """Return the parameters as they are now (a consistent set)."""
        with self.lock:
            return Snapshot(dict(self.model_parameters), self.model, dict(self.settings))

    # -- the set callbacks --------------------------------------------------------------
    def _keep_types(self, names: Iterable[str]) -> None:
        """Give each descriptor the type of its parameter's value again.

        rclpy gives a dynamically typed parameter's stored descriptor the type of a
        *proposed* value before the on-set callbacks judge it (``Node._apply_descriptor``),
        so a refused ``order 5.5`` left ``ros2 param describe`` saying ``double``. Every
        refusal here, and every new set, puts the type of the value back.
        """
        node = self.node
        for name in names:
            if node.has_parameter(name):
                node.describe_parameter(name).type = node.get_parameter(name).type_.value

    def _pre_set(self, params: list[Parameter]) -> list[Parameter]:
        # A set that rclpy itself refused (a range) may have left a type behind.
        self._keep_types([*MODEL_KEYS, *self.names])
        out = []
        touched = {p.name for p in params}
        for p in params:
            setting = next((s for s in self.table if s.name == p.name), None)
            if setting is not None and setting.type != 'string' and \
                    p.type_ != Parameter.Type.NOT_SET:
                # The value in its declared type where that loses nothing: '1e-06' (ROS
                # tools that go through PyYAML send it as a string) and 1 for a double,
                # 5.0 for an integer.
                try:
                    value = setting.check(plain(p.value))
                    if value is not None:
                        p = Parameter(p.name, value=value)
                except ConfigError:
                    pass  # judged (and refused, naming the rule) in _on_set
            out.append(p)
            if p.name == _MODEL_FILE and isinstance(p.value, str) and p.value \
                    and not self.model_fixed:
                try:
                    loaded, _ = self._models.read(p.value, self.node.get_fully_qualified_name())
                except Exception:  # noqa: BLE001, S112 - refused in _on_set, with its error
                    continue
                out.extend(Parameter(k, value=loaded.get(k, '')) for k in MODEL_KEYS
                           if k not in touched)
        if (touched & set(MODEL_KEYS)) and _MODEL_FILE not in touched and \
                self.settings.get(_MODEL_FILE) and not self.model_fixed:
            out.append(Parameter(_MODEL_FILE, value=''))
        return out

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        """Judge a proposed set (only this node's names); never act here."""
        try:
            settings = dict(self.settings)
            for p in params:
                if p.name in self.fixed or (self.model_fixed and (
                        p.name in MODEL_KEYS or p.name == _MODEL_FILE)):
                    raise ConfigError(f'{p.name} {self.fixed_reason}')
                if p.name in self.names:
                    settings[p.name] = value = check_setting(self.table, p.name, plain(p.value))
                    if p.name == _MODEL_FILE and value:
                        # As _pre_set read it when it expanded the set (its error, if any).
                        self._models.read(value, self.node.get_fully_qualified_name(),
                                          again=False)
            proposed = proposed_model(self.model_parameters, params)
            model = self.model if proposed is None else self._models.model(proposed)
            if self._rules is not None:
                self._rules(settings, model)
        except PcRobustError as exc:
            self._keep_types(p.name for p in params)
            return SetParametersResult(successful=False, reason=str(exc))
        except Exception as exc:  # noqa: BLE001 - a bug must not take the node down
            self._keep_types(p.name for p in params)
            return SetParametersResult(successful=False,
                                       reason=f'refused: {type(exc).__name__}: {exc}'[:500])
        return SetParametersResult(successful=True)

    def _after_set(self, params: list[Parameter]) -> None:
        with self.lock:
            for p in params:
                if p.name in self.names:
                    self.settings[p.name] = check_setting(self.table, p.name, plain(p.value))
            proposed = proposed_model(self.model_parameters, params)
            if proposed is not None:
                self.model_parameters = proposed
                self.model = self._models.model(proposed)  # the model judged in _on_set
                self.node.get_logger().info(
                    f'model changed: {self.model.hash} ({self.model.n} states, '
                    f'{self.model.m} inputs, {self.model.d} random parameters)')
                if self._on_model_change is not None:
                    self._on_model_change(self.model)


#: Seconds the teardown after a node's own close() may take before the process exits 1.
TEARDOWN_S = 15.0


def run_node(make_node: Callable[[], Any], prog: str, num_threads: int,
             args: list[str] | None = None) -> int:
    """Spin a node until SIGINT or SIGTERM; the ``main()`` of every executable.

    ``make_node`` builds the node (a node with a ``close()`` method that stops its
    work, and optionally an ``exit_event`` it sets to end the process with code 0).
    Bad start-up parameters end with one line on stderr and exit code 2; a clean stop
    exits 0. Once the node's own work is closed, a teardown that takes
    longer than ``TEARDOWN_S`` prints the stacks and exits 1.

    The signals are ours, not rclpy's: rclpy's handler shuts the context down at
    once, under a node that still logs and publishes while it stops ("Failed to
    publish log message to rosout: publisher's context is invalid"). Here a signal
    only wakes the main thread, which closes the node, then the executor, and shuts
    the context down last. The executor spins in a thread of its own, since a
    signal cannot interrupt rcl's wait.
    """
    import rclpy
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    stop = threading.Event()

    def on_signal(signum: int, frame: Any) -> None:
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    closed = False
    try:
        try:
            node = make_node()
        except Exception as exc:
            if stop.is_set() or not rclpy.ok():
                return 0  # a stop asked for while the node was being built
            # Ours are PcRobustError; rcl's own (a malformed --ros-args, a params file it
            # cannot parse) come as RCLError from the node's constructor.
            if not isinstance(exc, (PcRobustError, RCLError)):
                raise
            # Every start-up parameter error: one line, exit 2, no traceback.
            print(f'{prog}: error: {str(exc).splitlines()[0]}', file=sys.stderr)
            return 2
        executor = MultiThreadedExecutor(num_threads=num_threads)
        executor.add_node(node)
        failed: list[BaseException] = []

        def spin() -> None:
            try:
                executor.spin()
            except ExternalShutdownException:
                pass  # someone else shut the context down: a stop
            except BaseException as exc:  # noqa: BLE001 - handed to the main thread
                failed.append(exc)
            finally:
                stop.set()

        spinner = threading.Thread(target=spin, name=f'{prog}-executor', daemon=True)
        spinner.start()
        done = getattr(node, 'exit_event', None)
        if done is not None:
            # A node that ends by itself (the simulator after max_runs) sets its exit_event.
            threading.Thread(target=lambda: (done.wait(), stop.set()), daemon=True,
                             name=f'{prog}-exit').start()
        stop.wait()
        # Stop the node's own work first, while the context still stands (its last log
        # lines reach rosout), let running callbacks return, then tear down.
        closed = True
        node.close()
        # Everything of ours is closed now (logs finished). The middleware's teardown
        # has been seen to hang under load, inside rclpy's destroy_node; past
        # TEARDOWN_S the process prints its stacks and exits 1 instead.
        faulthandler.dump_traceback_later(TEARDOWN_S, exit=True)
        executor.shutdown(timeout_sec=10.0)
        spinner.join(10.0)
        if failed:
            raise failed[0]
    finally:
        if node is not None:
            if not closed:
                node.close()
            node.destroy_node()
        try:
            rclpy.try_shutdown()
        except RCLError:
            # The context was shut down by someone else at the same moment.
            if rclpy.ok():
                raise
    return 0
