"""``pc-robust replay``: republish a logged run into ROS 2, for machines without rosbag2.

Messages go out on their original topic names, as the recorded CDR bytes, with
their original relative timing scaled by ``--rate``, and with the QoS they were
recorded with: latched topics (transient_local) stay latched. On a full ROS
install ``ros2 bag play RUN`` plays the same directory.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path
from typing import Any

__all__ = ['add_arguments', 'run', 'qos_of', 'message_class']


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of ``pc-robust replay``."""
    p.add_argument('run', metavar='RUN', type=Path, help='a run directory or its .mcap file')
    p.add_argument('--rate', type=float, default=1.0,
                   help='speed factor on the recorded timing (default 1; 0: as fast as '
                        'possible)')
    p.add_argument('--topics', nargs='+', metavar='TOPIC', default=None,
                   help='replay only these topics (default: all)')
    p.add_argument('--loop', action='store_true', help='start again at the end, until Ctrl-C')
    p.add_argument('--delay', type=float, default=1.0,
                   help='seconds to wait after creating the publishers, so that subscribers '
                        'discover them (default 1)')
    p.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='SECONDS',
                   help='before starting, wait up to SECONDS until every replayed topic has '
                        'a subscriber (default 0: do not wait)')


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


def run(args: argparse.Namespace) -> int:
    """Replay a run; return 0 when done (or on Ctrl-C)."""
    from .core.runlog import RunLogError, RunReader

    if args.rate < 0:
        raise ValueError(f'--rate must be >= 0, got {args.rate}')
    try:
        reader = RunReader(args.run)
    except RunLogError as exc:
        raise ValueError(str(exc)) from None
    for w in reader.warnings:
        print(f'pc-robust replay: warning: {w}', file=sys.stderr)
    topics = dict(reader.topics)
    if args.topics:
        missing = [t for t in args.topics if t not in topics]
        if missing:
            raise ValueError(f'{missing[0]} is not in the run (topics: {", ".join(topics)})')
        topics = {t: topics[t] for t in args.topics}
    messages = [(m.log_time_ns, m.topic, bytes(m.payload))
                for m in reader.messages(list(topics), decode=False)]
    if not messages:
        raise ValueError('the run holds no messages to replay')

    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init()
    node = rclpy.create_node('pc_robust_replay')
    try:
        pubs = {t: node.create_publisher(message_class(info.type), t, qos_of(info.qos))
                for t, info in topics.items()}
        print(f'replaying {len(messages)} messages on {len(pubs)} topics from {reader.path} '
              f'at rate {args.rate:g}', file=sys.stderr)
        time.sleep(max(args.delay, 0.0))
        end = time.monotonic() + max(args.wait_for_subscribers, 0.0)
        while time.monotonic() < end and any(p.get_subscription_count() == 0
                                             for p in pubs.values()):
            time.sleep(0.05)
        t0 = messages[0][0]
        while True:
            start = time.monotonic()
            for t_ns, topic, data in messages:
                if args.rate > 0:
                    delay = start + (t_ns - t0) * 1e-9 / args.rate - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                pubs[topic].publish(data)
            if not args.loop:
                break
        # Latched messages stay available to late subscribers for a moment.
        time.sleep(max(args.delay, 0.0))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
