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

import numpy as np

from . import __version__
from .core.config import (
    ConfigError,
    default_params_file,
    load_model,
    model_from_parameters,
    read_parameters,
)
from .core.galerkin import galerkin
from .core.pc import generate_expansion
from .core.result import SynthesisResult
from .core.settings import SYNTHESIS_SETTINGS, design_arguments, resolve_settings
from .core.synthesis import SynthesisError, analyze, synthesize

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
    """Run the main job on the embedded F-16 default: ROS nodes, runs, comparison."""
    from .demo import run_demo

    return run_demo(_params_file(args).resolve(), args.runs, args.timeout)


# -- synthesize / analyze -------------------------------------------------------------

#: CLI flags of ``synthesize`` and the settings they override.
_SYNTH_FLAGS = {
    'method': 'method', 'order': 'order', 'truncation': 'truncation', 'samples': 'samples',
    'seed': 'seed', 'objective': 'objective', 'theorem': 'theorem',
    'decay_rate': 'decay_rate', 'maximize_decay': 'maximize_decay',
    'cost_bound': 'cost_bound', 'formulation': 'formulation', 'reduce': 'reduce',
    'scenario_beta': 'scenario_beta',
}


def _design_args(p: argparse.ArgumentParser, theorem: bool = True) -> None:
    tab = {s.name: s for s in SYNTHESIS_SETTINGS}
    p.add_argument('--method', choices=tab['method'].choices, help=tab['method'].description)
    p.add_argument('--order', type=int, help=tab['order'].description)
    p.add_argument('--truncation', choices=tab['truncation'].choices,
                   help=tab['truncation'].description)
    p.add_argument('--samples', type=int, help=tab['samples'].description)
    p.add_argument('--seed', type=int, help=tab['seed'].description)
    p.add_argument('--formulation', choices=tab['formulation'].choices,
                   help=tab['formulation'].description)
    p.add_argument('--no-reduce', dest='reduce', action='store_const', const=False,
                   default=None, help='impose the LMI at every node or sample (no hull reduction)')
    p.add_argument('--solver', choices=('auto', 'clarabel', 'cvxopt'), default='auto',
                   help='conic solver: auto (Clarabel, then cvxopt), clarabel or cvxopt')
    p.add_argument('--scenario-beta', type=float, help=tab['scenario_beta'].description)
    if theorem:
        p.add_argument('--objective', choices=tab['objective'].choices,
                       help=tab['objective'].description)
        p.add_argument('--theorem', type=int, choices=(2, 3), help=tab['theorem'].description)
        p.add_argument('--decay-rate', type=float, help=tab['decay_rate'].description)
        p.add_argument('--maximize-decay', action='store_const', const=True, default=None,
                       help=tab['maximize_decay'].description)
        p.add_argument('--cost-bound', type=float, help=tab['cost_bound'].description)


def _settings(args: argparse.Namespace) -> tuple[Any, dict[str, Any], Path]:
    """Return the model, the resolved synthesis settings and the parameter file."""
    path = _params_file(args)
    params = read_parameters(path, args.node)
    model = model_from_parameters(params)
    over = {k: getattr(args, a) for a, k in _SYNTH_FLAGS.items() if getattr(args, a, None)
            is not None}
    settings = resolve_settings(SYNTHESIS_SETTINGS, params, over)
    return model, settings, path


def _fmt_matrix(M: Any, indent: str) -> str:
    rows = np.atleast_2d(np.asarray(M, dtype=float))
    return ('\n' + indent).join('[' + ', '.join(f'{v: .6g}' for v in r) + ']' for r in rows)


def print_result(r: SynthesisResult, model: Any, what: str) -> None:
    """Print a result as a short table."""
    b = r.blocks
    v = r.verification
    print(what)
    print(f'  status        {r.status} ({r.solver})')
    if r.reason:
        print(f'  notes         {r.reason}')
    if r.K is not None and r.trace_y is not None:
        print(f'  tr Y          {r.trace_y:.6f}')
    if r.p_norm is not None:
        print(f'  ||P||         {r.p_norm:.6g}')
    if r.alpha is not None:
        print(f'  alpha         {r.alpha:.6g}  (decay rate of E[x^T P x] that P certifies)')
    if r.K is not None:
        print(f'  K             {_fmt_matrix(r.K, " " * 16)}')
    pts = b.get('points')
    kept = b.get('hull_vertices')
    sizes = sorted(set(b.get('sizes', [])))
    shared = ', '.join(f'{k} {v}' for k, v in b.get('shared', {}).items())
    line = (f'{b.get("count")} x size {"/".join(map(str, sizes))}'
            + (f' + shared: {shared}' if shared else ''))
    if pts is not None and kept is not None:
        line += f'; {pts} points -> {kept} hull vertices ({b.get("reduction")})'
    elif pts is not None:
        line += f'; {pts} points, no reduction'
    print(f'  blocks        {line}')
    print(f'  formulation   {r.formulation}' + (f' ({b["choice"]})' if 'choice' in b else ''))
    if r.certified_region:
        cr = r.certified_region
        bounds = cr.get('bounds')
        where = (' x '.join(f'[{lo:.6g}, {hi:.6g}]' for lo, hi in bounds) + ': ') if bounds \
            else ''
        mass = '' if r.certified_mass is None else f', probability {r.certified_mass:.6g}'
        print(f'  certified     {where}{cr.get("description")}{mass} '
              f'({cr.get("mass_method")})')
    if r.scenario_epsilon is not None:
        beta = v.get('scenario_beta')
        conf = f'1 - {beta:g}' if beta is not None else '1 - beta'
        print(f'  scenario      P(a new plant violates the LMI) <= {r.scenario_epsilon:.4g} '
              f'with confidence {conf} (Calafiore-Campi, {v.get("scenario_decision_variables")}'
              ' decision variables)')
    if r.worst_case_gap is not None:
        print(f'  worst case    {100 * r.worst_case_gap:.4g}% less conservative than the '
              'worst-case (vertex) design')
    if 'max_real_eig' in v:
        stable = 'robustly stable' if v['robustly_stable'] else 'NOT stable everywhere'
        print(f'  verification  max Re eig(A+BK) = {v["max_real_eig"]:.6g} on the '
              f'{v["verification_set"]}: {stable}')
        print(f'                E[tr P_Δ(K)] = {v["expected_cost"]:.6g} '
              f'({v["expected_cost_method"]})')
    if 'lmi_residual' in v:
        print(f'                LMI residual (largest eigenvalue) {v["lmi_residual"]:.3g}')
    print(f'  solve         {r.solve_time_s * 1e3:.1f} ms, {r.n_variables} variables')


def cmd_synthesize(args: argparse.Namespace) -> int:
    """Design an EMS-stabilising gain (Theorem 3 by default) and verify it."""
    model, st, path = _settings(args)
    try:
        r = synthesize(model, st['method'], solver=args.solver, **design_arguments(st))
    except SynthesisError as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        _print_json(r.to_dict())
    else:
        head = (f'{path.name} (model {model.hash}): method {st["method"]}, theorem '
                f'{st["theorem"]}, objective {st["objective"]}')
        print_result(r, model, head)
    return 0 if r.ok else 1


def read_gain(path: Path, m: int, n: int) -> np.ndarray:
    """Read K from a synthesize JSON (key "K"), a JSON matrix or a text matrix."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise UsageError(f'cannot read gain file {path}: {exc.strerror}') from None
    try:
        data = json.loads(text)
        K = data['K'] if isinstance(data, dict) else data
        if K is None:
            raise UsageError(f'{path}: the result holds no gain (status {data.get("status")})')
    except json.JSONDecodeError:
        try:
            K = [[float(x) for x in line.replace(',', ' ').split()]
                 for line in text.splitlines() if line.strip() and not line.startswith('#')]
        except ValueError:
            raise UsageError(f'{path}: not JSON and not a matrix of numbers') from None
    try:
        arr = np.array(K, dtype=float)
    except (TypeError, ValueError):
        raise UsageError(f'{path}: K is not a numeric matrix') from None
    if arr.ndim != 2 or arr.shape != (m, n):
        got = 'x'.join(map(str, arr.shape))
        raise UsageError(f'K must be {m}x{n} (inputs x states), got {got}')
    if not np.all(np.isfinite(arr)):
        raise UsageError('K has entries that are not finite')
    return arr


def cmd_analyze(args: argparse.Namespace) -> int:
    """Certify EMS stability of a given gain with the largest decay rate (Theorem 1)."""
    model, st, path = _settings(args)
    K = read_gain(args.gain, model.m, model.n)
    r = analyze(model, K, st['method'], order=st['order'], truncation=st['truncation'],
                samples=st['samples'], seed=st['seed'], formulation=st['formulation'],
                reduce=st['reduce'], solver=args.solver, scenario_beta=st['scenario_beta'])
    if args.json:
        _print_json(r.to_dict())
    else:
        print_result(r, model, f'{path.name} (model {model.hash}): Theorem 1 analysis, '
                                f'method {st["method"]}')
    return 0 if r.ok else 1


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

    p = sub.add_parser('synthesize', help='design a robust gain (Theorems 2 and 3, MC, '
                       'worst case)', description=cmd_synthesize.__doc__)
    _params_arg(p)
    _design_args(p)
    _json_arg(p)
    p.set_defaults(func=cmd_synthesize)

    p = sub.add_parser('analyze', help='certify a given gain (Theorem 1)',
                       description=cmd_analyze.__doc__)
    _params_arg(p)
    p.add_argument('--gain', metavar='FILE', type=Path, required=True,
                   help='a synthesize --json output, or K as a JSON or text matrix (m x n)')
    _design_args(p, theorem=False)
    _json_arg(p)
    p.set_defaults(func=cmd_analyze)

    from . import figure_cli

    p = sub.add_parser('figure', help="reproduce the paper's figure: PC against Monte Carlo",
                       description="Reproduce the seed paper's figure: ||P*|| and tr Y* against "
                       'problem size for PC orders and Monte-Carlo sample sizes, with the '
                       'worst-case limit, solve times and certified mass.')
    figure_cli.add_arguments(p)
    p.set_defaults(func=figure_cli.run)

    from . import compare_cli

    p = sub.add_parser('compare', help='compare the logged runs of several designs',
                       description=compare_cli.__doc__.strip().splitlines()[0]
                       if compare_cli.__doc__ else None)
    compare_cli.add_arguments(p)
    p.set_defaults(func=compare_cli.run)

    from . import replay

    p = sub.add_parser('replay', help='republish a logged run into ROS 2 (no rosbag2 needed)',
                       description=replay.__doc__.splitlines()[0].rstrip('.') + '.')
    replay.add_arguments(p)
    p.set_defaults(func=replay.run)

    p = sub.add_parser('demo', help='run the main job on the embedded F-16 default',
                       description=cmd_demo.__doc__)
    _params_arg(p, node=None)
    p.add_argument('--runs', type=Path, default=Path('runs'),
                   help='directory of the run logs and the comparison (default: runs)')
    p.add_argument('--timeout', type=float, default=150.0,
                   help='seconds allowed for the whole demo (default 150)')
    p.set_defaults(func=cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``pc-robust``; return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (ConfigError, UsageError, ValueError, FileNotFoundError, SynthesisError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f'pc-robust {args.command}: error: {msg}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
