"""Throughput of the batch simulator and of the run log, printed as one JSON object.

The F-16 model under its PC design (order 5): 1000 sample plants, 2000 exact steps,
n = 5. Simulation and logging are timed separately; each is the best of a few
repetitions, so that a busy machine reports what the code can do. Logging writes
every step's states as a Float64MultiArray (1000 x 5) to a run log in a temporary
directory, closing the run (summary, fsync, metadata.yaml) inside the timing.

Targets: >= 2e6 plant-steps/s simulated, >= 50 MB/s logged.

    python bench/bench_simulation.py
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time

import numpy as np

from pc_robust_ros.core import synthesize
from pc_robust_ros.core.discretize import discretize
from pc_robust_ros.core.draws import draw_deltas, draw_initial_states
from pc_robust_ros.core.simulate import simulate
from pc_robust_ros.params import load_model
from pc_robust_ros.runs import RunReader, RunWriter
from pc_robust_ros.runs.schema import FLOAT64, FLOAT64_MULTIARRAY, STATE_LABELS

PLANTS, STEPS, DT, REPEATS = 1000, 2000, 0.01, 3
SIM_TARGET, LOG_TARGET = 2e6, 50.0


def best_of(fn, repeats=REPEATS):
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def log_run(log_dir, x, t):
    t0 = 1_700_000_000_000_000_000
    with RunWriter(log_dir, 'bench', metadata={'run': {'plants': PLANTS, 'steps': STEPS}}) as w:
        w.add_topic('/sim/states', FLOAT64_MULTIARRAY, labels=STATE_LABELS)
        w.add_topic('/sim/time', FLOAT64)
        for k in range(x.shape[0]):
            stamp = t0 + round(t[k] * 1e9)
            w.write_matrix('/sim/states', x[k], log_time_ns=stamp)
            w.write_float64('/sim/time', t[k], log_time_ns=stamp)
    return w


def main():
    model = load_model()
    design = synthesize(model, 'pc', order=5)
    rng = np.random.default_rng(20240601)
    deltas = draw_deltas(rng, model, PLANTS)
    x0 = draw_initial_states(rng, PLANTS, model.n, mode='random')

    disc_s, _ = best_of(lambda: discretize(model, design.K, deltas, DT))
    sim_s, res = best_of(lambda: simulate(model, design.K, deltas, x0, DT, STEPS))
    plant_steps = PLANTS * STEPS

    with tempfile.TemporaryDirectory(prefix='bench_simulation_') as tmp:
        runs = []

        def once():
            w = log_run(os.path.join(tmp, f'r{len(runs)}'), res.x, res.t)
            runs.append(w)
            return w

        log_s, w = best_of(once)
        size = os.path.getsize(w.mcap_path)
        series = RunReader(w.path).series('/sim/states', STATE_LABELS)  # speed: bench_runs
        round_trip = bool(np.array_equal(series.values, res.x))

    out = {
        'name': 'simulation',
        'plants': PLANTS,
        'steps': STEPS,
        'n': model.n,
        'm': model.m,
        'dt': DT,
        'repeats': REPEATS,
        'discretize_s': round(disc_s, 6),
        'simulate_s': round(sim_s, 6),
        'simulate_plant_steps_per_s': round(plant_steps / sim_s),
        'simulate_target_plant_steps_per_s': SIM_TARGET,
        'simulate_meets_target': plant_steps / sim_s >= SIM_TARGET,
        'log_messages': 2 * (STEPS + 1),
        'log_bytes': size,
        'log_s': round(log_s, 6),
        'log_MB_per_s': round(size / log_s / 1e6, 1),
        'log_target_MB_per_s': LOG_TARGET,
        'log_meets_target': size / log_s / 1e6 >= LOG_TARGET,
        'round_trip_exact': round_trip,
        'diverged_plants': int(res.diverged.sum()),
        'stable_plants': int(res.stable.sum()),
        'python': sys.version.split()[0],
        'cpus': os.cpu_count(),
    }
    print(json.dumps(out))


if __name__ == '__main__':
    main()
