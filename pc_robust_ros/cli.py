"""The ``pc-robust`` command line: one entry point, one subcommand per job.

Every subcommand has ``--help``; those whose output a machine reads take
``--json``. Bad input ends with exit code 2 and a one-line error on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from . import __version__
from .core.config import ConfigError, default_params_file, load_model, read_parameters
from .core.galerkin import galerkin
from .core.pc import generate_expansion

__all__ = ['main', 'build_parser']

EXIT_BAD_INPUT = 2


class UsageError(Exception):
    """Bad input from the user: reported in one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2
        self.exit(EXIT_BAD_INPUT, f'{self.prog}: error: {message}\n')


def _params_arg(p: argparse.ArgumentParser, node: str | None = 'pc_synthesis') -> None:
    p.add_argument('--params', metavar='FILE', type=Path, default=None,
                   help='ROS parameter YAML with the model (default: the installed '
                        'config/f16.yaml)')
    if node is not None:
        p.add_argument('--node', metavar='NAME', default=node,
                       help=f'node section of the file to read (default: {node})')


def _json_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument('--json', action='store_true', help='print machine-readable JSON')


def _params_file(args: argparse.Namespace) -> Path:
    return args.params if args.params is not None else default_params_file()


def _print_json(obj: Any) -> None:
    json.dump(obj, sys.stdout, indent=2, sort_keys=False, allow_nan=False, default=str)
    sys.stdout.write('\n')


# -- model --------------------------------------------------------------------

def _model_report(path: Path, node: str | None, order: int, truncation: str) -> dict[str, Any]:
    model = load_model(path, node)
    pc = generate_expansion(order, model.densities, truncation)
    gal = galerkin(model, pc)
    n, m, terms = model.n, model.m, pc.size
    block = 2 * n + m
    return {
        'params_file': str(path),
        'model_hash': model.hash,
        'states': list(model.states),
        'inputs': list(model.inputs),
        'parameters': [{'name': p.name, 'density': p.density.spec(),
                        'family': p.density.family, 'support': list(p.density.support)}
                       for p in model.parameters],
        'dependence': ('affine' if model.affine else
                       'polynomial' if model.structure.polynomial else 'non-polynomial'),
        'terms': [t.label for t in model.structure.terms],
        'order': order,
        'truncation': truncation,
        'basis_terms': terms,
        'Abar_shape': list(gal.Abar.shape),
        'Bbar_shape': list(gal.Bbar.shape),
        'Qbar_shape': list(gal.Qbar.shape),
        'Rbar_shape': list(gal.Rbar.shape),
        'galerkin_commutator': gal.commutator,
        'splits_exactly': gal.commuting,
        'dense_lmi_size': terms * block,
        'split_lmi_blocks': terms if gal.commuting else None,
        'split_block_size': block if gal.commuting else None,
        'summary': model.summary(),
    }


def _print_model_report(r: dict[str, Any]) -> None:
    print(f'model file: {r["params_file"]}')
    print(r['summary'])
    print(f'polynomial chaos: order {r["order"]}, {r["truncation"]} truncation, '
          f'{r["basis_terms"]} basis terms')
    sh = {k: 'x'.join(map(str, r[f'{k}_shape'])) for k in ('Abar', 'Bbar', 'Qbar', 'Rbar')}
    print(f'Galerkin matrices: Abar {sh["Abar"]}, Bbar {sh["Bbar"]}, '
          f'Qbar {sh["Qbar"]}, Rbar {sh["Rbar"]}')
    print(f'Theorem 3 LMI as written: one block of size {r["dense_lmi_size"]}')
    if r['splits_exactly']:
        print(f'Galerkin matrices commute (|[T_i, T_j]| = {r["galerkin_commutator"]:.1e}): '
              f'the LMI splits exactly into {r["split_lmi_blocks"]} blocks of size '
              f'{r["split_block_size"]}')
    else:
        print(f'Galerkin matrices do not commute (|[T_i, T_j]| = '
              f'{r["galerkin_commutator"]:.2f}): the coupled LMI is needed')


def cmd_model(args: argparse.Namespace) -> int:
    """Print the model summary and the sizes of its Galerkin matrices."""
    r = _model_report(_params_file(args), args.node, args.order, args.truncation)
    if args.json:
        _print_json(r)
    else:
        _print_model_report(r)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """Run the main job on the embedded F-16 default."""
    path = _params_file(args)
    params = read_parameters(path, 'pc_synthesis')
    order = int(params.get('order', 5))
    print(f'== pc-robust demo: the F-16 model of {path.name} ==')
    _print_model_report(_model_report(path, 'pc_synthesis', order, 'total'))
    return 0


# -- parser ---------------------------------------------------------------------

Command = Callable[[argparse.Namespace], int]


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``pc-robust``."""
    parser = _Parser(prog='pc-robust', description=(
        'Robust state-feedback design for linear systems with random parameters, '
        'certified by polynomial chaos (Bhattacharya, "Robust State Feedback Control '
        'Design with Probabilistic System Parameters").'))
    parser.add_argument('--version', action='version', version=f'%(prog)s {__version__}')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', parser_class=_Parser)
    sub.required = True

    p = sub.add_parser('model', help='show a model and the sizes of its Galerkin matrices',
                       description=cmd_model.__doc__)
    _params_arg(p)
    p.add_argument('--order', type=int, default=5, help='polynomial-chaos order (default 5)')
    p.add_argument('--truncation', choices=('total', 'tensor'), default='total',
                   help='basis truncation (default total)')
    _json_arg(p)
    p.set_defaults(func=cmd_model)

    p = sub.add_parser('demo', help='run the main job on the embedded F-16 default',
                       description=cmd_demo.__doc__)
    _params_arg(p, node=None)
    p.set_defaults(func=cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``pc-robust``; return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (ConfigError, UsageError, ValueError, FileNotFoundError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f'pc-robust {args.command}: error: {msg}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
