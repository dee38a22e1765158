"""pc-robust replay: a logged run comes back on its topics, in order, latched topics latched."""

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from std_msgs.msg import Float64, Float64MultiArray, String

from pc_robust_ros.nodes.messages import LATCHED
from pc_robust_ros.nodes.replay import qos_of
from pc_robust_ros.runs import RunReader, RunWriter
from pc_robust_ros.runs.schema import FLOAT64, FLOAT64_MULTIARRAY, STATE_LABELS, STRING

pytestmark = pytest.mark.ros
STEPS = 60


def make_run(tmp_path):
    rng = np.random.default_rng(5)
    t0 = 1_000_000_000
    with RunWriter(tmp_path / 'runs', 'pc_order5', stamp='replay') as w:
        w.add_topic('/pc_synthesis/gain', FLOAT64_MULTIARRAY, qos='latched')
        w.add_topic('/f16_sim/run_info', STRING, qos='latched')
        w.add_topic('/f16_sim/states', FLOAT64_MULTIARRAY, qos='reliable', labels=STATE_LABELS)
        w.add_topic('/f16_sim/mean_square', FLOAT64, qos='reliable')
        w.write_matrix('/pc_synthesis/gain', rng.normal(size=(2, 5)), log_time_ns=t0)
        w.write_string('/f16_sim/run_info', '{"design": "pc_order5"}', log_time_ns=t0)
        for k in range(STEPS):
            t = t0 + (k + 1) * 10_000_000  # 10 ms apart
            x = rng.normal(size=(20, 5))
            w.write_matrix('/f16_sim/states', x, log_time_ns=t)
            w.write_float64('/f16_sim/mean_square', float((x * x).sum(axis=1).mean()),
                            log_time_ns=t)
        return w.path


def test_replay_into_another_process(ros, tmp_path):
    run_dir = make_run(tmp_path)
    logged = {}
    reader = RunReader(run_dir)
    for m in reader.messages(decode=False):
        logged.setdefault(m.topic, []).append(bytes(m.payload))
    got = {t: [] for t in logged}
    node = rclpy.create_node('replay_listener')
    kinds = {'/pc_synthesis/gain': Float64MultiArray, '/f16_sim/run_info': String,
             '/f16_sim/states': Float64MultiArray, '/f16_sim/mean_square': Float64}
    for topic, kind in kinds.items():
        qos = qos_of(reader.topics[topic].qos)
        qos.depth = 1 if qos.durability == LATCHED.durability else 1000
        node.create_subscription(kind, topic, lambda data, t=topic: got[t].append(data), qos,
                                 raw=True)
    proc = subprocess.Popen([str(Path(sys.prefix) / 'bin' / 'pc-robust'), 'replay', str(run_dir),
                             '--rate', '1', '--delay', '0.5', '--wait-for-subscribers', '30'],
                            stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 30
        while time.monotonic() < end and len(got['/f16_sim/states']) < STEPS:
            rclpy.spin_once(node, timeout_sec=0.05)
        # A latched topic still reaches a subscriber that joins after it was sent.
        late = []
        node.create_subscription(Float64MultiArray, '/pc_synthesis/gain', late.append,
                                 qos_of(reader.topics['/pc_synthesis/gain'].qos), raw=True)
        end = time.monotonic() + 10
        while time.monotonic() < end and not late:
            rclpy.spin_once(node, timeout_sec=0.05)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    for topic in logged:
        assert got[topic] == logged[topic], topic
    assert late == logged['/pc_synthesis/gain']
    node.destroy_node()


def test_replay_errors(tmp_path):
    exe = str(Path(sys.prefix) / 'bin' / 'pc-robust')
    r = subprocess.run([exe, 'replay', str(tmp_path / 'nothing')], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    run_dir = make_run(tmp_path)
    r = subprocess.run([exe, 'replay', str(run_dir), '--topics', '/nope'], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and '/nope is not in the run' in r.stderr
