"""``pc-robust replay``: republish a logged run into ROS 2, for machines without rosbag2.

Messages go out on their original topic names, as the recorded CDR bytes, with
their original relative timing scaled by ``--rate``, and with the reliability and
durability they were recorded with: latched topics (transient_local) stay latched.
A reliable subscriber with enough history that has matched when the replay starts
receives every message, in order, at any rate (flow control: see
:mod:`pc_robust_ros.nodes.replay`). On a full ROS install ``ros2 bag play RUN``
plays the same directory.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pc_robust_ros.nodes.replay import WINDOW_BYTES
from pc_robust_ros.runs import RunReader

from .common import UsageError, number

__all__ = ['add_arguments', 'run']


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of ``pc-robust replay``."""
    p.add_argument('run', metavar='RUN', type=Path, help='a run directory or its .mcap file')
    p.add_argument('--rate', type=number(0.0), default=1.0,
                   help='speed factor on the recorded timing (default 1; 0: as fast as '
                        'possible)')
    p.add_argument('--topics', nargs='+', metavar='TOPIC', default=None,
                   help='replay only these topics (default: all)')
    p.add_argument('--loop', action='store_true', help='start again at the end, until Ctrl-C')
    p.add_argument('--delay', type=number(0.0), default=1.0,
                   help='seconds to wait after creating the publishers, so that subscribers '
                        'discover them (default 1)')
    p.add_argument('--wait-for-subscribers', type=number(0.0), default=0.0, metavar='SECONDS',
                   help='before starting, wait up to SECONDS until every replayed topic has '
                        'a subscriber (default 0: do not wait)')
    p.add_argument('--ack-timeout', type=number(0.0, above=True), default=10.0, metavar='SECONDS',
                   help='how long a reliable subscriber may take to acknowledge the messages '
                        f'in flight (at most {WINDOW_BYTES // 2**20} MB per topic) before the '
                        'replay stops waiting for it (default 10)')


def run(args: argparse.Namespace) -> int:
    """Replay a run; return 0 when done (or on Ctrl-C).

    Raises
    ------
    UsageError
        On a topic that is not in the run, or a run without messages.
    RunLogError
        If the run cannot be read.
    """
    reader = RunReader(args.run)
    for w in reader.warnings:
        print(f'pc-robust replay: warning: {w}', file=sys.stderr)
    topics = dict(reader.topics)
    if args.topics:
        missing = [t for t in args.topics if t not in topics]
        if missing:
            raise UsageError(f'{missing[0]} is not in the run (topics: {", ".join(topics)})')
        topics = {t: topics[t] for t in args.topics}
    messages = [(m.log_time_ns, m.topic, bytes(m.payload))
                for m in reader.messages(list(topics), decode=False)]
    if not messages:
        raise UsageError('the run holds no messages to replay')
    print(f'replaying {len(messages)} messages on {len(topics)} topics from {reader.path} '
          f'at rate {args.rate:g}', file=sys.stderr)
    from pc_robust_ros.nodes.replay import replay

    sent = replay(messages, topics, rate=args.rate, loop=args.loop, delay=args.delay,
                  wait_for_subscribers=args.wait_for_subscribers, ack_timeout=args.ack_timeout)
    print(f'replayed {sum(sent.values())} messages', file=sys.stderr)
    return 0
