"""A coverage design against a PC design of the same model: at most 3x its time.

For each case, in one warm process (the worst-case reference cached by a first call of
each), the two calls alternate ``REPEATS`` times and the medians are reported:

- ``pc_wall_s``: the PC design of the model (``pc_lqr`` / ``pc_dlqr`` at order 5, with
  its verification and worst-case reference), as the package designs by default;
- ``coverage_wall_s``: ``coverage_lqr`` / ``coverage_dlqr`` at the coverage given, with
  its verification, worst-case reference and comparisons (the central box and the PC
  design of the nearest order); ``coverage_search_s`` without the comparisons and the
  verification (the box search and the certificate alone);
- ``ratio``: coverage_wall_s / pc_wall_s; target <= 3.

Cases: the F-16 with d ~ normal(0, 0.5) at 0.999 and d ~ U(-1, 1) at 0.99 (the issue's
"done when"), the two-parameter F-16 at 0.99 (whose PC design is coupled), and the F-16
held at T = 0.1 s at 0.99 (a sampled certificate).
"""

import json
import statistics
import sys
import time
from pathlib import Path

#: Alternating calls per case whose medians are reported (timings vary by up to 2x on a
#: shared 2-core VM; compare the two columns of one run, not runs).
REPEATS = 7


def emit(**kw):
    print(json.dumps(kw), flush=True)


def _timed(f):
    t0 = time.perf_counter()
    r = f()
    return time.perf_counter() - t0, r


def main():
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test'))
    from models import f16_with, two_parameter_f16

    from pc_robust_ros.core import coverage_dlqr, coverage_lqr, pc_dlqr, pc_lqr
    from pc_robust_ros.params import load_model

    f16 = load_model()
    cases = [
        ('f16_normal_0.5', f16_with(f16, 'normal(0, 0.5)'), 0.999, 0.0),
        ('f16_uniform', f16, 0.99, 0.0),
        ('f16_two_parameters', two_parameter_f16(f16), 0.99, 0.0),
        ('f16_held_T0.1', f16, 0.99, 0.1),
    ]
    worst = 0.0
    for name, model, c, T in cases:
        if T:
            pc = lambda m=model, T=T: pc_dlqr(m, T, order=5)  # noqa: E731
            cov = lambda m=model, T=T, c=c: coverage_dlqr(m, T, c)  # noqa: E731
            bare = lambda m=model, T=T, c=c: coverage_dlqr(  # noqa: E731
                m, T, c, compare=False, verify=False, worst_case_reference=False)
        else:
            pc = lambda m=model: pc_lqr(m, order=5)  # noqa: E731
            cov = lambda m=model, c=c: coverage_lqr(m, c)  # noqa: E731
            bare = lambda m=model, c=c: coverage_lqr(  # noqa: E731
                m, c, compare=False, verify=False, worst_case_reference=False)
        pc()
        cov()  # warm up: imports, scalings, the worst-case reference
        tp, tc, tb = [], [], []
        for _ in range(REPEATS):
            t, rp = _timed(pc)
            tp.append(t)
            t, rc = _timed(cov)
            tc.append(t)
            t, _ = _timed(bare)
            tb.append(t)
        ratio = statistics.median(tc) / statistics.median(tp)
        worst = max(worst, ratio)
        emit(bench='coverage', case=name, coverage=c, sample_time=T,
             status=str(rc.status), certificate=rc.coverage.certificate,
             certified_mass=rc.certified_mass, trace_y=rc.trace_y,
             pc_order5_trace_y=rp.trace_y, pc_order5_certified_mass=rp.certified_mass,
             solves=rc.coverage.solves, pc_wall_s=round(statistics.median(tp), 4),
             coverage_wall_s=round(statistics.median(tc), 4),
             coverage_search_s=round(statistics.median(tb), 4),
             coverage_wall_min_s=round(min(tc), 4), coverage_wall_max_s=round(max(tc), 4),
             ratio=round(ratio, 2))
    emit(bench='coverage', target='coverage_wall_s <= 3 x pc_wall_s in every case',
         met=worst <= 3.0, worst_ratio=round(worst, 2))


if __name__ == '__main__':
    main()
