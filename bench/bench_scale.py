"""PC at the size of robots: against the paper's LMI straight to CVXOPT and Monte Carlo S = 200.

The seeded family of ``scale_family.py`` (n = 5..30 states, p = 1..3 uniform
parameters, total degree <= 3; affine, non-affine and zero-order-hold members at
T = 0.1 s). For each member, side by side, each in its own process so that its peak
RSS is its own:

- ``pc``: ``design_s`` is the design without the checks (``verify=False,
  worst_case_reference=False, scenario_support=False``: pose, solve, certificate and
  the certified region; the median of 3 when it takes under 5 s), ``pose_and_solve_s``
  the same without the certified region (the like-for-like of the plain baseline),
  ``solve_s`` the solver's own time; ``whole_s`` the call as a user makes it,
  ``pc_lqr(model, order=...)`` with every default (verification, expected cost,
  worst-case reference), ``checks_skipped`` what the checks' time budget stopped
  (``core/budget.py``);
- ``mc``: the same with ``method='mc', samples=200, seed=0``; its whole call is
  ``mc_lqr(model)``, which also counts the scenario support constraints (one re-solve
  per active hull vertex, within the same budget; ``support``);
- ``pc_tensor`` (affine members with p >= 2, information): PC of the same order with the
  tensor-product basis, whose LMI splits exactly at the tensor Gauss nodes, so that only
  the 2^p corners of their box are imposed; a less tight design than the total-degree
  one (tr Y and certified mass say by how much);
- ``plain``: ``plain_lmi.py``, the paper's dense LMI of size N(2n + m), one numpy
  column per scalar of Y and W, to ``cvxopt.solvers.sdp``: ``total_s`` = building Ā
  and the columns + the solve. Not run where its dense data would exceed the 2 GiB
  budget or for discrete members (the paper's LMI is continuous-time); stopped after
  ``PLAIN_TIMEOUT_S``.

Then the fitted growth exponents of the design times in n (p = 2, order 2) and in
the number of PC terms (n = 10), and the F-16 figures the issue keeps (the discrete
design at T = 0.4 s, order 5, in process and as the CLI call; PC order 20 whole;
discrete order 10). The last line is the summary: each target and whether it holds.
"""

import json
import math
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import scale_family  # noqa: E402

#: (n, p, order, kind) of the members.
FAMILY = [
    (5, 1, 3, 'affine'), (5, 2, 2, 'affine'), (5, 2, 3, 'affine'), (5, 3, 3, 'affine'),
    (10, 1, 3, 'affine'), (10, 2, 2, 'affine'), (10, 2, 3, 'affine'), (10, 3, 3, 'affine'),
    (20, 1, 3, 'affine'), (20, 2, 2, 'affine'), (20, 2, 3, 'affine'), (20, 3, 2, 'affine'),
    (30, 1, 3, 'affine'), (30, 2, 2, 'affine'), (30, 2, 3, 'affine'), (30, 3, 3, 'affine'),
    (10, 2, 2, 'nonaffine'), (20, 2, 2, 'nonaffine'),
    (5, 2, 2, 'discrete'), (10, 2, 2, 'discrete'), (20, 2, 2, 'discrete'),
]
#: Seconds after which the plain baseline is stopped (the issue: 10 minutes); the
#: environment's BENCH_PLAIN_TIMEOUT_S lowers it, and the JSON says so.
PLAIN_TIMEOUT_S = float(os.environ.get('BENCH_PLAIN_TIMEOUT_S', 600))
#: One BLAS thread for every contender: on this loaded 2-core machine two threads made
#: small products up to 10x slower (docs/numerics.md §11); the caller's setting wins.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
SETUP = {'plain_timeout_s': PLAIN_TIMEOUT_S,
         'openblas_threads': os.environ['OPENBLAS_NUM_THREADS'],
         'cpus': os.cpu_count(), 'load_at_start': os.getloadavg()[0]}
#: Memory the plain baseline's dense data may take.
PLAIN_BYTES = 2 * 2**30
#: The targets.
SPEEDUP_VS_PLAIN = 5.0
TRACE_Y_RTOL = 1e-6
ONE_PARAMETER_SLACK = 1.2
N30_SECONDS = 60.0
PEAK_RSS_MB = 2048.0


def emit(**kw):
    print(json.dumps(kw), flush=True)


def rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def terms(p, order):
    return math.comb(p + order, order)


def design(method, n, p, order, kind):
    """One member's design and whole call, in this process.

    ``method`` ``'pc_tensor'`` is PC with the tensor-product basis of the same order.
    """
    from pc_robust_ros.core import mc_lqr, pc_lqr, synthesize
    warm = scale_family.model(3, 1)
    synthesize(warm, 'pc', order=1, verify=False, worst_case_reference=False)
    mdl = scale_family.model(n, p, kind)
    args = dict(order=order, samples=200, seed=0)
    if method == 'pc_tensor':
        method, args['truncation'] = 'pc', 'tensor'
    times, cores, r = [], [], None
    for _ in range(3):
        t0 = time.perf_counter()
        r = synthesize(mdl, method, verify=False, worst_case_reference=False,
                       scenario_support=False, **args)
        times.append(time.perf_counter() - t0)
        cores.append(times[-1] - (r.verification.certified_region_s or 0.0))
        if times[0] >= 5.0:
            break
    t0 = time.perf_counter()
    full = (pc_lqr(mdl, order=order, truncation=args.get('truncation', 'total'))
            if method == 'pc' else mc_lqr(mdl, samples=200, seed=0))
    whole = time.perf_counter() - t0
    sc = full.scenario
    log = r.verification.solver_log or ()
    return {'status': str(r.status), 'solver': r.solver, 'solver_detail': log[-1] if log else '',
            'trace_y': r.trace_y, 'design_s': statistics.median(times),
            'pose_and_solve_s': statistics.median(cores),
            'solve_s': r.solve_time_s, 'whole_s': whole, 'whole_status': str(full.status),
            'whole_design_s': full.verification.design_time_s,
            'whole_checks_s': full.verification.checks_time_s,
            'checks_skipped': full.verification.skipped or {},
            'worst_case_reference': full.verification.worst_case_reference,
            'support': ({k: getattr(sc, k) for k in ('support_constraints', 'support_candidates',
                                                     'a_posteriori')} if sc else None),
            'blocks': [r.blocks.count, max(r.blocks.sizes or [0])],
            'variables': r.n_variables, 'certified_mass': r.certified_mass,
            'peak_rss_mb': rss_mb()}


def plain(n, p, order, kind):
    """The plain baseline of one member, in this process."""
    from plain_lmi import theorem3_plain
    raw = scale_family.matrices(n, p, kind == 'nonaffine')
    m = raw['B'].shape[1]
    points = order + (12 if kind == 'nonaffine' else 2)
    out = theorem3_plain(scale_family.a_of(raw), raw['B'], np.eye(n), np.eye(m), p, order,
                         points)
    out['total_s'] = out['build_s'] + out['solve_s']
    out['peak_rss_mb'] = rss_mb()
    return out


def in_child(*args, timeout=None):
    """Run one function of this file in a fresh process; its last stdout line is JSON."""
    try:
        r = subprocess.run([sys.executable, __file__, *map(str, args)], capture_output=True,
                           text=True, timeout=timeout, cwd=HERE)
    except subprocess.TimeoutExpired:
        return {'skipped': f'stopped after {timeout} s (the limit of the plain baseline)'}
    if r.returncode != 0:
        return {'error': (r.stderr.strip().splitlines() or ['no output'])[-1]}
    return json.loads(r.stdout.strip().splitlines()[-1])


def plain_case(n, p, order, kind):
    from plain_lmi import plain_bytes
    if kind == 'discrete':
        return {'skipped': 'not applicable: the paper\'s LMI is continuous-time'}
    need = plain_bytes(n, max(1, n // 3), terms(p, order))
    if need > PLAIN_BYTES:
        return {'skipped': f'not run: its dense data would need {need / 2**30:.1f} GiB, beyond '
                           f'the {PLAIN_BYTES / 2**30:.0f} GiB budget'}
    return in_child('plain', n, p, order, kind, timeout=PLAIN_TIMEOUT_S)


def fit(xs, ys):
    ok = [(x, y) for x, y in zip(xs, ys, strict=True) if y]
    if len(ok) < 2:
        return None
    return float(np.polyfit(np.log([x for x, _ in ok]), np.log([y for _, y in ok]), 1)[0])


def f16_figures():
    """The F-16 figures the issue keeps, in this process."""
    from pc_robust_ros.core import pc_dlqr, synthesize
    from pc_robust_ros.core import synthesis as syn
    from pc_robust_ros.params import load_model
    f16 = load_model()
    synthesize(f16, 'pc', order=5)
    pc_dlqr(f16, 0.4, order=1, verify=False, worst_case_reference=False)
    designs, wholes = [], []
    for _ in range(5):
        t0 = time.perf_counter()
        pc_dlqr(f16, 0.4, order=5, verify=False, worst_case_reference=False)
        designs.append(time.perf_counter() - t0)
        syn._WORST_CASE.clear()  # the whole call as a first call computes it
        t0 = time.perf_counter()
        full = pc_dlqr(f16, 0.4, order=5)
        wholes.append(time.perf_counter() - t0)
    pc20 = []
    for _ in range(20):
        t0 = time.perf_counter()
        synthesize(f16, 'pc', order=20)
        pc20.append(time.perf_counter() - t0)
    d10 = []
    for _ in range(5):
        t0 = time.perf_counter()
        pc_dlqr(f16, 0.1, order=10, verify=False, worst_case_reference=False)
        d10.append(time.perf_counter() - t0)
    return {'t04_design_s': statistics.median(designs), 't04_whole_s': statistics.median(wholes),
            't04_worst_case_reference': full.verification.worst_case_reference,
            't04_skipped': full.verification.skipped or {},
            'pc20_whole_s': statistics.median(pc20), 'discrete10_design_s': statistics.median(d10)}


def cli_seconds(*extra):
    t0 = time.perf_counter()
    r = subprocess.run([str(Path(sys.executable).parent / 'pc-robust'), 'synthesize',
                        '--sample-time', '0.4', '--order', '5', *extra], capture_output=True,
                       text=True)
    return time.perf_counter() - t0, r.returncode


def main():
    emit(bench='scale_setup', family=FAMILY, **SETUP)
    rows = []
    for n, p, order, kind in FAMILY:
        case = dict(n=n, p=p, order=order, kind=kind, terms=terms(p, order))
        pc = in_child('design', 'pc', n, p, order, kind)
        mc = in_child('design', 'mc', n, p, order, kind)
        base = plain_case(n, p, order, kind)
        row = dict(bench='scale', **case, pc=pc, mc=mc, plain=base)
        if p >= 2 and kind == 'affine':
            # The tensor-product basis of the same order: its LMI splits at the tensor
            # Gauss nodes, and only the 2^p corners of their box are imposed (information;
            # the family's design is the total-degree one).
            row['pc_tensor'] = tensor = in_child('design', 'pc_tensor', n, p, order, kind)
            if tensor.get('design_s') and mc.get('design_s'):
                row['pc_tensor_over_mc'] = tensor['design_s'] / mc['design_s']
                row['pc_tensor_over_mc_whole'] = tensor['whole_s'] / mc['whole_s']
        if pc.get('design_s') and base.get('total_s'):
            # The baseline builds its LMI and solves it; PC's like-for-like is its pose and
            # solve (and certificate check), without the certified region it adds.
            row['speedup_vs_plain'] = base['total_s'] / pc['pose_and_solve_s']
            row['solver_speedup_vs_plain'] = base['solve_s'] / pc['solve_s']
            row['trace_y_rel_vs_plain'] = abs(pc['trace_y'] - base['trace_y']) / base['trace_y']
        if pc.get('design_s') and mc.get('design_s'):
            row['pc_over_mc'] = pc['design_s'] / mc['design_s']
            row['pc_over_mc_solve'] = pc['solve_s'] / mc['solve_s']
        if pc.get('whole_s') and mc.get('whole_s'):
            row['pc_over_mc_whole'] = pc['whole_s'] / mc['whole_s']
        emit(**row)
        rows.append(row)

    def series(sel, who, key='design_s'):
        return [(r['n'] if sel == 'n' else r['terms'], r[who].get(key)) for r in rows
                if (sel == 'n' and r['kind'] == 'affine' and (r['p'], r['order']) == (2, 2))
                or (sel == 'terms' and r['kind'] == 'affine' and r['n'] == 10 and r['p'] > 1)]
    growth = {}
    for sel in ('n', 'terms'):
        for who, key in (('pc', 'design_s'), ('mc', 'design_s'), ('plain', 'total_s')):
            pts = series(sel, who, key)
            growth[f'{who}_in_{sel}'] = fit([x for x, _ in pts], [y for _, y in pts])
    emit(bench='scale_growth', note='fitted exponent of log(time) on log(n) at p = 2, order 2, '
         'and on log(terms) at n = 10, p >= 2', **growth)

    f16 = in_child('f16')
    cli_whole, rc1 = cli_seconds()
    cli_no_ref, rc2 = cli_seconds('--no-worst-case-reference')
    emit(bench='scale_f16', **f16, cli_whole_s=cli_whole, cli_no_reference_s=cli_no_ref,
         cli_exit_codes=[rc1, rc2], note='in-process medians of 5 (20 for PC order 20); '
         'the CLI times include Python start-up and imports')

    def holds(cond_rows, test):
        bad = [f'{r["n"]}/{r["p"]}/{r["order"]} {r["kind"]}' for r in cond_rows if not test(r)]
        return {'holds': not bad and bool(cond_rows), 'fails_at': bad,
                'members': len(cond_rows)}
    vs_plain = [r for r in rows if r['n'] >= 10 and r['kind'] != 'discrete']
    measured = [r for r in vs_plain if 'speedup_vs_plain' in r]
    targets = {
        'pc_5x_faster_than_plain_n>=10': {
            **holds(measured, lambda r: r['speedup_vs_plain'] >= SPEEDUP_VS_PLAIN and
                    r['trace_y_rel_vs_plain'] <= TRACE_Y_RTOL),
            'plain_not_run': [f'{r["n"]}/{r["p"]}/{r["order"]} {r["kind"]}: '
                              f'{r["plain"].get("skipped") or r["plain"].get("error")}'
                              for r in vs_plain if r not in measured]},
        'pc_faster_than_mc_p>=2_design': holds(
            [r for r in rows if r['p'] >= 2 and 'pc_over_mc' in r],
            lambda r: r['pc_over_mc'] < 1.0),
        'pc_faster_than_mc_p>=2_whole_call': holds(
            [r for r in rows if r['p'] >= 2 and 'pc_over_mc_whole' in r],
            lambda r: r['pc_over_mc_whole'] < 1.0),
        'pc_within_20pc_of_mc_p=1_affine_design': holds(
            [r for r in rows if r['p'] == 1 and r['kind'] == 'affine' and 'pc_over_mc' in r],
            lambda r: r['pc_over_mc'] <= ONE_PARAMETER_SLACK),
        'pc_within_20pc_of_mc_p=1_affine_whole_call': holds(
            [r for r in rows if r['p'] == 1 and r['kind'] == 'affine'
             and 'pc_over_mc_whole' in r],
            lambda r: r['pc_over_mc_whole'] <= ONE_PARAMETER_SLACK),
        'n30_p2_order2_whole_within_60s': holds(
            [r for r in rows if (r['n'], r['p'], r['order'], r['kind']) == (30, 2, 2, 'affine')],
            lambda r: r['pc'].get('whole_s', math.inf) <= N30_SECONDS),
        'peak_rss_within_2GB': holds(rows, lambda r: all(
            r[w].get('peak_rss_mb', 0) <= PEAK_RSS_MB for w in ('pc', 'mc'))),
        'f16_t04_whole_within_2x_design': {
            'holds': f16.get('t04_whole_s', math.inf) <= 2 * f16.get('t04_design_s', 0),
            'ratio': f16.get('t04_whole_s', math.nan) / f16.get('t04_design_s', math.nan)},
        'f16_pc20_whole_within_40ms': {'holds': f16.get('pc20_whole_s', math.inf) <= 0.040},
        'f16_discrete10_design_within_0.5s': {
            'holds': f16.get('discrete10_design_s', math.inf) <= 0.5},
    }
    tensor_rows = [r for r in rows if 'pc_tensor_over_mc' in r]
    information = {
        'pc_tensor_basis_faster_than_mc_p>=2_affine_design': holds(
            tensor_rows, lambda r: r['pc_tensor_over_mc'] < 1.0),
        'pc_tensor_basis_faster_than_mc_p>=2_affine_whole_call': holds(
            tensor_rows, lambda r: r['pc_tensor_over_mc_whole'] < 1.0),
    }
    emit(bench='scale_summary', targets=targets,
         all_hold=all(t['holds'] for t in targets.values()),
         information=information, **SETUP)


if __name__ == '__main__':
    if len(sys.argv) > 1:
        fn = sys.argv[1]
        if fn == 'design':
            out = design(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]),
                         sys.argv[6])
        elif fn == 'plain':
            out = plain(int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5])
        else:
            out = f16_figures()
        print(json.dumps(out))
    else:
        main()
