"""What every ``pc-robust`` subcommand shares: the parser, the file options, JSON output.

Bad input ends with exit code 2 and a one-line error on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from pc_robust_ros.core import PcRobustError, UncertainModel
from pc_robust_ros.params import (
    ConfigError,
    default_params_file,
    default_settings_file,
    model_from_parameters,
    read_parameters,
    read_sections,
    resolved_model_parameters,
)
from pc_robust_ros.params.ros_yaml import applies

__all__ = ['EXIT_BAD_INPUT', 'UsageError', 'Parser', 'params_arg', 'json_arg', 'params_files',
           'params_file', 'FileParameters', 'read_files', 'print_json']

EXIT_BAD_INPUT = 2


class UsageError(PcRobustError, ValueError):
    """Bad input from the user: reported in one line, exit code 2."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit code 2."""

    def error(self, message: str) -> NoReturn:  # noqa: D102 - argparse's
        self.exit(EXIT_BAD_INPUT, f'{self.prog}: error: {message}\n')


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
        """Return the model (that of ``model_file``, when the parameters name one)."""
        return model_from_parameters(resolved_model_parameters(self.parameters, self.node))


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
