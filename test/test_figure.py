"""``pc-robust figure``: the sweep, its resumable log, the executors, the headline, the figure."""

from __future__ import annotations

import argparse
import csv
import io
import json
import shutil

import pytest
from truth import f16_pc, references

from pc_robust_ros.cli.common import UsageError
from pc_robust_ros.cli.figure import SUMMARY_NAME, add_arguments, parse_orders, parse_samples, run
from pc_robust_ros.core import synthesize
from pc_robust_ros.report.figure import FIGURE_NAME
from pc_robust_ros.sweep.executors import run_sweep, select_rows
from pc_robust_ros.sweep.headline import headline
from pc_robust_ros.sweep.progress import Progress
from pc_robust_ros.sweep.solve_log import CSV_NAME, SolveLog, SolveLogError, read_solves
from pc_robust_ros.sweep.specs import CSV_COLUMNS, mc_seed, sweep_specs

#: Columns that differ between executors and runs of the same solve.
VOLATILE_COLUMNS = ('solve_time_s', 'wall_time_s', 'worker')
ORDERS, SAMPLES, REPEATS = [1, 2, 3, 4], [5, 50], 5
SMALL = ['--orders', '1-4', '--samples', '5,50', '--repeats', str(REPEATS)]
N_SOLVES = 1 + len(ORDERS) + len(SAMPLES) * REPEATS  # worst case, PC, MC

# test/data/references.yaml: order -> (tr Y*, ||P*||), and the worst-case limit.
PC_REFERENCE = {o: f16_pc(o) for o in (1, 2, 3)}
WORST_CASE = (references()['f16']['worst_case']['trace_y'],
              references()['f16']['worst_case']['p_norm'])


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='pc-robust figure')
    add_arguments(p)
    return p


def _run(argv, capsys=None) -> tuple[int, str]:
    code = run(_parser().parse_args(argv))
    out = capsys.readouterr().out if capsys is not None else ''
    return code, out


def _stable(rows):
    """Rows without the columns that differ between runs (times, worker), sorted by key."""
    keep = [{k: v for k, v in r.items() if k not in VOLATILE_COLUMNS} for r in rows]
    return sorted(keep, key=lambda r: (r['method'], r['order'] or 0, r['samples'] or 0,
                                       r['seed'] or 0))


@pytest.fixture(scope='module')
def sweep_dir(tmp_path_factory, f16_yaml):
    """The reduced sweep, run once through the CLI on a two-process local pool."""
    out = tmp_path_factory.mktemp('figure')
    code = run(_parser().parse_args(['--params', str(f16_yaml), *SMALL, '--out', str(out),
                                     '--workers', '2']))
    assert code == 0
    return out


@pytest.fixture(scope='module')
def sweep_rows(sweep_dir):
    return read_solves(sweep_dir / CSV_NAME)


def test_sweep_writes_csv_png_and_summary(sweep_dir, sweep_rows):
    with open(sweep_dir / CSV_NAME, newline='') as fh:
        header = next(csv.reader(fh))
    assert tuple(header) == CSV_COLUMNS
    assert len(sweep_rows) == N_SOLVES
    assert all(r['status'] == 'optimal' for r in sweep_rows)
    png = (sweep_dir / FIGURE_NAME).read_bytes()
    assert png[:8] == b'\x89PNG\r\n\x1a\n' and len(png) > 50_000
    summary = json.loads((sweep_dir / SUMMARY_NAME).read_text())
    assert summary['solves'] == N_SOLVES and summary['new_solves'] == N_SOLVES
    assert summary['executor'] == 'pool (2 workers)'
    assert summary['headline']['converged']['source'] == 'worst_case'


def test_pc_rows_match_the_reference_table(sweep_rows):
    pc = {r['order']: r for r in sweep_rows if r['method'] == 'pc'}
    assert sorted(pc) == ORDERS
    for order, (trace_y, p_norm) in PC_REFERENCE.items():
        assert pc[order]['trace_y'] == pytest.approx(trace_y, abs=1e-4)
        assert pc[order]['p_norm'] == pytest.approx(p_norm, abs=0.1)
        assert pc[order]['lmi_size'] == (order + 1) * (2 * 5 + 2)
        # The hull of the order-p Gauss nodes of U[-1, 1]: mass = largest node.
        assert pc[order]['certified_mass'] < 1.0
    wc = next(r for r in sweep_rows if r['method'] == 'worst_case')
    assert wc['trace_y'] == pytest.approx(WORST_CASE[0], abs=1e-4)
    assert wc['p_norm'] == pytest.approx(WORST_CASE[1], abs=0.05)
    assert wc['certified_mass'] == 1.0


def test_mc_rows_use_the_seed_convention(sweep_rows, f16):
    mc = [r for r in sweep_rows if r['method'] == 'mc']
    assert sorted((r['samples'], r['repeat']) for r in mc) == \
        [(s, k) for s in SAMPLES for k in range(REPEATS)]
    assert all(r['seed'] == 1000 * r['samples'] + r['repeat'] for r in mc)
    assert all(r['lmi_size'] == r['samples'] * 12 for r in mc)
    row = next(r for r in mc if r['samples'] == 50 and r['repeat'] == 3)
    direct = synthesize(f16, 'mc', samples=50, seed=mc_seed(50, 3))
    assert row['trace_y'] == direct.trace_y and row['p_norm'] == direct.p_norm


def test_headline_is_computed_and_printed(sweep_dir, sweep_rows, f16_yaml, capsys):
    h = headline(sweep_rows)
    assert h['converged']['p_norm'] == pytest.approx(WORST_CASE[1], abs=0.05)
    assert set(h['p_norm']) >= {'pc_order', 'mc_mean_samples', 'mc_confidence_samples',
                                'ratio_mean', 'ratio_confidence'}
    # Orders 1-4 and S <= 50 are all more than 1% from the limit (docs/numerics.md §4, §7).
    assert h['p_norm']['pc_order'] is None and h['p_norm']['mc_mean_samples'] is None
    assert h['equal_mass']['pc_order'] == 4 and h['equal_mass']['mc_samples'] == 50
    assert h['status_counts'] == {'worst_case': {'optimal': 1}, 'pc': {'optimal': 4},
                                  'mc': {'optimal': 10}}
    code, out = _run(['--params', str(f16_yaml), *SMALL, '--out', str(sweep_dir), '--json'],
                     capsys)
    assert code == 0
    summary = json.loads(out)
    assert summary['new_solves'] == 0 and summary['headline']['equal_mass']['mc_samples'] == 50


def _row(method, *, order=None, samples=None, repeat=None, p=None, y=None, mass=None,
         size=None, status='optimal'):
    r = dict.fromkeys(CSV_COLUMNS)
    r.update(method=method, order=order, samples=samples, repeat=repeat, status=status,
             p_norm=p, trace_y=y, certified_mass=mass, lmi_size=size, reduce=True,
             seed=None if samples is None else mc_seed(samples, repeat))
    return r


def test_headline_definitions_on_known_rows():
    rows = [_row('worst_case', p=100.0, y=10.0, mass=1.0, size=2)]
    # PC: 95, 99.5, 98.9 (back out), 99.2, 99.6 -> settles within 1% from order 4.
    for o, p in zip([1, 2, 3, 4, 5], [95, 99.5, 98.9, 99.2, 99.6], strict=True):
        rows.append(_row('pc', order=o, p=p, y=10 + (100 - p) / 100, mass=0.5 + o / 20,
                         size=o + 1))
    # MC: S = 10 mean within but only 60% of repeats; S = 100 all within; S = 1000 one failure.
    rows += [_row('mc', samples=10, repeat=k, p=p, y=11.0, mass=0.6, size=10)
             for k, p in enumerate([99.5, 99.5, 99.5, 98.8, 98.7])]
    rows += [_row('mc', samples=100, repeat=k, p=99.5, y=10.005, mass=0.8, size=100)
             for k in range(5)]
    rows += [_row('mc', samples=1000, repeat=k, p=99.9, y=10.001, mass=0.9, size=1000)
             for k in range(19)]
    rows.append(_row('mc', samples=1000, repeat=19, status='inaccurate', size=1000))
    h = headline(rows, confidence=0.95)
    c = h['p_norm']
    assert c['pc_order'] == 4 and c['pc_lmi_size'] == 5
    assert c['mc_mean_samples'] == 10
    assert c['mc_fraction_within'] == {'10': 0.6, '100': 1.0, '1000': 0.95}
    assert c['mc_confidence_samples'] == 100  # 19 of 20 within at S = 1000: exactly 95%
    assert c['ratio_confidence'] == 100 / 5
    # tr Y gaps of PC are (100 - p) / 1000: 0.11% at order 3, then 0.08% and 0.04%.
    assert h['trace_y']['pc_order'] == 4
    # PC order 5 certifies 0.75; the first MC size reaching it in the mean is S = 100 (0.8).
    assert h['equal_mass']['pc_order'] == 5 and h['equal_mass']['mc_samples'] == 100
    assert h['status_counts']['mc'] == {'optimal': 29, 'inaccurate': 1}
    assert [r['status'] for r in h['not_optimal']] == ['inaccurate']
    assert headline(rows, confidence=0.96)['p_norm']['mc_confidence_samples'] is None


def test_rerun_skips_every_solve(sweep_dir, f16_yaml, capsys):
    before = (sweep_dir / CSV_NAME).read_text()
    code, out = _run(['--params', str(f16_yaml), *SMALL, '--out', str(sweep_dir)], capsys)
    assert code == 0
    assert '0 new, 15 skipped' in out
    assert (sweep_dir / CSV_NAME).read_text() == before


def test_partial_log_is_completed(sweep_dir, sweep_rows, f16, tmp_path):
    lines = (sweep_dir / CSV_NAME).read_text().splitlines(keepends=True)
    # Keep the header and 6 rows, then a row cut short, as a kill while writing leaves it.
    (tmp_path / CSV_NAME).write_text(''.join(lines[:7]) + lines[7][:25])
    assert len(read_solves(tmp_path / CSV_NAME)) == 6
    specs = sweep_specs(ORDERS, SAMPLES, REPEATS)
    r = run_sweep(f16, specs, tmp_path / CSV_NAME, workers=1, progress=None)
    assert (r.new, r.skipped, r.interrupted, r.missing) == (N_SOLVES - 6, 6, False, [])
    assert _stable(read_solves(tmp_path / CSV_NAME)) == _stable(sweep_rows)


def test_interrupted_sweep_leaves_a_valid_log(f16, tmp_path):
    specs = sweep_specs([1, 2], [5], 6)
    seen = []

    def stop(row):
        seen.append(row)
        if len(seen) == 3:
            raise KeyboardInterrupt

    r = run_sweep(f16, specs, tmp_path / CSV_NAME, workers=2, progress=None, on_row=stop)
    assert r.interrupted and r.new == 3 and len(r.missing) == len(specs) - 3
    rows = read_solves(tmp_path / CSV_NAME)
    assert len(rows) == 3 and all(row['status'] == 'optimal' for row in rows)
    r2 = run_sweep(f16, specs, tmp_path / CSV_NAME, workers=1, progress=None)
    assert (r2.new, r2.skipped, r2.interrupted) == (len(specs) - 3, 3, False)
    assert len(select_rows(read_solves(tmp_path / CSV_NAME), specs)) == len(specs)


@pytest.mark.slow  # over 5 s
def test_dask_cluster_gives_identical_results(sweep_dir, sweep_rows, f16_yaml, tmp_path,
                                              capsys):
    distributed = pytest.importorskip('dask.distributed')
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host='127.0.0.1', dashboard_address=None) as cluster:
        code, out = _run(['--params', str(f16_yaml), *SMALL, '--out', str(tmp_path),
                          '--scheduler', cluster.scheduler_address], capsys)
    assert code == 0 and 'dask tcp://127.0.0.1' in out
    dask_rows = read_solves(tmp_path / CSV_NAME)
    assert not {r['worker'] for r in dask_rows} & {r['worker'] for r in sweep_rows}
    assert _stable(dask_rows) == _stable(sweep_rows)  # exact floats, times aside


def test_log_of_another_model_is_refused(sweep_dir, tmp_path):
    shutil.copy(sweep_dir / CSV_NAME, tmp_path / CSV_NAME)
    with pytest.raises(SolveLogError, match='another model'):
        SolveLog(tmp_path / CSV_NAME, 'ffffffffffffffff')
    (tmp_path / 'bad.csv').write_text('a,b\n1,2\n')
    with pytest.raises(SolveLogError, match='not a solve log'):
        read_solves(tmp_path / 'bad.csv')


def test_header_cut_short_is_rewritten(tmp_path):
    (tmp_path / CSV_NAME).write_text('method,ord')
    with SolveLog(tmp_path / CSV_NAME, 'f' * 16) as log:
        assert log.rows == []
    assert (tmp_path / CSV_NAME).read_text() == ','.join(CSV_COLUMNS) + '\n'


@pytest.mark.parametrize('argv, option', [
    (['--orders', '5-x'], '--orders'),
    (['--orders', '4-2'], '--orders'),
    (['--orders', '-1'], '--orders'),
    (['--orders', ''], '--orders'),
    (['--samples', '0'], '--samples'),
    (['--samples', '5,,10'], '--samples'),
    (['--samples', 'ten'], '--samples'),
    (['--repeats', '0'], '--repeats'),
    (['--repeats', '1001'], '--repeats'),
    (['--workers', '0'], '--workers'),
    (['--scheduler', 'localhost'], '--scheduler'),
])
def test_bad_values_name_the_option(argv, option, tmp_path):
    with pytest.raises(UsageError) as err:
        run(_parser().parse_args([*argv, '--out', str(tmp_path)]))
    msg = str(err.value)
    assert msg.startswith(option) and '\n' not in msg
    assert not (tmp_path / CSV_NAME).exists()


def test_argument_errors_stay_argparse_errors(capsys):
    with pytest.raises(SystemExit) as exc:
        _parser().parse_args(['--repeats', 'many'])
    assert exc.value.code == 2
    assert '--repeats' in capsys.readouterr().err


def test_range_parsing():
    assert parse_orders('1-4,10, 12') == [1, 2, 3, 4, 10, 12]
    assert parse_orders('0') == [0]
    assert parse_samples('50, 5,5') == [5, 50]


def test_progress_redraws_on_a_tty_and_prints_lines_otherwise():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    tty = Tty()
    bar = Progress(3, tty)
    for _ in range(3):
        bar.update()
    bar.close()
    text = tty.getvalue()
    assert text.startswith('\r') and '3/3' in text and 'ETA' in text and '/s' in text
    log = io.StringIO()
    bar = Progress(100, log, every_s=1e9)
    for _ in range(100):
        bar.update()
    bar.close()
    lines = log.getvalue().splitlines()
    assert len(lines) == 1 + 10 and '\r' not in log.getvalue()  # the first, then every 10 %
    assert '100/100' in lines[-1] and '100.0%' in lines[-1]
