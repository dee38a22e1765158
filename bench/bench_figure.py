"""Benchmark: the full default sweep of ``pc-robust figure`` on the local process pool.

Runs PC orders 1-20 and the nine Monte-Carlo sample sizes with 100 repeats
each (921 solves with the worst-case design) into a temporary directory and
prints ONE JSON object: wall time, solves, solves/s and the headline numbers.
Progress goes to stderr. Target: <= 15 minutes on a 2-core machine.

    python bench/bench_figure.py [--workers N] [--keep DIR] [--no-reduce]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from pc_robust_ros.cli.figure import (
    DEFAULT_ORDERS,
    DEFAULT_REPEATS,
    DEFAULT_SAMPLES,
    parse_orders,
    parse_samples,
)
from pc_robust_ros.params import default_params_file, load_model
from pc_robust_ros.report.figure import FIGURE_NAME, plot_figure
from pc_robust_ros.sweep.executors import run_sweep
from pc_robust_ros.sweep.headline import headline
from pc_robust_ros.sweep.solve_log import CSV_NAME
from pc_robust_ros.sweep.specs import sweep_specs


def _compact(h: dict) -> dict:
    out = {'converged': h['converged']}
    for k in ('p_norm', 'trace_y'):
        c = dict(h[k])
        c.pop('mc_fraction_within', None)
        out[k] = c
    out['equal_mass'] = h['equal_mass']
    out['status_counts'] = h['status_counts']
    out['not_optimal'] = len(h['not_optimal'])
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    p.add_argument('--keep', type=Path, default=None,
                   help='copy the CSV and the figure to this directory')
    p.add_argument('--no-reduce', dest='reduce', action='store_false')
    args = p.parse_args()
    model = load_model(default_params_file())
    specs = sweep_specs(parse_orders(DEFAULT_ORDERS), parse_samples(DEFAULT_SAMPLES),
                        DEFAULT_REPEATS, reduce=args.reduce, worst_case=model.bounded)
    with tempfile.TemporaryDirectory(prefix='bench_figure_') as tmp:
        out = Path(tmp)
        t0 = time.perf_counter()
        sweep = run_sweep(model, specs, out / CSV_NAME, workers=args.workers,
                          progress=sys.stderr)
        t1 = time.perf_counter()
        head = headline(sweep.rows)
        plot_figure(sweep.rows, out / FIGURE_NAME, title=f'F-16 benchmark (model {model.hash})',
                    n=model.n, m=model.m, head=head)
        t2 = time.perf_counter()
        if args.keep is not None:
            args.keep.mkdir(parents=True, exist_ok=True)
            for name in (CSV_NAME, FIGURE_NAME):
                shutil.copy2(out / name, args.keep / name)
    solve_s = [r['solve_time_s'] for r in sweep.rows if r['solve_time_s'] is not None]
    result = {
        'benchmark': 'pc-robust figure, full default sweep',
        'executor': sweep.executor,
        'workers': args.workers,
        'cpu_count': os.cpu_count(),
        'reduce': args.reduce,
        'solves': len(specs),
        'new_solves': sweep.new,
        'interrupted': sweep.interrupted,
        'wall_time_s': t2 - t0,
        'sweep_time_s': t1 - t0,
        'plot_time_s': t2 - t1,
        'solves_per_s': sweep.new / (t1 - t0) if t1 > t0 else None,
        'solver_time_total_s': sum(solve_s),
        'target_s': 900.0,
        'within_target': t2 - t0 <= 900.0,
        'headline': _compact(head),
    }
    print(json.dumps(result, allow_nan=False, default=str))
    return 0 if not sweep.interrupted else 130


if __name__ == '__main__':
    sys.exit(main())
