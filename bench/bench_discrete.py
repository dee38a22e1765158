"""Discrete-time PC design of the F-16 at T = 0.1 s (zero-order hold), orders 1..10.

For each order, in one warm process:

- ``design_wall_s``: ``pc_dlqr`` without verification and worst-case reference (the
  Galerkin projection by growing Gauss rules, the coupled LMI, the sampled certificate
  of 20000 held plants): the median of ``REPEATS`` calls, with their minimum and maximum;
- ``wall_s``: the whole ``pc_dlqr`` call (verification on the 2001-point grid, the
  sampled certificate, the worst-case grid reference, cached after the first call):
  the median of ``REPEATS`` calls;
- ``solve_s``: time in the solvers; the solver and its detail.

Then discrete Theorem 1 (``ems_decay_factor``, the bisection on ρ) of the order-10
design's gain at T = 0.1 s and of the order-5 design's at T = 0.4 s (the demo's).

Target: design_wall_s (the median) <= 0.5 s at order 10.
"""

import json
import resource
import statistics
import time

#: Calls per order whose median is reported (one call varies by up to 1.7x on this VM).
REPEATS = 5


def emit(**kw):
    print(json.dumps(kw), flush=True)


def main():
    from pc_robust_ros.core import ems_decay_factor, pc_dlqr
    from pc_robust_ros.params import load_model

    model = load_model()
    pc_dlqr(model, 0.1, order=1, worst_case_reference=False, verify=False)  # warm up
    for order in range(1, 11):
        times = []
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            r = pc_dlqr(model, 0.1, order=order, worst_case_reference=False, verify=False)
            times.append(time.perf_counter() - t0)
        design = statistics.median(times)
        walls = []
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            full = pc_dlqr(model, 0.1, order=order)
            walls.append(time.perf_counter() - t0)
        wall = statistics.median(walls)
        log = r.verification.solver_log or ()
        emit(bench='discrete_f16_T0.1', order=order, status=str(r.status), solver=r.solver,
             solver_log=log[-1] if log else '', trace_y=r.trace_y, rho=r.rho,
             max_spectral_radius=full.verification.max_spectral_radius,
             solve_s=round(r.solve_time_s, 4), design_wall_s=round(design, 4),
             design_wall_min_s=round(min(times), 4), design_wall_max_s=round(max(times), 4),
             wall_s=round(wall, 4),
             peak_rss_mb=round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1))
    emit(bench='discrete_f16_T0.1', target='design_wall_s <= 0.5 s at order 10',
         met=design <= 0.5, design_wall_s_order10=round(design, 4),
         wall_s_order10=round(wall, 4), met_with_verification=wall <= 0.5)
    for T, order in ((0.1, 10), (0.4, 5)):
        K = pc_dlqr(model, T, order=order, worst_case_reference=False, verify=False).K
        times = []
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            a = ems_decay_factor(model, K, T, order=order)
            times.append(time.perf_counter() - t0)
        log = a.verification.solver_log or ()
        emit(bench='discrete_f16_theorem1', sample_time=T, order=order, status=str(a.status),
             rho=a.rho, solve_s=round(a.solve_time_s, 4),
             wall_s=round(statistics.median(times), 4), solver_log=log[-1] if log else '')


if __name__ == '__main__':
    main()
