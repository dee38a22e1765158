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


# -- lossless replay of a simulator run ------------------------------------------------------

SIM_STEPS, SIM_PLANTS = 600, 200


@pytest.fixture(scope='module')
def sim_run(tmp_path_factory, f16):
    """A run of 600 steps of 200 plants, written through the simulator's own log."""
    from test_compare import write_sim_run

    from pc_robust_ros.core import synthesize
    from pc_robust_ros.core.draws import draw_deltas, draw_initial_states

    rng = np.random.default_rng(11)
    deltas = draw_deltas(rng, f16, SIM_PLANTS)
    x0 = draw_initial_states(rng, SIM_PLANTS, f16.n, 'random')
    pc = synthesize(f16, 'pc', order=5)
    run_dir, _ = write_sim_run(tmp_path_factory.mktemp('sim'), f16, pc.K, deltas, x0,
                               report=pc.to_dict(), steps=SIM_STEPS, dt=0.01)
    return run_dir


def listen_to_replay(run_dir, args, qos_for):
    """Replay a run into this process; return what each topic received, and stderr."""
    from rclpy.executors import SingleThreadedExecutor

    reader = RunReader(run_dir)
    kinds = {'std_msgs/msg/Float64MultiArray': Float64MultiArray,
             'std_msgs/msg/String': String, 'std_msgs/msg/Float64': Float64}
    node = rclpy.create_node('lossless_listener')
    got = {t: [] for t in reader.topics}
    for topic, info in reader.topics.items():
        node.create_subscription(kinds[info.type], topic,
                                 lambda data, t=topic: got[t].append(data), qos_for(info),
                                 raw=True)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    proc = subprocess.Popen([str(Path(sys.prefix) / 'bin' / 'pc-robust'), 'replay', str(run_dir),
                             '--delay', '0.5', '--wait-for-subscribers', '30', *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        while proc.poll() is None:
            executor.spin_once(timeout_sec=0.05)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        node.destroy_node()
    assert proc.returncode == 0, err
    logged = {t: [] for t in reader.topics}
    for m in reader.messages(decode=False):
        logged[m.topic].append(bytes(m.payload))
    return got, logged, err


def keep_all(info):
    from rclpy.qos import HistoryPolicy

    qos = qos_of(info.qos)
    if qos.durability != LATCHED.durability:
        qos.history = HistoryPolicy.KEEP_ALL
    return qos


@pytest.mark.slow  # over 5 s
@pytest.mark.parametrize('rate', ['1', '0'])
def test_replay_loses_nothing_at_any_rate(ros, sim_run, rate):
    got, logged, err = listen_to_replay(sim_run, ['--rate', rate], keep_all)
    assert len(logged['/f16_sim/states']) == SIM_STEPS
    for topic, msgs in logged.items():
        assert len(got[topic]) == len(msgs), (topic, len(got[topic]), len(msgs))
        assert all(same_cdr(a, b) for a, b in zip(got[topic], msgs, strict=True)), topic
    assert 'warning' not in err, err


def same_cdr(received, recorded):
    """Whether a received payload is the recorded one; DDS pads payloads to 4 bytes."""
    pad = len(received) - len(recorded)
    return received[:len(recorded)] == recorded and 0 <= pad < 4 and \
        received[len(recorded):] == bytes(pad) and len(received) % 4 == 0 or received == recorded


@pytest.mark.slow  # over 5 s
def test_replay_says_when_a_subscriber_may_lose_messages(ros, sim_run):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    def best_effort(info):
        if info.name == '/f16_sim/states':
            return QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        return keep_all(info)

    got, logged, err = listen_to_replay(sim_run, ['--rate', '0', '--topics', '/f16_sim/states',
                                                  '/f16_sim/run_info'], best_effort)
    assert ('pc-robust replay: warning: /lossless_listener subscribes to /f16_sim/states best '
            'effort: it may lose messages') in err
    assert len(got['/f16_sim/run_info']) == 1
    assert same_cdr(got['/f16_sim/run_info'][0], logged['/f16_sim/run_info'][0])


def test_replay_of_a_cut_off_run_names_reindex(tmp_path):
    from test_reindex import cut_run

    w, _, _ = cut_run(tmp_path, 0.5)
    r = subprocess.run([str(Path(sys.prefix) / 'bin' / 'pc-robust'), 'replay', str(w.path),
                        '--topics', '/nope'], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert f'run `pc-robust reindex {w.path}` to make it a complete rosbag2 run' in r.stderr
