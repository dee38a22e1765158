"""Republish recorded messages on their topics, with their timing and QoS (``pc-robust replay``).

The ROS side of ``pc-robust replay``; reading the run is :mod:`pc_robust_ros.runs`.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Mapping, Sequence
from typing import Any

from pc_robust_ros.runs import TopicInfo

__all__ = ['replay', 'qos_of', 'message_class']


def qos_of(entries: tuple[dict[str, Any], ...]) -> Any:
    """Return the QoSProfile a topic was recorded with (reliable, volatile, depth 10 if unknown)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    e = entries[0] if entries else {}
    depth = int(e.get('depth') or 10)
    rel = (ReliabilityPolicy.BEST_EFFORT if str(e.get('reliability', '')).startswith('best')
           else ReliabilityPolicy.RELIABLE)
    dur = (DurabilityPolicy.TRANSIENT_LOCAL if 'transient' in str(e.get('durability', ''))
           else DurabilityPolicy.VOLATILE)
    return QoSProfile(depth=max(depth, 1), history=HistoryPolicy.KEEP_LAST, reliability=rel,
                      durability=dur)


def message_class(type_name: str) -> Any:
    """Return the Python class of a ROS message type such as ``std_msgs/msg/String``."""
    parts = type_name.split('/')
    if len(parts) != 3 or parts[1] != 'msg':
        raise ValueError(f'not a message type name: {type_name!r}')
    try:
        return getattr(importlib.import_module(f'{parts[0]}.msg'), parts[2])
    except (ImportError, AttributeError):
        raise ValueError(f'message type {type_name!r} is not installed') from None


def replay(messages: Sequence[tuple[int, str, bytes]], topics: Mapping[str, TopicInfo], *,
           rate: float = 1.0, loop: bool = False, delay: float = 1.0,
           wait_for_subscribers: float = 0.0) -> None:
    """Publish ``(log_time_ns, topic, cdr)`` messages in order, ``rate`` times as fast.

    ``rate`` 0 publishes as fast as possible. Returns at the end (or on Ctrl-C).
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init()
    node = rclpy.create_node('pc_robust_replay')
    try:
        pubs = {t: node.create_publisher(message_class(info.type), t, qos_of(info.qos))
                for t, info in topics.items()}
        time.sleep(max(delay, 0.0))
        end = time.monotonic() + max(wait_for_subscribers, 0.0)
        while time.monotonic() < end and any(p.get_subscription_count() == 0
                                             for p in pubs.values()):
            time.sleep(0.05)
        t0 = messages[0][0]
        while True:
            start = time.monotonic()
            for t_ns, topic, data in messages:
                if rate > 0:
                    wait = start + (t_ns - t0) * 1e-9 / rate - time.monotonic()
                    if wait > 0:
                        time.sleep(wait)
                pubs[topic].publish(data)
            if not loop:
                break
        # Latched messages stay available to late subscribers for a moment.
        time.sleep(max(delay, 0.0))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
