"""Service round trip of the synthesis node: call -> gain received, minus the solve time.

Starts ``synthesis_node`` with config/f16.yaml (PC, order 5) in its own process
and ROS domain, calls ``/pc_synthesis/synthesize`` 20 times from this process,
and prints one JSON object. Target: median overhead <= 50 ms.
"""

import json
import os
import random
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)

import rclpy  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from pc_robust_ros.nodes.messages import LATCHED  # noqa: E402
from pc_robust_ros.params import default_params_file  # noqa: E402

CALLS = 20


def main():
    exe = Path(sys.prefix) / 'bin' / 'synthesis_node'
    proc = subprocess.Popen([str(exe), '--ros-args', '--params-file', str(default_params_file())],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rclpy.init()
    node = rclpy.create_node('bench_service')
    gains, reports = [], []
    node.create_subscription(Float64MultiArray, '/pc_synthesis/gain',
                             lambda m: gains.append(time.perf_counter()), LATCHED)
    node.create_subscription(String, '/pc_synthesis/report',
                             lambda m: reports.append(json.loads(m.data)), LATCHED)
    cli = node.create_client(Trigger, '/pc_synthesis/synthesize')
    try:
        assert cli.wait_for_service(timeout_sec=60), 'the node did not start'
        overheads, round_trips, solves = [], [], []
        for i in range(CALLS + 1):
            n_gain, n_rep = len(gains), len(reports)
            t0 = time.perf_counter()
            fut = cli.call_async(Trigger.Request())
            while not (fut.done() and len(gains) > n_gain and len(reports) > n_rep):
                rclpy.spin_once(node, timeout_sec=0.01)
                if time.perf_counter() - t0 > 60:
                    raise RuntimeError('no answer within 60 s')
            if i == 0:
                continue  # the first call starts the worker process's caches
            rt = gains[-1] - t0
            solve = reports[-1]['solve_time_s']
            round_trips.append(rt)
            solves.append(solve)
            overheads.append(rt - solve)
        print(json.dumps({
            'bench': 'service_round_trip', 'calls': CALLS,
            'median_overhead_s': statistics.median(overheads),
            'median_round_trip_s': statistics.median(round_trips),
            'median_solve_s': statistics.median(solves),
            'max_overhead_s': max(overheads), 'target_median_overhead_s': 0.05,
            'note': 'overhead = call to gain received, minus the solver time reported; it '
                    'includes building the LMI, verification and the worst-case reference'}))
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)


if __name__ == '__main__':
    main()
