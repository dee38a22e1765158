"""Conversions between numpy arrays, parameter tables and ROS 2 messages.

A matrix travels in a ``std_msgs/Float64MultiArray``: ``layout.dim[0]`` is
(rows label, rows, rows * cols), ``layout.dim[1]`` is (cols label, cols, cols),
``data_offset = 0``, and the data are row-major. Readers check the layout and
reject one that does not match.
"""

from __future__ import annotations

import threading
from array import array
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from pc_robust_ros.params import Setting
from pc_robust_ros.runs.errors import MessageError

__all__ = ['LATCHED', 'VOLATILE', 'REQUESTS', 'matrix_to_msg', 'msg_to_matrix', 'descriptor',
           'plain', 'subscribe_latched_and_volatile']

#: Latched: a subscriber that joins late still receives the last message.
LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: What ``ros2 topic pub`` and most publishers offer: reliable, volatile.
VOLATILE = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

#: The requests of a service that answers every call: none is dropped while the node is
#: busy. The default service profile keeps 10: of 20 calls at once, 10-12 were answered
#: and the rest never were.
REQUESTS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def subscribe_latched_and_volatile(node: Any, msg_type: Any, topic: str,
                                   callback: Callable[[Any], None], **kwargs: Any) -> None:
    """Receive a topic from latched and from volatile publishers alike, each message once.

    A transient-local subscription gets the last message of a latched publisher that
    was there before it, but cannot match a volatile publisher (``ros2 topic pub``);
    a volatile one matches both but misses what was latched before it joined. So
    there are two, and a message that reaches both (the same source timestamp and
    publication sequence number) is passed on once. The latched one stays quiet about
    the volatile publishers it cannot match.
    """
    from rclpy.event_handler import SubscriptionEventCallbacks

    seen: dict[tuple[Any, Any], None] = {}
    lock = threading.Lock()

    def once(msg: Any, info: Mapping[str, Any]) -> None:
        key = (info.get('source_timestamp'), info.get('publication_sequence_number'))
        with lock:
            if key in seen:
                return
            seen[key] = None
            if len(seen) > 64:
                seen.pop(next(iter(seen)))
        callback(msg)

    quiet = SubscriptionEventCallbacks(incompatible_qos=lambda event: None)
    node.create_subscription(msg_type, topic, once, LATCHED, event_callbacks=quiet, **kwargs)
    node.create_subscription(msg_type, topic, once, VOLATILE, **kwargs)


def matrix_to_msg(M: NDArray[np.float64], labels: Sequence[str] = ('rows', 'cols')
                  ) -> Float64MultiArray:
    """Return a matrix as a Float64MultiArray (row-major, two labelled dimensions)."""
    A = np.atleast_2d(np.asarray(M, dtype=float))
    rows, cols = A.shape
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=labels[0], size=rows, stride=rows * cols),
                      MultiArrayDimension(label=labels[1], size=cols, stride=cols)]
    msg.layout.data_offset = 0
    # Raw bytes into an array('d'): fast for the simulator's large state matrices.
    data = array('d')
    data.frombytes(np.ascontiguousarray(A).tobytes())
    msg.data = data
    return msg


def msg_to_matrix(msg: Float64MultiArray, labels: Sequence[str] = ('rows', 'cols'),
                  shape: tuple[int, int] | None = None) -> NDArray[np.float64]:
    """Return the matrix of a Float64MultiArray, checking its layout.

    Raises
    ------
    MessageError
        When the layout is not two dimensions with the given labels, consistent
        sizes and strides, offset 0 and matching data length, or when ``shape``
        is given and differs.
    """
    dims = list(msg.layout.dim)
    if len(dims) != 2:
        raise MessageError(f'layout must have 2 dimensions ({labels[0]}, {labels[1]}), '
                           f'got {len(dims)}')
    got = (dims[0].label, dims[1].label)
    if tuple(labels) != got:
        raise MessageError(f'layout labels must be {tuple(labels)}, got {got}')
    rows, cols = int(dims[0].size), int(dims[1].size)
    if dims[0].stride != rows * cols or dims[1].stride != cols:
        raise MessageError(f'layout strides must be ({rows * cols}, {cols}) for a row-major '
                           f'{rows}x{cols} matrix, got ({dims[0].stride}, {dims[1].stride})')
    if msg.layout.data_offset != 0:
        raise MessageError(f'layout data_offset must be 0, got {msg.layout.data_offset}')
    data = np.asarray(msg.data, dtype=float)
    if data.size != rows * cols:
        raise MessageError(f'data has {data.size} values, the layout says {rows}x{cols}')
    if not np.all(np.isfinite(data)):
        raise MessageError('data has values that are not finite')
    if shape is not None and (rows, cols) != tuple(shape):
        raise MessageError(f'matrix must be {shape[0]}x{shape[1]}, got {rows}x{cols}')
    return data.reshape(rows, cols)


def descriptor(s: Setting) -> ParameterDescriptor:
    """Return the ParameterDescriptor of a table entry (description, range, constraints)."""
    d = ParameterDescriptor(description=s.description, read_only=s.read_only,
                            dynamic_typing=True)
    if s.choices:
        d.additional_constraints = 'one of: ' + ', '.join(str(c) for c in s.choices)
    if s.type == 'integer' and s.low is not None and s.high is not None and not s.choices:
        d.integer_range = [IntegerRange(from_value=int(s.low), to_value=int(s.high), step=1)]
    if s.type == 'double' and s.low is not None and s.high is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(s.low),
                                                     to_value=float(s.high), step=0.0)]
    return d


def plain(value: Any) -> Any:
    """Return a parameter value as plain Python (arrays of doubles become lists)."""
    if isinstance(value, (str, bool, int, float)) or value is None:
        return value
    return list(value)
