"""The ``pc-robust`` command line: one entry point, one subcommand per job.

Every subcommand has ``--help``; those whose output a machine reads take
``--json``. Bad input ends with exit code 2 and a one-line error on stderr.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from types import ModuleType

from pc_robust_ros import __version__
from pc_robust_ros.core import PcRobustError

from . import certify, compare, demo, design, figure, model, reindex, replay, tradeoff
from .common import EXIT_BAD_INPUT, Parser

__all__ = ['main', 'build_parser']


def _first_line(module: ModuleType) -> str:
    return (module.__doc__ or '').strip().splitlines()[0]


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``pc-robust``."""
    parser = Parser(prog='pc-robust', description=(
        'Robust state-feedback design for linear systems with random parameters, '
        'certified by polynomial chaos (Bhattacharya, "Robust State Feedback Control '
        'Design with Probabilistic System Parameters").'))
    parser.add_argument('--version', action='version', version=f'%(prog)s {__version__}')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', parser_class=Parser)
    sub.required = True

    p = sub.add_parser('model', help='show a model and the sizes of its Galerkin matrices',
                       description=model.run.__doc__)
    model.add_arguments(p)
    p.set_defaults(func=model.run)

    p = sub.add_parser('synthesize', help='design a robust gain (Theorems 2 and 3, MC, '
                       'worst case)', description=design.run_synthesize.__doc__)
    design.add_synthesize_arguments(p)
    p.set_defaults(func=design.run_synthesize)

    p = sub.add_parser('analyze', help='certify a given gain (Theorem 1)',
                       description=design.run_analyze.__doc__)
    design.add_analyze_arguments(p)
    p.set_defaults(func=design.run_analyze)

    p = sub.add_parser('certify', help='the largest boxes a given gain is certified on',
                       description=certify.run.__doc__)
    certify.add_arguments(p)
    p.set_defaults(func=certify.run)

    p = sub.add_parser('tradeoff', help='the cost-risk curve: the best certified cost for '
                       'each probability of violation', description=_first_line(tradeoff))
    tradeoff.add_arguments(p)
    p.set_defaults(func=tradeoff.run)

    p = sub.add_parser('figure', help="reproduce the paper's figure: PC against Monte Carlo",
                       description="Reproduce the seed paper's figure: ||P*|| and tr Y* against "
                       'problem size for PC orders and Monte-Carlo sample sizes, with the '
                       'worst-case limit, solve times and certified mass.')
    figure.add_arguments(p)
    p.set_defaults(func=figure.run)

    p = sub.add_parser('compare', help='compare the logged runs of several designs',
                       description=_first_line(compare))
    compare.add_arguments(p)
    p.set_defaults(func=compare.run)

    p = sub.add_parser('replay', help='republish a logged run into ROS 2 (no rosbag2 needed)',
                       description=_first_line(replay).rstrip('.') + '.')
    replay.add_arguments(p)
    p.set_defaults(func=replay.run)

    p = sub.add_parser('reindex', help='make a run cut off by a crash a complete rosbag2 run',
                       description=_first_line(reindex))
    reindex.add_arguments(p)
    p.set_defaults(func=reindex.run)

    p = sub.add_parser('demo', help='run the main job on the embedded F-16 default',
                       description=demo.run.__doc__)
    demo.add_arguments(p)
    p.set_defaults(func=demo.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``pc-robust``; return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except PcRobustError as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f'pc-robust {args.command}: error: {msg}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except MemoryError as exc:
        # numpy's _ArrayMemoryError says how much it could not allocate.
        msg = str(exc).splitlines()[0] if str(exc) else 'the machine has no memory left'
        print(f'pc-robust {args.command}: error: out of memory: {msg}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # The reader of our output went away (| head): quietly stop writing.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == '__main__':
    sys.exit(main())
