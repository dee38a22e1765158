"""``pc-robust figure``: reproduce the seed paper's figure, PC against Monte Carlo.

Wired into the ``pc-robust`` command line through :func:`add_arguments` and :func:`run`.
Bad option values raise UsageError with a one-line message naming the option.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pc_robust_ros.core.result import to_jsonable
from pc_robust_ros.report.figure import FIGURE_NAME, plot_figure
from pc_robust_ros.sweep.executors import run_sweep
from pc_robust_ros.sweep.headline import format_headline, headline, size_statistics
from pc_robust_ros.sweep.solve_log import CSV_NAME
from pc_robust_ros.sweep.specs import MAX_REPEATS, sweep_specs

from .common import UsageError, params_arg, read_files

__all__ = ['add_arguments', 'run', 'parse_orders', 'parse_samples', 'DEFAULT_ORDERS',
           'DEFAULT_SAMPLES', 'DEFAULT_OUT', 'SUMMARY_NAME']

DEFAULT_ORDERS = '1-20'
DEFAULT_SAMPLES = '5,10,50,100,200,500,1000,1500,2000'
DEFAULT_REPEATS = 100
DEFAULT_OUT = Path('runs') / 'figure'
#: The file of the sweep's headline and statistics in the output directory.
SUMMARY_NAME = 'summary.json'


def _int(text: str, option: str) -> int:
    try:
        return int(text.strip())
    except ValueError:
        raise UsageError(f'{option}: {text.strip()!r} is not an integer') from None


def parse_orders(text: str, option: str = '--orders') -> list[int]:
    """Return the orders of ``'1-20'``, ``'1,2,5'`` or ``'1-4,10'``, each >= 0, sorted.

    Raises
    ------
    UsageError
        Naming ``option``, on a malformed list, a reversed range or an order < 0.
    """
    out: set[int] = set()
    if not text.strip():
        raise UsageError(f'{option}: empty list')
    for part in text.split(','):
        part = part.strip()
        if not part:
            raise UsageError(f'{option}: empty item in {text!r}')
        lo_txt, dash, hi_txt = part.partition('-')
        if dash and lo_txt.strip():
            lo, hi = _int(lo_txt, option), _int(hi_txt, option)
            if hi < lo:
                raise UsageError(f'{option}: range {part!r} is reversed')
            out.update(range(lo, hi + 1))
        else:
            out.add(_int(part, option))
    bad = [o for o in out if o < 0]
    if bad:
        raise UsageError(f'{option}: orders must be >= 0, got {min(bad)}')
    return sorted(out)


def parse_samples(text: str, option: str = '--samples') -> list[int]:
    """Return the sample sizes of ``'5,10,50'``, each >= 1, sorted.

    Raises
    ------
    UsageError
        Naming ``option``, on a malformed list or a size < 1.
    """
    if not text.strip():
        raise UsageError(f'{option}: empty list')
    out = set()
    for part in text.split(','):
        if not part.strip():
            raise UsageError(f'{option}: empty item in {text!r}')
        v = _int(part, option)
        if v < 1:
            raise UsageError(f'{option}: sample sizes must be >= 1, got {v}')
        out.add(v)
    return sorted(out)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``pc-robust figure`` to ``parser``."""
    params_arg(parser)
    parser.add_argument('--orders', metavar='LIST', default=DEFAULT_ORDERS,
                        help=f'PC orders, e.g. 1-20 or 1,2,5 (default {DEFAULT_ORDERS})')
    parser.add_argument('--samples', metavar='LIST', default=DEFAULT_SAMPLES,
                        help=f'Monte-Carlo sample sizes (default {DEFAULT_SAMPLES})')
    parser.add_argument('--repeats', metavar='N', type=int, default=DEFAULT_REPEATS,
                        help='independent Monte-Carlo repeats per sample size; repeat k at '
                             f'size S uses seed 1000 S + k (default {DEFAULT_REPEATS})')
    parser.add_argument('--out', metavar='DIR', type=Path, default=DEFAULT_OUT,
                        help=f'output directory: {CSV_NAME} (one row per solve; a rerun skips '
                             f'the solves already in it), {FIGURE_NAME}, {SUMMARY_NAME} '
                             f'(default {DEFAULT_OUT})')
    parser.add_argument('--scheduler', metavar='ADDRESS', default=None,
                        help='run the solves on a Dask distributed cluster, e.g. '
                             'tcp://127.0.0.1:8786 (default: a local process pool)')
    parser.add_argument('--workers', metavar='N', type=int, default=None,
                        help='processes of the local pool (default: the number of CPUs; '
                             '1 solves in this process)')
    parser.add_argument('--no-reduce', dest='reduce', action='store_false',
                        help='impose the LMI at every node or sample (no hull reduction; '
                             'exact either way, but ~30 s per solve at S = 2000)')
    parser.add_argument('--json', action='store_true',
                        help='print the headline and the per-size statistics as JSON')


def _check(args: argparse.Namespace) -> tuple[list[int], list[int]]:
    orders = parse_orders(args.orders)
    samples = parse_samples(args.samples)
    if not 1 <= args.repeats <= MAX_REPEATS:
        raise UsageError(f'--repeats must be between 1 and {MAX_REPEATS} (seeds 1000 S + '
                         f'repeat must not collide), got {args.repeats}')
    if args.workers is not None and args.workers < 1:
        raise UsageError(f'--workers must be >= 1, got {args.workers}')
    if args.scheduler is not None and '://' not in args.scheduler:
        raise UsageError(f'--scheduler must be an address such as tcp://host:8786, '
                         f'got {args.scheduler!r}')
    return orders, samples


def run(args: argparse.Namespace) -> int:
    """Run the sweep, write the CSV, the figure and the summary, print the headline.

    Returns
    -------
    int
        0 when every solve ran (whatever its status), 130 when interrupted.

    Raises
    ------
    UsageError
        On bad option values, naming the option.
    """
    orders, samples = _check(args)
    read = read_files(args)
    model = read.model()
    path = read.files[0]
    specs = sweep_specs(orders, samples, args.repeats, reduce=args.reduce,
                        worst_case=model.bounded)
    out = Path(args.out)
    sweep = run_sweep(model, specs, out / CSV_NAME, workers=args.workers,
                      scheduler=args.scheduler, progress=sys.stderr)
    head = headline(sweep.rows)
    desc = model.source.get('model.description') or path.stem
    title = (f'{desc}: polynomial chaos against Monte Carlo (Theorem 3, max tr Y; '
             f'model {model.hash})')
    fig = plot_figure(sweep.rows, out / FIGURE_NAME, title=title, n=model.n, m=model.m,
                      head=head)
    summary = {
        'params_file': str(path),
        'model_hash': model.hash,
        'csv': str(out / CSV_NAME),
        'figure': str(fig),
        'solves': len(specs),
        'new_solves': sweep.new,
        'skipped_solves': sweep.skipped,
        'missing_solves': len(sweep.missing),
        'interrupted': sweep.interrupted,
        'executor': sweep.executor,
        'wall_time_s': sweep.wall_time_s,
        'reduce': args.reduce,
        'headline': head,
        'statistics': size_statistics(sweep.rows),
    }
    summary = to_jsonable(summary)
    tmp = out / (SUMMARY_NAME + '.tmp')
    tmp.write_text(json.dumps(summary, indent=2, allow_nan=False) + '\n')
    tmp.replace(out / SUMMARY_NAME)
    if args.json:
        json.dump(summary, sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write('\n')
    else:
        state = ('INTERRUPTED: ' if sweep.interrupted else '')
        print(f'{state}{len(sweep.rows)} of {len(specs)} solves in {out / CSV_NAME} '
              f'({sweep.new} new, {sweep.skipped} skipped; {sweep.executor}, '
              f'{sweep.wall_time_s:.1f} s)')
        print(f'figure: {fig}')
        print(format_headline(head))
    if sweep.interrupted:
        print(f'interrupted: {len(sweep.missing)} solves left; rerun with the same --out to '
              'finish', file=sys.stderr)
        return 130
    return 0
