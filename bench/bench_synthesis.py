"""Synthesis speed: F-16 PC and MC, split against the paper's dense form, the coupled LMI.

Prints one JSON object per figure. Targets (issue text) are printed beside the
measurements; they are not asserted.
"""

import json
import statistics
import time

import numpy as np

from pc_robust_ros.core import synthesize
from pc_robust_ros.params import load_model, model_from_parameters


def emit(**kw):
    print(json.dumps(kw), flush=True)


def timed(fn, repeats):
    walls, solves, r = [], [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        r = fn()
        walls.append(time.perf_counter() - t0)
        solves.append(r.solve_time_s)
    return r, statistics.median(walls), statistics.median(solves)


def three_parameter_model(f16):
    p = dict(f16.source)
    p['model.uncertainty.names'] = ['d1', 'd2', 'd3']
    p['model.uncertainty.densities'] = ['uniform(-1, 1)', 'beta(2, 5, -1, 1)', 'normal(0, 0.2)']
    A = list(p['model.A'])
    A[2] = '-7.2748*(1 + 0.4*d1)'
    A[7] = '0.9276*(1 + 0.4*d2)'
    A[11] = '-0.6436*(1 + 0.3*d3)'
    p['model.A'] = A
    return model_from_parameters(p)


def main():
    f16 = load_model()
    synthesize(f16, 'pc', order=5)  # warm the process (imports, caches)

    r, wall, solve = timed(lambda: synthesize(f16, 'pc', order=20), 20)
    emit(bench='f16_pc_order20_theorem3', status=r.status, solver=r.solver, wall_s=wall,
         solve_s=solve, target_wall_s=0.2, note='warm process, median of 20, reduced, '
         'with verification and the worst-case reference')

    # Split (reduced) against the paper's dense form, orders 1..5.
    for order in range(1, 6):
        rs, ws, ss = timed(lambda o=order: synthesize(f16, 'pc', order=o), 5)
        rd, wd, sd = timed(lambda o=order: synthesize(f16, 'pc', order=o, formulation='dense',
                                                      worst_case_reference=False,
                                                      verify=False), 1)
        emit(bench='f16_split_vs_dense', order=order, split_solve_s=ss, dense_solve_s=sd,
             ratio=sd / ss, dense_status=rd.status, dense_solver=rd.solver,
             agree_rel=abs(rd.trace_y - rs.trace_y) / rs.trace_y if rd.ok else None,
             target_ratio_at_order5=100)

    for S in (2000,):
        r, wall, solve = timed(lambda s=S: synthesize(f16, 'mc', samples=s, seed=0), 5)
        emit(bench='f16_mc', samples=S, reduced=True, status=r.status, solver=r.solver,
             wall_s=wall, solve_s=solve, target_wall_s=10.0, target_solve_s=0.02,
             blocks=r.blocks.count)
        r, wall, solve = timed(lambda s=S: synthesize(f16, 'mc', samples=s, seed=0,
                                                      reduce=False), 1)
        emit(bench='f16_mc', samples=S, reduced=False, status=r.status, solver=r.solver,
             wall_s=wall, solve_s=solve, target_wall_s=10.0, blocks=r.blocks.count)

    for reduce in (True, False):
        r, wall, solve = timed(lambda red=reduce: synthesize(f16, 'pc', order=20,
                                                             reduce=red), 5)
        emit(bench='f16_pc_order20', reduced=reduce, status=r.status, solver=r.solver,
             wall_s=wall, solve_s=solve, blocks=r.blocks.count,
             target_solve_s=0.02 if reduce else None)

    # How time grows with the number of PC terms (unreduced split: one block per term).
    terms, times = [], []
    for order in (2, 4, 8, 12, 16, 20, 30, 40):
        r, wall, solve = timed(lambda o=order: synthesize(f16, 'pc', order=o, reduce=False,
                                                          worst_case_reference=False,
                                                          verify=False), 3)
        terms.append(order + 1)
        times.append(solve)
    slope = float(np.polyfit(np.log(terms), np.log(times), 1)[0])
    emit(bench='growth_with_pc_terms', formulation='split, unreduced', terms=terms,
         solve_s=times, fitted_exponent=slope)

    m3 = three_parameter_model(f16)
    terms, times = [], []
    for order in (1, 2, 3, 4):
        r, wall, solve = timed(lambda o=order: synthesize(m3, 'pc', order=o,
                                                          worst_case_reference=False), 1)
        terms.append(r.blocks.basis_terms)
        times.append(wall)
        emit(bench='three_parameter_total_degree', order=order, terms=terms[-1],
             formulation=r.formulation, status=r.status, solver=r.solver, wall_s=wall,
             solve_s=solve, target_wall_s=5.0 if order == 4 else None,
             densities=[p.density.spec() for p in m3.parameters])
    slope = float(np.polyfit(np.log(terms), np.log(times), 1)[0])
    emit(bench='growth_with_pc_terms', formulation='coupled, total degree, d = 3',
         terms=terms, wall_s=times, fitted_exponent=slope)


if __name__ == '__main__':
    main()
