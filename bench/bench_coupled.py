"""Coupled and non-affine PC designs against a plain dense formulation (cvxpy + CVXOPT).

Two 3-parameter models (``test/models.py`` ``coupled_model``: affine, and non-affine
with ``-exp(0.3 d1)`` and ``-(0.2 + 0.1 d2)**2``) at total degree 2, 3 and 4, each
case in its own process so that its peak RSS is its own:

- ``solve_s``: time in the solvers (the active-subspace rounds, or the fallbacks);
- ``wall_s``: the whole ``synthesize`` call with verification, the sampled
  certificate and the worst-case reference; ``design_wall_s`` without those two;
- ``plain_solve_s``: ``test/dense_reference.py``, the paper's dense LMI posed in cvxpy
  and solved by CVXOPT with its defaults, in the same run; ``ratio`` =
  plain_solve_s / solve_s.

Then the growth with the number of terms for d = 3, 4, 5 at total degree 3, and
its fitted exponent. Targets: ratio >= 10 at degree 4, peak RSS <= 1024 MB and
Clarabel ``Solved`` in every case.
"""

import json
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

TEST = Path(__file__).resolve().parents[1] / 'test'
sys.path.insert(0, str(TEST))


def emit(**kw):
    print(json.dumps(kw), flush=True)


def rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def ours(nonaffine, d, order):
    from models import coupled_model

    from pc_robust_ros.core import synthesize
    model = coupled_model(nonaffine, d)
    synthesize(model, 'pc', order=1, worst_case_reference=False, verify=False)  # warm up
    t0 = time.perf_counter()
    r = synthesize(model, 'pc', order=order, worst_case_reference=False, verify=False)
    design_wall = time.perf_counter() - t0
    t0 = time.perf_counter()
    full = synthesize(model, 'pc', order=order)
    wall = time.perf_counter() - t0
    log = r.verification.solver_log or ()
    return {'status': str(r.status), 'solver': r.solver, 'solver_log': log,
            'clarabel_solved': r.solver == 'clarabel' and 'Solved' in (log[-1] if log else ''),
            'terms': r.blocks.basis_terms, 'lmi_block': max(r.blocks.sizes),
            'solve_s': r.solve_time_s, 'design_wall_s': design_wall, 'wall_s': wall,
            'trace_y': r.trace_y, 'certified_mass': full.certified_mass,
            'mass_lower_bound': full.certified_region.mass_lower_bound,
            'worst_case_gap': full.worst_case_gap, 'peak_rss_mb': rss_mb()}


def plain(nonaffine, d, order):
    from dense_reference import coupled_matrices, theorem3_dense
    A, B = coupled_matrices(nonaffine, d)
    r = theorem3_dense(A, B, np.eye(4), np.eye(1), d, order,
                       points=order + (40 if nonaffine else 2))
    return {'status': r['status'], 'solve_s': r['solve_s'], 'trace_y': r.get('trace_y'),
            'peak_rss_mb': rss_mb()}


def in_child(fn, *args):
    r = subprocess.run([sys.executable, __file__, fn, *map(str, args)], capture_output=True,
                       text=True, timeout=3600)
    if r.returncode != 0:
        return {'error': r.stderr.strip().splitlines()[-1:]}
    return json.loads(r.stdout.strip().splitlines()[-1])


def main():
    for nonaffine in (False, True):
        for order in (2, 3, 4):
            a = in_child('ours', int(nonaffine), 3, order)
            b = in_child('plain', int(nonaffine), 3, order)
            emit(bench='coupled_3_parameters', model='non-affine' if nonaffine else 'affine',
                 order=order, **{k: v for k, v in a.items() if k != 'solver_log'},
                 solver_detail=(a.get('solver_log') or [''])[-1],
                 plain_status=b.get('status'), plain_solve_s=b.get('solve_s'),
                 plain_peak_rss_mb=b.get('peak_rss_mb'),
                 agree_rel=(abs(a['trace_y'] - b['trace_y']) / b['trace_y']
                            if a.get('trace_y') and b.get('trace_y') else None),
                 ratio=(b['solve_s'] / a['solve_s'] if a.get('solve_s') and b.get('solve_s')
                        else None),
                 target_ratio=10 if order == 4 else None, target_peak_rss_mb=1024,
                 target_status='clarabel Solved')
    terms, times = [], []
    for d in (3, 4, 5):
        a = in_child('ours', 1, d, 3)
        terms.append(a['terms'])
        times.append(a['solve_s'])
        emit(bench='coupled_growth', d=d, order=3, terms=a['terms'], solve_s=a['solve_s'],
             design_wall_s=a['design_wall_s'], status=a['status'], solver=a['solver'],
             clarabel_solved=a['clarabel_solved'], peak_rss_mb=a['peak_rss_mb'])
    slope = float(np.polyfit(np.log(terms), np.log(times), 1)[0])
    emit(bench='coupled_growth', model='non-affine', order=3, terms=terms, solve_s=times,
         fitted_exponent=slope)


if __name__ == '__main__':
    if len(sys.argv) > 1:
        fn = {'ours': ours, 'plain': plain}[sys.argv[1]]
        print(json.dumps(fn(bool(int(sys.argv[2])), int(sys.argv[3]), int(sys.argv[4]))))
    else:
        main()
