"""Parameters shared by the nodes: the model keys, declared and read the same way."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from .core.config import MODEL_KEYS, ConfigError, default_params_file, read_parameters
from .core.settings import Setting
from .messages import descriptor, plain

__all__ = ['declare_parameters', 'model_parameters', 'proposed_model', 'ROS_OWN']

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
