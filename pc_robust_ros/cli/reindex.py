"""``pc-robust reindex``: make a run cut off by a crash a complete rosbag2 run again.

The counterpart of ``ros2 bag reindex``: every message of every complete chunk is
kept, the original file stays beside the new one (``<file>.orig``) unless
``--discard-original``, and a second run on a complete run changes nothing.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pc_robust_ros.runs.reindex import reindex

__all__ = ['add_arguments', 'run']


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of ``pc-robust reindex``."""
    p.add_argument('runs', metavar='RUN', nargs='+', type=Path,
                   help='a run directory (or its .mcap file)')
    p.add_argument('--discard-original', action='store_true',
                   help='remove the cut-off original once the rebuilt file is verified '
                        '(default: keep it as <file>.orig)')
    p.add_argument('--salvage', action='store_true',
                   help='also rebuild a corrupt file from its records before the damage')
    p.add_argument('--json', action='store_true', help='print one JSON object per run')


def run(args: argparse.Namespace) -> int:
    """Reindex each run; print what was done. Exit 0 when every run is complete afterwards.

    Raises
    ------
    RunLogError
        For the first run that cannot be made complete (it is left as it was).
    """
    for path in args.runs:
        r = reindex(path, keep_original=not args.discard_original, salvage=args.salvage)
        if args.json:
            print(json.dumps({'run': str(r.directory), 'mcap': str(r.mcap), 'action': r.action,
                              'messages': r.messages, 'chunks': r.chunks,
                              'original_size': r.original_size, 'kept_size': r.kept_size,
                              'damage': r.damage,
                              'original': None if r.original is None else str(r.original)}))
        else:
            print(r.summary())
        sys.stdout.flush()
    return 0
