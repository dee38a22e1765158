"""``pc-robust certify``: the largest boxes a given gain is certified on, and their masses."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from pc_robust_ros.core import certify
from pc_robust_ros.core.certify import BoxCertificate

from .common import UsageError, json_arg, params_arg, print_json, read_files
from .design import read_gain

__all__ = ['add_arguments', 'run']


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of ``pc-robust certify``."""
    params_arg(p)
    p.add_argument('--gain', metavar='FILE', type=Path, required=True,
                   help='a synthesize --json output, or K as a JSON or text matrix (m x n), '
                        'from any tool (u = K x)')
    p.add_argument('--decay-rate', type=float, default=0.0, metavar='A',
                   help='decay rate alpha of the stability certificate (default 0: strict '
                        'stability)')
    p.add_argument('--cost-bound', type=float, default=None, metavar='G',
                   help='bound on x0^T P x0 (tr P without --x0) that the cost certificate '
                        "proves (default: twice the mean plant's cost under K)")
    p.add_argument('--x0', type=_floats, default=None, metavar='X1,X2,...',
                   help='initial state of the cost bound (default: E[x0 x0^T] = I, tr P)')
    p.add_argument('--sample-time', type=float, default=0.0, metavar='T',
                   help='certify K as a controller sampled every T seconds (zero-order hold)')
    p.add_argument('--confidence', type=float, default=0.99, metavar='P',
                   help='confidence of the Clopper-Pearson bound of a sampled certificate')
    p.add_argument('--solver', default='auto', metavar='{auto,clarabel,cvxopt,cvxpy:NAME}',
                   help='conic solver')
    json_arg(p)


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.replace(',', ' ').split()]
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a list of numbers: {text!r}') from None


def _line(name: str, box: BoxCertificate) -> str:
    if box.bounds is None:
        return f'  {name:13s} {box.requirement}: no box certified ({box.reason})'
    where = ' x '.join(f'[{lo:.6g}, {hi:.6g}]' for lo, hi in box.bounds)
    value = (f'margin t* = {box.value:.4g}' if box.lmi == 'decay' else
             f'bound reached {box.value:.6g}')
    return (f'  {name:13s} {box.requirement}: {where}, probability {box.mass:.6g}\n'
            f'                certificate {box.certificate}: {box.mass_method}; {value}, '
            f'{box.solves} solves')


def run(args: argparse.Namespace) -> int:
    """Find the largest boxes a given gain is certified on: stability and the cost bound."""
    read = read_files(args)
    model = read.model()
    K = read_gain(args.gain, model.m, model.n)
    x0 = None if args.x0 is None else np.asarray(args.x0, dtype=float)
    if x0 is not None and x0.size != model.n:
        raise UsageError(f'--x0 must have {model.n} values (one per state), got {x0.size}')
    c = certify(model, K, decay_rate=args.decay_rate, cost_bound=args.cost_bound, x0=x0,
                sample_time=args.sample_time, confidence=args.confidence, solver=args.solver)
    if args.json:
        print_json(c.to_dict())
        return 0 if c.stability.mass > 0 else 1
    head = f'{read.names} (model {model.hash}): the gain of {args.gain}'
    if c.sample_time:
        head += f', sampled every {c.sample_time:g} s'
    print(head)
    print(_line('stability', c.stability))
    print(_line('cost', c.cost))
    return 0 if c.stability.mass > 0 else 1
