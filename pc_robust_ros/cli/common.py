"""What every ``pc-robust`` subcommand shares: the parser, the file options, JSON output.

Bad input ends with exit code 2 and a one-line error on stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from pc_robust_ros.core import PcRobustError, UncertainModel
from pc_robust_ros.params import (
    ConfigError,
    Setting,
    default_params_file,
    default_settings_file,
    read_parameters,
    read_sections,
    resolved_model,
)
from pc_robust_ros.params.ros_yaml import applies

__all__ = ['EXIT_BAD_INPUT', 'UsageError', 'Parser', 'params_arg', 'json_arg', 'params_files',
           'params_file', 'FileParameters', 'read_files', 'print_json', 'setting_type',
           'number']

EXIT_BAD_INPUT = 2


class UsageError(PcRobustError, ValueError):
    """Bad input from the user: reported in one line, exit code 2."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit code 2."""

    def error(self, message: str) -> NoReturn:  # noqa: D102 - argparse's
        self.exit(EXIT_BAD_INPUT, f'{self.prog}: error: {message}\n')


def setting_type(setting: Setting) -> Callable[[str], Any]:
    """Return an argparse ``type`` that checks a flag as the node checks its parameter.

    One owner per value: the flag is the :class:`Setting` of the parameter table, with
    its range and its message (``--order 5000``: ``order must be <= 60``).
    """
    def parse(text: str) -> Any:
        try:
            return setting.check(text)
        except ConfigError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = setting.type
    return parse


def number(low: float | None = None, *, above: bool = False) -> Callable[[str], float]:
    """Return an argparse ``type``: a finite number, at least ``low`` (above it: ``above``)."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'expected a number, got {text!r}') from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f'expected a finite number, got {text!r}')
        if low is not None and (value <= low if above else value < low):
            raise argparse.ArgumentTypeError(f'must be {">" if above else ">="} {low:g}, got '
                                             f'{text}')
        return value

    parse.__name__ = 'number'
    return parse


def params_arg(p: argparse.ArgumentParser, node: bool = True) -> None:
    """Add ``--params FILE`` (repeatable) and ``--node NAME`` to a subcommand."""
    p.add_argument('--params', metavar='FILE', type=Path, action='append', default=None,
                   help='ROS parameter YAML: a model file, a settings file, a ros2 param dump; '
                        'repeat to combine, later files first for the same section kind '
                        '(default: the installed config/f16.yaml and config/nodes.yaml)')
    if node:
        p.add_argument('--node', metavar='NAME', default=None,
                       help='read the section of this node (its name, in any namespace, or '
                            'a fully qualified /ns/name) over the /** section (default: the '
                            "/** section; a ros2 param dump's only section)")


def json_arg(p: argparse.ArgumentParser) -> None:
    """Add ``--json`` to a subcommand."""
    p.add_argument('--json', action='store_true', help='print machine-readable JSON')


def params_files(args: argparse.Namespace) -> list[Path]:
    """Return the ``--params`` files, or the installed model and node settings."""
    if args.params:
        return list(args.params)
    return [default_params_file(), default_settings_file()]


def params_file(args: argparse.Namespace) -> Path:
    """Return the model file: the first ``--params`` file, or the installed F-16."""
    return args.params[0] if args.params else default_params_file()


@dataclass(frozen=True)
class FileParameters:
    """What a command read: the files, the node section used (if any), the parameters."""

    files: list[Path]
    node: str | None
    parameters: dict[str, Any]

    @property
    def names(self) -> str:
        """Return the file names, for a header line."""
        return ' + '.join(f.name for f in self.files)

    def model(self) -> UncertainModel:
        """Return the model (that of ``model_file``, when the parameters name one).

        Raises
        ------
        ConfigError
            Naming the files and the field.
        """
        try:
            return resolved_model(self.parameters, self.node)
        except ConfigError as exc:
            where = ', '.join(map(str, self.files))
            raise ConfigError(str(exc) if where in str(exc) else f'{where}: {exc}') from None


def read_files(args: argparse.Namespace) -> FileParameters:
    """Read the ``--params`` files for ``--node`` as a node would.

    Without ``--node``, the wildcard sections are read; a file with one node section
    and no wildcard one (a ``ros2 param dump``) gives that section.

    Raises
    ------
    ConfigError
        If a file is malformed, or ``--node`` names a node that no section names.
    """
    files = params_files(args)
    sections = [s for f in files for s in read_sections(f)]
    named = [s for s in sections if not s.wildcard]
    node = getattr(args, 'node', None)
    if node is None:
        if len(named) == 1 and len(sections) == 1:
            node = named[0].key  # a ros2 param dump: its node's section
    elif not any(applies(s.key, node) for s in named):
        have = ', '.join(s.key for s in named) or 'none'
        hint = ''
        if default_settings_file() not in files:
            hint = f"; the package's node settings are in {default_settings_file()}"
        raise ConfigError(f'no section for node {node!r} in {", ".join(map(str, files))} '
                          f'(node sections: {have}){hint}')
    return FileParameters(files, node, read_parameters(files, node, any_namespace=True))


def print_json(obj: Any) -> None:
    """Print ``obj`` as indented JSON on stdout (non-finite numbers are an error)."""
    json.dump(obj, sys.stdout, indent=2, sort_keys=False, allow_nan=False, default=str)
    sys.stdout.write('\n')
