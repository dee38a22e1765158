"""What the nodes share: the model keys, declared and read the same way, and main()."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from pc_robust_ros.params import (
    MODEL_KEYS,
    ConfigError,
    Setting,
    default_params_file,
    read_parameters,
)

from .messages import descriptor, plain

__all__ = ['declare_parameters', 'model_parameters', 'proposed_model', 'run_node', 'ROS_OWN']

#: Parameters that every rclpy node has; they belong to rclpy, not to a node's table.
ROS_OWN = frozenset({'use_sim_time', 'start_type_description_service'})


def declare_parameters(node: Node, table: Iterable[Setting]) -> None:
    """Declare the model keys (defaults: the embedded F-16) and a settings table.

    Raises
    ------
    ConfigError
        When the parameter file gives this node a name it does not know.
    """
    table = list(table)
    names = {s.name for s in table}
    unknown = sorted(k for k in getattr(node, '_parameter_overrides', {})
                     if k not in MODEL_KEYS and k not in names and k not in ROS_OWN
                     and not k.startswith('qos_overrides.'))
    if unknown:
        raise ConfigError(f'unknown parameter {unknown[0]!r} for {node.get_name()}; known: '
                          'model.* keys and ' + ', '.join(sorted(names)))
    defaults = read_parameters(default_params_file())
    for key, (_, text) in MODEL_KEYS.items():
        node.declare_parameter(key, defaults.get(key, ''), ParameterDescriptor(
            description=text, dynamic_typing=True))
    for s in table:
        # An optional setting (default None) is declared as '' and may be given any type.
        node.declare_parameter(s.name, '' if s.default is None else s.default, descriptor(s))


def model_parameters(node: Node) -> dict[str, Any]:
    """Return the node's current ``model.*`` values (unset optional keys left out)."""
    out = {}
    for key in MODEL_KEYS:
        v = plain(node.get_parameter(key).value)
        if v not in ('', None):
            out[key] = v
    return out


def proposed_model(current: dict[str, Any], params: Iterable[Parameter]) -> dict[str, Any] | None:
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


def run_node(make_node: Callable[[], Any], prog: str, num_threads: int,
             args: list[str] | None = None) -> int:
    """Spin a node until SIGINT or SIGTERM; the ``main()`` of every executable.

    ``make_node`` builds the node (a node with a ``close()`` method that stops its
    work). Bad start-up parameters end with one line on stderr and exit code 2; a
    clean stop exits 0.
    """
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor

    rclpy.init(args=args)
    node = None
    try:
        try:
            node = make_node()
        except (ConfigError, ValueError, ParameterException) as exc:
            print(f'{prog}: error: {exc}', file=sys.stderr)
            return 2
        executor = MultiThreadedExecutor(num_threads=num_threads)
        executor.add_node(node)
        try:
            executor.spin()
        finally:
            # Stop the node's own work first, let running callbacks return, then tear
            # down: no half-published state, no callback on a destroyed entity.
            node.close()
            executor.shutdown(timeout_sec=10.0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
