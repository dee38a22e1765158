"""Republish recorded messages on their topics, in order and without loss (``pc-robust replay``).

The ROS side of ``pc-robust replay``; reading the run is :mod:`pc_robust_ros.runs`.

Why a naive replay loses messages: a publisher with the recorded ``KEEP_LAST``
depth (10 for the simulator's states) drops its oldest unacknowledged samples as
soon as a subscriber falls more than 10 messages behind, however reliable both
ends are; as fast as possible (rate 0) that happens within the first second
(measured: 342 of 600 states messages arrived at a KEEP_ALL subscriber). Here every
reliable topic is published with ``KEEP_ALL`` history, which never overwrites a
sample a subscriber has not acknowledged (measured: 600 of 600, at rate 0 and 1).
Memory stays bounded by flow control: once :data:`WINDOW_BYTES` of a topic are in
flight, the replay waits until every matched subscriber has acknowledged them
(:meth:`rclpy.publisher.Publisher.wait_for_all_acked`). Reliability and durability
are the recorded ones, so latched topics stay latched; at the end the replay waits
for the last acknowledgements before it leaves.

What a subscriber can rely on: one that is reliable, keeps enough history
(``KEEP_ALL``, or a depth at least the topic's message count when it may fall
behind) and has matched when the replay starts receives every message of the
topic, in order, at any rate. One that is best effort may lose messages, and the
replay says so on start-up; one that keeps a small depth may too, but a
subscriber's history is not announced in DDS discovery, so that cannot be seen
from here.
"""

from __future__ import annotations

import importlib
import sys
import time
from collections.abc import Mapping, Sequence
from typing import IO, Any

from pc_robust_ros.runs import TopicInfo
from pc_robust_ros.runs.errors import MessageError

__all__ = ['replay', 'qos_of', 'publisher_qos', 'message_class', 'loss_warnings',
           'WINDOW_BYTES']

#: Bytes of a reliable topic that may be in flight before the replay waits for acknowledgements.
#: Large on purpose: a writer that stops and waits is acknowledged only at its next periodic
#: heartbeat (Fast DDS: every 3 s), so a small window would slow the replay down (measured:
#: 40 s instead of 7 s for 1805 messages with a window of 64 messages).
WINDOW_BYTES = 64 * 2**20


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


def publisher_qos(entries: tuple[dict[str, Any], ...]) -> Any:
    """Return the replay's publisher QoS: the recorded one, with KEEP_ALL history if reliable.

    KEEP_ALL never overwrites a sample that a subscriber has not acknowledged; the
    recorded reliability and durability are kept, so subscribers match as they did.
    """
    from rclpy.qos import HistoryPolicy, ReliabilityPolicy

    qos = qos_of(entries)
    if qos.reliability == ReliabilityPolicy.RELIABLE:
        qos.history = HistoryPolicy.KEEP_ALL
    return qos


def message_class(type_name: str) -> Any:
    """Return the Python class of a ROS message type such as ``std_msgs/msg/String``."""
    parts = type_name.split('/')
    if len(parts) != 3 or parts[1] != 'msg':
        raise MessageError(f'not a message type name: {type_name!r}')
    try:
        return getattr(importlib.import_module(f'{parts[0]}.msg'), parts[2])
    except (ImportError, AttributeError):
        raise MessageError(f'message type {type_name!r} is not installed') from None


#: The node name of an endpoint whose node's graph information has not arrived yet.
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
#: Seconds to wait for the names of subscribers that discovery has not named yet.
NAME_PATIENCE = 2.0


def _named_subscriptions(node: Any, topic: str, patience: float = NAME_PATIENCE) -> list[Any]:
    """Return the topic's subscriptions, waiting up to ``patience`` s for unnamed ones.

    DDS discovers an endpoint before the ROS graph message that names its node: under
    load the name reads ``_NODE_NAME_UNKNOWN_`` for a while (seen in 2 of 2 loaded runs
    of test_replay). The graph cache fills in by itself, without spinning.
    """
    end = time.monotonic() + patience
    while True:
        subs = node.get_subscriptions_info_by_topic(topic)
        if all(s.node_name != UNKNOWN_NODE for s in subs) or time.monotonic() >= end:
            return subs
        time.sleep(0.05)


def loss_warnings(node: Any, topics: Mapping[str, TopicInfo]) -> list[str]:
    """Return why a matched subscriber (or a best-effort topic) may not receive everything.

    Only reliability is announced in discovery; a subscriber's history depth is not.
    """
    from rclpy.qos import ReliabilityPolicy

    out = []
    for topic, info in topics.items():
        if qos_of(info.qos).reliability == ReliabilityPolicy.BEST_EFFORT:
            out.append(f'{topic} was recorded best effort and is replayed so: delivery is not '
                       'guaranteed')
            continue
        for sub in _named_subscriptions(node, topic):
            if sub.node_name == node.get_name():
                continue
            who = (f'{sub.node_namespace.rstrip("/")}/{sub.node_name}'
                   if sub.node_name != UNKNOWN_NODE else 'a subscriber (its node not yet named)')
            if sub.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT:
                out.append(f'{who} subscribes to {topic} best effort: it may lose messages')
    return out


def replay(messages: Sequence[tuple[int, str, bytes]], topics: Mapping[str, TopicInfo], *,
           rate: float = 1.0, loop: bool = False, delay: float = 1.0,
           wait_for_subscribers: float = 0.0, ack_timeout: float = 10.0,
           stream: IO[str] | None = sys.stderr) -> dict[str, int]:
    """Publish ``(log_time_ns, topic, cdr)`` messages in order, ``rate`` times as fast.

    ``rate`` 0 publishes as fast as the subscribers acknowledge. Returns the number
    of messages published per topic (at the end, or on Ctrl-C).
    """
    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import ExternalShutdownException

    sent = dict.fromkeys(topics, 0)
    rclpy.init()
    node = rclpy.create_node('pc_robust_replay')
    try:
        pubs = {t: node.create_publisher(message_class(info.type), t, publisher_qos(info.qos))
                for t, info in topics.items()}
        time.sleep(max(delay, 0.0))
        end = time.monotonic() + max(wait_for_subscribers, 0.0)
        while time.monotonic() < end and any(p.get_subscription_count() == 0
                                             for p in pubs.values()):
            time.sleep(0.05)
        if stream is not None:
            for w in loss_warnings(node, topics):
                print(f'pc-robust replay: warning: {w}', file=stream)
        patience = Duration(seconds=ack_timeout)
        stalled: set[str] = set()
        in_flight = dict.fromkeys(topics, 0)  # bytes published since the last settle

        def settle(topic: str) -> None:
            # Flow control: wait until the subscribers have this topic's messages.
            if topic in stalled or not pubs[topic].wait_for_all_acked(patience):
                if topic not in stalled and stream is not None:
                    print(f'pc-robust replay: warning: a subscriber of {topic} acknowledged '
                          f'nothing for {ack_timeout:g} s; {topic} goes on without waiting for '
                          'it', file=stream)
                stalled.add(topic)
            in_flight[topic] = 0

        t0 = messages[0][0]
        while True:
            start = time.monotonic()
            for t_ns, topic, data in messages:
                if rate > 0:
                    wait = start + (t_ns - t0) * 1e-9 / rate - time.monotonic()
                    if wait > 0:
                        time.sleep(wait)
                pubs[topic].publish(data)
                sent[topic] += 1
                in_flight[topic] += len(data)
                if in_flight[topic] >= WINDOW_BYTES:
                    settle(topic)
            if not loop:
                break
        for topic in pubs:
            settle(topic)
        # Latched messages stay available to late subscribers for a moment.
        time.sleep(max(delay, 0.0))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return sent
