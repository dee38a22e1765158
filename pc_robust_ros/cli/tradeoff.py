"""``pc-robust tradeoff``: the cost-risk curve, the best certified cost for each ε (PNG, CSV)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from pc_robust_ros.analysis.tradeoff import EPSILONS, tradeoff_rows
from pc_robust_ros.core import UncertainModel
from pc_robust_ros.params import model_from_parameters, parameters_of
from pc_robust_ros.report.tradeoff import CSV_NAME, PNG_NAME, plot_tradeoff, write_tradeoff_csv

from .common import UsageError, params_arg, read_files

__all__ = ['add_arguments', 'run']


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the options of ``pc-robust tradeoff``."""
    params_arg(p)
    p.add_argument('--density', action='append', default=None, metavar='SPEC',
                   help="run the curve with every parameter of the model ~ SPEC, e.g. "
                        "'normal(0, 0.5)'; repeat for one column each (default: the model's "
                        'own densities)')
    p.add_argument('--out', type=Path, default=Path('runs/tradeoff'), metavar='DIR',
                   help=f'directory of {PNG_NAME} and {CSV_NAME} (default runs/tradeoff)')
    p.add_argument('--points', type=int, default=len(EPSILONS), metavar='N',
                   help=f'values of ε, log-spaced from 0.3 to 1e-4 (default {len(EPSILONS)})')
    p.add_argument('--scenario-beta', type=float, default=1e-6, metavar='B',
                   help='confidence parameter beta of the MC scenario bounds (default 1e-06)')
    p.add_argument('--seed', type=int, default=0, help='seed of the MC samples (default 0)')


def _with_density(model: UncertainModel, spec: str) -> UncertainModel:
    params = parameters_of(model)
    params['model.uncertainty.densities'] = [spec] * model.d
    return model_from_parameters(params)


def run(args: argparse.Namespace) -> int:
    """Compute the cost-risk curve of a model and write its PNG and CSV."""
    import numpy as np

    if args.points < 2:
        raise UsageError(f'--points must be >= 2, got {args.points}')
    model = read_files(args).model()
    specs = args.density or [', '.join(p.density.spec() for p in model.parameters)]
    models = [(s, _with_density(model, s) if args.density else model) for s in specs]
    eps = np.logspace(np.log10(0.3), -4, args.points)
    t0 = time.perf_counter()
    rows = []
    for spec, m in models:
        rows += tradeoff_rows(m, spec, epsilons=eps, beta=args.scenario_beta, seed=args.seed,
                              progress=lambda line: print(f'  {line}', file=sys.stderr))
    csv_path = write_tradeoff_csv(rows, args.out / CSV_NAME)
    png = plot_tradeoff(rows, args.out / PNG_NAME,
                        title=model.source.get('model.description', '') or model.hash)
    print(f'cost-risk curve of model {model.hash}: {len(rows)} designs in '
          f'{time.perf_counter() - t0:.1f} s')
    for spec, _ in models:
        mine = [r for r in rows if r['density'] == spec and r['objective'] == 'trace_y']
        cov = [r for r in mine if r['series'] == 'coverage' and r['status'] == 'optimal']
        if cov:
            a, b = cov[0], cov[-1]
            print(f'  d ~ {spec}: coverage design tr Y {a["trace_y"]:.4f} at ε = '
                  f'{a["epsilon"]:.3g} to {b["trace_y"]:.4f} at ε = {b["epsilon"]:.3g}')
    print(f'written: {png}, {csv_path}')
    return 0
