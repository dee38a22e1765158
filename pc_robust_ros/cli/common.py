"""What every ``pc-robust`` subcommand shares: the parser, the file options, JSON output.

Bad input ends with exit code 2 and a one-line error on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, NoReturn

from pc_robust_ros.core import PcRobustError
from pc_robust_ros.params import default_params_file

__all__ = ['EXIT_BAD_INPUT', 'UsageError', 'Parser', 'params_arg', 'json_arg', 'params_file',
           'print_json']

EXIT_BAD_INPUT = 2


class UsageError(PcRobustError, ValueError):
    """Bad input from the user: reported in one line, exit code 2."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit code 2."""

    def error(self, message: str) -> NoReturn:  # noqa: D102 - argparse's
        self.exit(EXIT_BAD_INPUT, f'{self.prog}: error: {message}\n')


def params_arg(p: argparse.ArgumentParser, node: str | None = 'pc_synthesis') -> None:
    """Add ``--params FILE`` (and ``--node NAME``) to a subcommand."""
    p.add_argument('--params', metavar='FILE', type=Path, default=None,
                   help='ROS parameter YAML with the model (default: the installed '
                        'config/f16.yaml)')
    if node is not None:
        p.add_argument('--node', metavar='NAME', default=node,
                       help=f'node section of the file to read (default: {node})')


def json_arg(p: argparse.ArgumentParser) -> None:
    """Add ``--json`` to a subcommand."""
    p.add_argument('--json', action='store_true', help='print machine-readable JSON')


def params_file(args: argparse.Namespace) -> Path:
    """Return the ``--params`` file, or the installed default model file."""
    return args.params if args.params is not None else default_params_file()


def print_json(obj: Any) -> None:
    """Print ``obj`` as indented JSON on stdout (non-finite numbers are an error)."""
    json.dump(obj, sys.stdout, indent=2, sort_keys=False, allow_nan=False, default=str)
    sys.stdout.write('\n')
