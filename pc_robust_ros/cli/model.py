"""``pc-robust model``: the model summary and the sizes of its Galerkin matrices."""

from __future__ import annotations

import argparse
import math
from typing import Any

from pc_robust_ros.core import galerkin, generate_expansion
from pc_robust_ros.core.names import Truncation
from pc_robust_ros.params import SYNTHESIS_SETTINGS

from .common import FileParameters, json_arg, params_arg, print_json, read_files, setting_type

__all__ = ['add_arguments', 'run', 'model_report']


def _bound(x: float) -> float | None:
    """Return a support bound as JSON: an infinite one is null."""
    return float(x) if math.isfinite(x) else None


def model_report(read: FileParameters, order: int, truncation: str) -> dict[str, Any]:
    """Return the model of a file and the sizes of its Galerkin matrices, as JSON values.

    An unbounded support has ``null`` for its infinite end (``normal``: ``[null, null]``).
    """
    model = read.model()
    pc = generate_expansion(order, model.densities, truncation)
    gal = galerkin(model, pc)
    n, m, terms = model.n, model.m, pc.size
    block = 2 * n + m
    return {
        'params_file': str(read.files[0]),
        'params_files': [str(f) for f in read.files],
        'model_hash': model.hash,
        'states': list(model.states),
        'inputs': list(model.inputs),
        'parameters': [{'name': p.name, 'density': p.density.spec(),
                        'family': p.density.family,
                        'support': [_bound(x) for x in p.density.support]}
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
        'summary': model.summary(written={m: model.source.get(f'model.{m}') for m in 'AB'}),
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


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of ``pc-robust model``."""
    params_arg(p)
    order = next(s for s in SYNTHESIS_SETTINGS if s.name == 'order')
    p.add_argument('--order', type=setting_type(order), default=5,
                   help=f'polynomial-chaos order, {order.low:g} to {order.high:g} (default 5)')
    p.add_argument('--truncation', choices=Truncation.values(), default=Truncation.TOTAL.value,
                   help='basis truncation (default total)')
    json_arg(p)


def run(args: argparse.Namespace) -> int:
    """Print the model summary and the sizes of its Galerkin matrices."""
    r = model_report(read_files(args), args.order, args.truncation)
    if args.json:
        print_json(r)
    else:
        _print_model_report(r)
    return 0
