"""The simulator node with the synthesis node, as separate processes, read back from MCAP."""

import json
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from mcap.reader import make_reader
from rosutil import running, spin_until, trigger, wait_until
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String

from pc_robust_ros.nodes.messages import LATCHED, msg_to_matrix
from pc_robust_ros.runs import RunReader
from pc_robust_ros.runs.reindex import reindex

pytestmark = pytest.mark.ros


def load(run_dir):
    """Every topic of a run, stacked: topic -> TopicSeries."""
    with RunReader(run_dir) as reader:
        return {t: reader.series(t) for t in reader.topics}


def sim_args(f16_yaml, log_dir, **extra):
    """The model file and -p settings (the package's nodes.yaml would outrank -p)."""
    settings = {'log_dir': str(log_dir), 'samples': 200, 'dt': 0.01, 'duration': 2.0,
                'gain_topics': "['/pc_synthesis/gain']", 'real_time_factor': 0.0, **extra}
    args = ['--ros-args', '--params-file', str(f16_yaml)]
    for k, v in settings.items():
        args += ['-p', f'f16_sim:{k}:={v}']
    return args


def runs_in(log_dir):
    return sorted(p for p in Path(log_dir).glob('*') if p.is_dir())


def wait_for_file(path, timeout=60):
    end = time.monotonic() + timeout
    while time.monotonic() < end and not path.exists():
        time.sleep(0.1)
    return path.exists()


@pytest.mark.slow  # over 5 s
def test_a_run_is_logged_and_readable_by_the_plain_mcap_reader(ros, f16_yaml, tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    log_dir = tmp_path / 'runs'
    client = rclpy.create_node('sim_client')
    gain = []
    client.create_subscription(Float64MultiArray, '/pc_synthesis/gain', gain.append, LATCHED)
    with running('synthesis_node', '--ros-args', '--params-file', str(f16_yaml),
                 log_dir=tmp_path), \
            running('f16_sim_node', *sim_args(f16_yaml, log_dir), log_dir=tmp_path):
        # The gain is latched: the simulator gets it whenever it has subscribed.
        assert trigger(client, '/pc_synthesis/synthesize').success
        assert spin_until(client, lambda: gain, 10)
        assert spin_until(client, lambda: len(runs_in(log_dir)) == 1, 30)
        run_dir = runs_in(log_dir)[0]
        assert wait_for_file(run_dir / 'metadata.yaml'), (tmp_path / 'f16_sim_node.log').read_text()
    assert run_dir.name.endswith('_pc_order5')
    mcap_files = list(run_dir.glob('*.mcap'))
    assert len(mcap_files) == 1

    counts, gains, schemas = {}, [], {}
    with open(mcap_files[0], 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        for ch in summary.channels.values():
            schemas[ch.topic] = (summary.schemas[ch.schema_id].name,
                                 summary.schemas[ch.schema_id].encoding, ch.message_encoding)
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == '/pc_synthesis/gain':
                gains.append(np.array(decoded.data).reshape(decoded.layout.dim[0].size,
                                                            decoded.layout.dim[1].size))
            if channel.topic == '/f16_sim/states':
                assert [d.label for d in decoded.layout.dim] == ['samples', 'states']
                assert [d.size for d in decoded.layout.dim] == [200, 5]
        meta = {r.name: r.metadata for r in reader.iter_metadata()}
    expected = {'/f16_sim/states': 'std_msgs/msg/Float64MultiArray',
                '/f16_sim/inputs': 'std_msgs/msg/Float64MultiArray',
                '/f16_sim/mean_square': 'std_msgs/msg/Float64',
                '/f16_sim/run_info': 'std_msgs/msg/String',
                '/f16_sim/samples': 'std_msgs/msg/Float64MultiArray',
                '/f16_sim/initial_state': 'std_msgs/msg/Float64MultiArray',
                '/pc_synthesis/gain': 'std_msgs/msg/Float64MultiArray',
                '/pc_synthesis/report': 'std_msgs/msg/String'}
    assert {t: s[0] for t, s in schemas.items()} == expected
    assert all(s[1:] == ('ros2msg', 'cdr') for s in schemas.values())
    steps = round(2.0 / 0.01)
    assert counts['/f16_sim/states'] == counts['/f16_sim/inputs'] == steps
    assert counts['/f16_sim/mean_square'] == steps
    assert counts['/pc_synthesis/gain'] == counts['/f16_sim/run_info'] == 1
    np.testing.assert_array_equal(gains[0], msg_to_matrix(gain[-1]))
    assert meta['seed']['seed'] == '0' and 'model.A' in meta['model']
    assert 'pc_robust_ros' in meta['versions']

    info = yaml.safe_load((run_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    listed = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    assert listed == counts
    assert info['message_count'] == sum(counts.values())
    assert info['relative_file_paths'] == [mcap_files[0].name]

    # The report of the design, and the Δ draws, travel with the run.
    run = load(run_dir)
    rep = json.loads(run['/pc_synthesis/report'].values[0])
    assert rep['method'] == 'pc' and rep['order'] == 5
    assert run['/f16_sim/samples'].values[0].shape == (200, 1)
    client.destroy_node()


def test_common_random_numbers_and_bad_gains(ros, f16_yaml, tmp_path):
    log_dir = tmp_path / 'runs'
    node = rclpy.create_node('gain_publisher')
    pub = node.create_publisher(Float64MultiArray, '/pc_synthesis/gain', LATCHED)
    log = tmp_path / 'f16_sim_node.log'
    with running('f16_sim_node', *sim_args(f16_yaml, log_dir, duration=0.5), log_dir=tmp_path):
        assert wait_until(lambda: pub.get_subscription_count() > 0, 30)
        bad = Float64MultiArray(data=[0.0] * 10)
        bad.layout.dim = [MultiArrayDimension(label='cols', size=5, stride=10),
                          MultiArrayDimension(label='rows', size=2, stride=2)]
        pub.publish(bad)
        assert wait_until(lambda: "layout labels must be ('rows', 'cols')" in log.read_text())
        wrong_shape = Float64MultiArray(data=[0.0] * 6)
        wrong_shape.layout.dim = [MultiArrayDimension(label='rows', size=2, stride=6),
                                  MultiArrayDimension(label='cols', size=3, stride=3)]
        pub.publish(wrong_shape)
        assert wait_until(lambda: 'matrix must be 2x5, got 2x3' in log.read_text())
        assert runs_in(log_dir) == []

        # Two gains: the same plants and the same initial states for both runs.
        from pc_robust_ros.nodes.messages import matrix_to_msg

        K = np.array([[-0.03, 0.3, 0.3, 1.0, -0.006], [-4.8, 5.7, 440.0, 350.0, -1.0]])
        pub.publish(matrix_to_msg(K))
        assert wait_until(lambda: len(runs_in(log_dir)) >= 1, 30)  # the first run started
        pub.publish(matrix_to_msg(np.zeros((2, 5))))
        end = time.monotonic() + 30
        while time.monotonic() < end and len(list(log_dir.glob('*/metadata.yaml'))) < 2:
            time.sleep(0.1)
    runs = [load(p) for p in runs_in(log_dir)]
    assert len(runs) == 2
    a, b = runs
    np.testing.assert_array_equal(a['/f16_sim/samples'].values[0], b['/f16_sim/samples'].values[0])
    np.testing.assert_array_equal(a['/f16_sim/initial_state'].values[0],
                                  b['/f16_sim/initial_state'].values[0])
    # Each run is the exact discretisation of its own closed loop on those plants.
    import scipy.linalg as sla

    from pc_robust_ros.params import load_model

    model = load_model(f16_yaml)
    deltas, x0 = a['/f16_sim/samples'].values[0], a['/f16_sim/initial_state'].values[0]
    A, B = model.matrices(deltas[:3])
    for topics, gain in ((a, K), (b, np.zeros((2, 5)))):
        x1 = topics['/f16_sim/states'].values[0]
        for s in range(3):
            expected = sla.expm((A[s] + B[s] @ gain) * 0.01) @ x0[s]
            np.testing.assert_allclose(x1[s], expected, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(topics['/f16_sim/inputs'].values[0], x1 @ gain.T,
                                   rtol=1e-12, atol=1e-12)
    node.destroy_node()


@pytest.mark.slow  # over 5 s
def test_sigterm_finishes_the_file_and_sigkill_is_recovered(ros, f16_yaml, tmp_path):
    from pc_robust_ros.nodes.messages import matrix_to_msg

    node = rclpy.create_node('slow_gain_publisher')
    pub = node.create_publisher(Float64MultiArray, '/pc_synthesis/gain', LATCHED)
    K = np.array([[-0.03, 0.3, 0.3, 1.0, -0.006], [-4.8, 5.7, 440.0, 350.0, -1.0]])
    for sig, name in ((signal.SIGTERM, 'term'), (signal.SIGKILL, 'kill')):
        log_dir = tmp_path / name
        with running('f16_sim_node', *sim_args(f16_yaml, log_dir, duration=20.0,
                                               real_time_factor=1.0),
                     log_dir=tmp_path) as proc:
            assert wait_until(lambda: pub.get_subscription_count() > 0, 30)
            pub.publish(matrix_to_msg(K))

            def states(d=log_dir):
                # The file as a crash would leave it now: its complete chunks (flushed
                # every second), read as they are being written.
                try:
                    return RunReader(runs_in(d)[0]).topics['/f16_sim/states'].count
                except Exception:  # noqa: BLE001 - nothing readable yet
                    return 0

            # Wait until more than 100 steps are on disk (under load, waiting for one more
            # flush after the first left 99).
            assert wait_until(lambda f=states: f() > 100, 60)
            proc.send_signal(sig)
            rc = proc.wait(timeout=20)
        (run_dir,) = runs_in(log_dir)
        r = RunReader(run_dir)
        n = r.topics['/f16_sim/states'].count
        if sig == signal.SIGTERM:
            assert rc == 0
            assert (run_dir / 'metadata.yaml').exists() and not r.truncated
            assert 100 < n < 2000
        else:
            assert rc == -signal.SIGKILL
            assert r.truncated and any('cut off' in w for w in r.warnings)
            assert any(f'pc-robust reindex {run_dir}' in w for w in r.warnings)
            assert 100 < n < 2000
            states = r.series('/f16_sim/states').values
            assert states.shape == (n, 200, 5) and np.all(np.isfinite(states))
            # Reindexed, every reader opens it, with every recoverable message.
            recoverable = complete_chunk_messages(next(run_dir.glob('*.mcap')))
            assert r.message_count == recoverable
            result = reindex(run_dir)
            assert result.action == 'rebuilt' and result.messages == recoverable
            with open(next(run_dir.glob('*.mcap')), 'rb') as f:
                assert sum(1 for _ in make_reader(f).iter_messages()) == recoverable
            again = RunReader(run_dir)
            assert not again.truncated and again.message_count == recoverable
            assert again.topics['/f16_sim/states'].count == n
            assert [w.split(':')[0] for w in again.warnings] == ['reindexed']
            from rosbags.rosbag2 import Reader

            with Reader(run_dir) as bag:
                assert bag.message_count == recoverable
                assert sum(1 for _ in bag.messages()) == recoverable
    node.destroy_node()


def complete_chunk_messages(path):
    """Count the messages of the chunks whose CRC holds, with mcap's own stream reader."""
    from mcap.exceptions import McapError
    from mcap.stream_reader import StreamReader, breakup_chunk

    count = 0
    with open(path, 'rb') as f:
        try:
            for record in StreamReader(f, emit_chunks=True).records:
                if type(record).__name__ == 'Chunk':
                    count += sum(type(r).__name__ == 'Message'
                                 for r in breakup_chunk(record, validate_crc=True))
        except (McapError, ValueError, EOFError):
            pass
    return count


def test_unwritable_log_dir_keeps_simulating(ros, f16_yaml, tmp_path):
    from pc_robust_ros.nodes.messages import matrix_to_msg

    blocker = tmp_path / 'afile'
    blocker.write_text('not a directory')
    node = rclpy.create_node('diag_listener')
    pub = node.create_publisher(Float64MultiArray, '/pc_synthesis/gain', LATCHED)
    diags, states = [], []
    from diagnostic_msgs.msg import DiagnosticArray

    node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
    node.create_subscription(Float64MultiArray, '/f16_sim/states', states.append, 10)
    info = []
    node.create_subscription(String, '/f16_sim/run_info', info.append, LATCHED)
    with running('f16_sim_node', *sim_args(f16_yaml, blocker / 'runs', duration=1.0,
                                           real_time_factor=1.0),
                 log_dir=tmp_path) as proc:
        assert wait_until(lambda: pub.get_subscription_count() > 0, 30)
        pub.publish(matrix_to_msg(np.array([[-0.03, 0.3, 0.3, 1.0, -0.006],
                                            [-4.8, 5.7, 440.0, 350.0, -1.0]])))

        def error_seen():
            return any(s.level == s.ERROR and 'run logging failed' in s.message
                       for d in diags for s in d.status if s.name.startswith('f16_sim'))

        assert spin_until(node, lambda: error_seen() and len(states) > 10, 20)
        assert proc.poll() is None
    assert 'runs' in ''.join(s.message for d in diags for s in d.status)
    node.destroy_node()
