"""``pc-robust compare``: compare the simulated runs of several designs, without ROS.

Wired into the ``pc-robust`` command line through :func:`add_arguments` and :func:`run`.
Each RUN is a run directory written by the simulator node (``runs/<stamp>_<design>/``)
or its ``.mcap`` file. A run that is cut off or corrupt gives partial results and a
warning on stderr; a path that holds no run ends with exit code 2 and a one-line error.
Runs of continuous gains and of sampled ones (zero-order hold at the run's
``controller_sample_time``, such as discrete-time designs) are set side by side in a
Controllers table that names each run's controller (``continuous``, ``ZOH T=0.4 s``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pc_robust_ros.analysis import DEFAULT_TAIL, compare
from pc_robust_ros.core.errors import PcRobustError
from pc_robust_ros.report.compare_outputs import CSV_NAME, JSON_NAME, REPORT_NAME, write_outputs
from pc_robust_ros.report.compare_plots import PLOT_NAMES
from pc_robust_ros.report.tables import format_tables

from .common import UsageError

__all__ = ['add_arguments', 'run', 'latest_runs', 'DEFAULT_OUT']

DEFAULT_OUT = Path('runs') / 'compare'
PROG = 'pc-robust compare'
EXIT_BAD_INPUT = 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``pc-robust compare`` to ``parser``."""
    parser.add_argument('runs', metavar='RUN', nargs='+', type=Path,
                        help='a run directory of the simulator node, or its .mcap file '
                             '(one per design); with --latest, the directory holding runs')
    parser.add_argument('--latest', metavar='N', type=int, default=None,
                        help='compare the N newest runs in the directory RUN (for instance '
                             'after a launch)')
    parser.add_argument('--out', metavar='DIR', type=Path, default=DEFAULT_OUT,
                        help=f'output directory: {", ".join(PLOT_NAMES.values())}, '
                             f'{CSV_NAME} (one row per design), {JSON_NAME} (everything) '
                             f'and {REPORT_NAME} (default {DEFAULT_OUT})')
    parser.add_argument('--tail', metavar='FRACTION', type=float, default=DEFAULT_TAIL,
                        help='fit the decay rate of E|x|^2 on this last fraction of the '
                             f'horizon (default {DEFAULT_TAIL})')
    parser.add_argument('--no-plots', dest='plots', action='store_false',
                        help='skip the PNG plots (the report then has none)')
    parser.add_argument('--json', action='store_true',
                        help='print the JSON summary to stdout instead of the tables')


def latest_runs(dirs: list[Path], count: int) -> list[Path]:
    """Return the ``count`` newest run directories (with a metadata.yaml) of one directory."""
    if count < 1:
        raise UsageError(f'--latest must be >= 1, got {count}')
    if len(dirs) != 1 or not dirs[0].is_dir():
        raise UsageError('--latest takes one directory that holds runs')
    found = sorted((p for p in dirs[0].iterdir() if (p / 'metadata.yaml').is_file()),
                   key=lambda p: ((p / 'metadata.yaml').stat().st_mtime, p.name))
    if len(found) < count:
        raise UsageError(f'{dirs[0]} holds {len(found)} finished runs, fewer than {count}')
    return found[-count:]


def _error(message: str) -> int:
    print(f'{PROG}: error: {message.splitlines()[0] if message else "failed"}',
          file=sys.stderr)
    return EXIT_BAD_INPUT


def run(args: argparse.Namespace) -> int:
    """Compare the runs, write the outputs under ``--out``, print the tables or the JSON.

    Returns
    -------
    int
        0 when the runs were compared (warnings or not); 2 when a path holds no run,
        an option is out of range, or the outputs cannot be written.
    """
    runs = list(args.runs)
    if getattr(args, 'latest', None) is not None:
        try:
            runs = latest_runs(runs, args.latest)
        except UsageError as exc:
            return _error(str(exc))
    try:
        comp = compare(runs, tail=args.tail)
    except PcRobustError as exc:
        return _error(str(exc))
    try:
        files, warnings = write_outputs(comp, args.out, plots=args.plots)
    except OSError as exc:
        where = f' {exc.filename}' if getattr(exc, 'filename', None) else ''
        return _error(f'cannot write the outputs in {args.out}:{where} '
                      f'{exc.strerror or exc}')
    if args.json:
        sys.stdout.write(files['json'].read_text())
    else:
        print(format_tables(comp))
    sys.stdout.flush()
    for w in warnings:
        print(f'{PROG}: warning: {w}', file=sys.stderr)
    if args.json:
        return 0
    print()
    plots = [files[k] for k in PLOT_NAMES if k in files]
    print(f'report: {files["report"]}  (tables: {files["csv"]}, everything: {files["json"]})')
    if plots:
        print('plots: ' + ', '.join(str(p) for p in plots))
    if warnings:
        print(f'{len(warnings)} warnings (on stderr and in the report)')
    return 0
