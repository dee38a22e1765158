"""The synthesis node, in process and as a separate process, through real rclpy clients."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from rosutil import (
    BIN,
    get_parameters,
    running,
    set_parameters,
    spin_until,
    stop,
    trigger,
    wait_until,
)
from std_msgs.msg import Float64MultiArray, String

from pc_robust_ros.core import synthesize
from pc_robust_ros.nodes.messages import LATCHED, REQUESTS, msg_to_matrix
from pc_robust_ros.params import read_parameters

pytestmark = pytest.mark.ros


class Latest:
    """The latest message of a latched topic."""

    def __init__(self, node, kind, topic):
        self.msgs = []
        self.sub = node.create_subscription(kind, topic, self.msgs.append, LATCHED)

    @property
    def last(self):
        return self.msgs[-1] if self.msgs else None


def _overrides(f16_yaml, node='pc_synthesis', **settings):
    params = read_parameters([f16_yaml, f16_yaml.with_name('nodes.yaml')], node)
    params.update(settings)
    return [Parameter(k, value=v) for k, v in params.items()]


@contextmanager
def in_process(f16_yaml, client_name, **settings):
    """Yield a client node spun with an in-process pc_synthesis node of these settings."""
    from pc_robust_ros.nodes.synthesis import SynthesisNode

    node = SynthesisNode(parameter_overrides=_overrides(f16_yaml, **settings))
    client = rclpy.create_node(client_name)
    ex = rclpy.executors.MultiThreadedExecutor(num_threads=4)
    ex.add_node(node)
    ex.add_node(client)
    threading.Thread(target=ex.spin, daemon=True).start()
    try:
        yield client
    finally:
        ex.shutdown()
        node.close()
        node.destroy_node()
        client.destroy_node()


def test_in_process_gain_equals_core(ros, f16_yaml, f16):
    with in_process(f16_yaml, 'in_process_client', order=3) as client:
        gain = Latest(client, Float64MultiArray, '/pc_synthesis/gain')
        report = Latest(client, String, '/pc_synthesis/report')
        res = trigger_threaded(client, '/pc_synthesis/synthesize')
        assert res.success, res.message
        assert res.message.startswith('optimal: tr Y = 740.15')
        assert wait_until(lambda: gain.last is not None and report.last is not None)
        msg = gain.last
        assert [d.label for d in msg.layout.dim] == ['rows', 'cols']
        assert [(d.size, d.stride) for d in msg.layout.dim] == [(2, 10), (5, 5)]
        assert msg.layout.data_offset == 0
        K = msg_to_matrix(msg)
        np.testing.assert_allclose(K, synthesize(f16, 'pc', order=3).K, rtol=1e-9, atol=1e-12)
        rep = json.loads(report.last.data)
        assert rep['status'] == 'optimal' and rep['order'] == 3
        assert rep['model_hash'] == f16.hash and rep['parameters']['order'] == 3
        assert rep['parameters']['model.A'][2] == '-7.2748*(1 + 0.4*d)'


def test_sample_time_through_the_service_and_the_report(ros, f16_yaml, f16):
    """A discrete-time design (T = 0.4 s) over ROS: gain, report and diagnostics say so."""
    from diagnostic_msgs.msg import DiagnosticArray

    with in_process(f16_yaml, 'sample_time_client', order=3, sample_time=0.4,
                    worst_case_reference=False) as client:
        diags = []
        client.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
        gain = Latest(client, Float64MultiArray, '/pc_synthesis/gain')
        report = Latest(client, String, '/pc_synthesis/report')
        res = trigger_threaded(client, '/pc_synthesis/synthesize')
        assert res.success, res.message
        assert ', sample time 0.4 s, solve ' in res.message
        assert wait_until(lambda: gain.last is not None and report.last is not None)
        ref = synthesize(f16, 'pc', order=3, sample_time=0.4, worst_case_reference=False)
        np.testing.assert_allclose(msg_to_matrix(gain.last), ref.K, rtol=1e-9, atol=1e-12)
        rep = json.loads(report.last.data)
        assert rep['sample_time'] == 0.4 and rep['parameters']['sample_time'] == 0.4
        assert rep['rho'] == pytest.approx(ref.rho, rel=1e-12)
        assert rep['verification']['max_spectral_radius'] < 0.96
        assert wait_until(lambda: any(
            kv.key == 'sample_time' and kv.value == '0.4'
            for a in diags for st in a.status for kv in st.values), 10)


def trigger_threaded(node, service, timeout=60.0):
    from std_srvs.srv import Trigger

    cli = node.create_client(Trigger, service)
    assert cli.wait_for_service(timeout_sec=10)
    fut = cli.call_async(Trigger.Request())
    assert wait_until(fut.done, timeout)
    return fut.result()


def test_cross_process(ros, f16_yaml, f16, tmp_path):
    client = rclpy.create_node('cross_process_client')
    with running('synthesis_node', '--ros-args', '--params-file', str(f16_yaml),
                 log_dir=tmp_path) as proc:
        res = trigger(client, '/pc_synthesis/synthesize')
        assert res is not None and res.success, (res, (tmp_path / 'synthesis_node.log').read_text())
        # A subscriber that joins after the publication still gets the gain.
        gain = Latest(client, Float64MultiArray, '/pc_synthesis/gain')
        assert spin_until(client, lambda: gain.last is not None, 10)
        K5 = msg_to_matrix(gain.last, shape=(2, 5))
        np.testing.assert_allclose(K5, synthesize(f16, 'pc', order=5).K, rtol=1e-9, atol=1e-12)

        # A new order through the parameter service gives a new gain on the next call.
        (r,) = set_parameters(client, '/pc_synthesis', {'order': 10})
        assert r.successful
        assert get_parameters(client, '/pc_synthesis', ['order']) == [10]
        res = trigger(client, '/pc_synthesis/synthesize')
        assert res.success and 'tr Y = 728.75' in res.message
        assert spin_until(client, lambda: len(gain.msgs) >= 2, 10)
        assert not np.allclose(msg_to_matrix(gain.last), K5)

        # Bad parameters are refused with a reason naming the field; nothing changes.
        bad = {'order': -1, 'method': 'bayes', 'model.R': [1.0, 0.0, 0.0, -1.0],
               'solver': 'cvxpy:NOSUCH'}
        for name, value in bad.items():
            (r,) = set_parameters(client, '/pc_synthesis', {name: value})
            assert not r.successful and name.split('.')[-1] in r.reason, r.reason
        A = list(read_parameters(f16_yaml)['model.A'])
        A[3] = '-32.1739*z'
        (r,) = set_parameters(client, '/pc_synthesis', {'model.A': A})
        assert not r.successful and "model.A[0,3]" in r.reason and "unknown name 'z'" in r.reason
        assert get_parameters(client, '/pc_synthesis', ['order']) == [10]

        # The solver gateway and skipping the worst-case reference, as node parameters.
        (r,) = set_parameters(client, '/pc_synthesis', {'solver': 'cvxpy:CLARABEL',
                                                        'worst_case_reference': False},
                              atomic=True)
        assert r.successful, r.reason
        res = trigger(client, '/pc_synthesis/synthesize')
        assert res.success and 'tr Y = 728.75' in res.message, res.message
        assert res.message.endswith('(cvxpy:CLARABEL)'), res.message

        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
    client.destroy_node()


@pytest.mark.parametrize('executable', ['synthesis_node', 'f16_sim_node'])
def test_a_ctrl_c_while_the_node_still_imports_ends_it_quietly(executable, tmp_path):
    # The Ctrl-C comes once numpy's C extension is mapped: the node still imports scipy
    # and rclpy then. (A fixed 0.3 s after start came, under load, before the interpreter
    # had imported its site module: Python's own fatal error, before any code of ours.)
    out = tmp_path / 'out.log'
    with out.open('w') as f:
        proc = subprocess.Popen([str(BIN / executable)], stdout=f, stderr=subprocess.STDOUT)
        maps = Path(f'/proc/{proc.pid}/maps')
        assert wait_until(lambda: proc.poll() is None and '_multiarray_umath' in
                          maps.read_text(), 30), out.read_text()
        proc.send_signal(signal.SIGINT)
        hung = stop(proc, out)
    assert hung is None, hung
    assert proc.returncode == 0 and 'Traceback' not in out.read_text(), out.read_text()


def test_a_ctrl_c_during_the_imports_is_held_back_and_taken_as_a_stop(monkeypatch):
    # A KeyboardInterrupt inside a C extension's initialisation comes out as an
    # ImportError of that extension (rclpy's "initialization failed", numpy's
    # 'PyCapsule_Import could not import module "datetime"'): the imports must not see it.
    from pc_robust_ros.nodes import executables

    steps = []

    def imports(name):
        # A Ctrl-C in the middle of the imports, to the main thread (the executable has no
        # other then; pytest's process may have threads that do not hold SIGINT back).
        signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)
        time.sleep(0.05)
        steps.append('imported')  # not interrupted
        return type('Module', (), {'main': staticmethod(lambda: steps.append('ran') or 5)})

    monkeypatch.setattr(executables.importlib, 'import_module', imports)
    previous = signal.getsignal(signal.SIGINT)
    try:
        assert executables.synthesis_node() == 0
        assert steps == ['imported']  # the stop was taken before the node ran
        signal.signal(signal.SIGINT, previous)
        monkeypatch.setattr(executables.importlib, 'import_module',
                            lambda name: type('M', (), {'main': staticmethod(lambda: 5)}))
        assert executables.synthesis_node() == 5  # without a Ctrl-C the node runs
    finally:
        signal.signal(signal.SIGINT, previous)

    def missing(name):
        raise ImportError('no module named rclpy')

    monkeypatch.setattr(executables.importlib, 'import_module', missing)
    with pytest.raises(ImportError, match='no module named rclpy'):
        executables.synthesis_node()


# A signal that lands while the node is being built: rclpy's handler shuts the context
# down, and creating the next entity fails ("the given context is not valid"), or
# rclpy's shutdown and ours race ("rcl_shutdown already called"). Under load, 2 of 40
# SIGINTs 0.2-2 s after start ended so (exit 2 with an error line, exit 1 with a
# traceback). Both are a stop, exit 0.
_STOPPED_WHILE_BUILDING = """
import sys
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from pc_robust_ros.nodes.parameters import run_node

def make_node():
    rclpy.shutdown()  # what rclpy's signal handler does
    raise RCLError('error creating node: the given context is not valid')

sys.exit(run_node(make_node, 'probe', 1, args=[]))
"""
_SHUTDOWN_RACE = """
import sys
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.node import Node
from pc_robust_ros.nodes.parameters import run_node

class Probe(Node):
    def __init__(self):
        super().__init__('probe')
        self.create_timer(0.1, rclpy.shutdown)  # a signal, once the node spins
    def close(self):
        pass

def racing():
    raise RCLError('failed to shutdown: rcl_shutdown already called on the given context')

rclpy.try_shutdown = racing
sys.exit(run_node(Probe, 'probe', 2, args=[]))
"""


_HUNG_TEARDOWN = """
import sys
import time
import rclpy
from rclpy.node import Node
from pc_robust_ros.nodes import parameters

class Probe(Node):
    def __init__(self):
        super().__init__('probe')
        self.create_timer(0.1, rclpy.shutdown)
    def close(self):
        print('closed', flush=True)
    def destroy_node(self):
        time.sleep(600)  # the middleware's teardown, hung

parameters.TEARDOWN_S = 1.0
sys.exit(parameters.run_node(Probe, 'probe', 2, args=[]))
"""


def test_a_hung_teardown_ends_with_the_stacks_after_our_own_close():
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, '-c', _HUNG_TEARDOWN], capture_output=True,
                       text=True, timeout=60, cwd='/')
    assert time.monotonic() - t0 < 30
    assert r.returncode == 1 and r.stdout == 'closed\n'
    assert 'Timeout (0:00:01)!' in r.stderr and 'in destroy_node' in r.stderr, r.stderr


@pytest.mark.parametrize('script', [_STOPPED_WHILE_BUILDING, _SHUTDOWN_RACE],
                         ids=['while_building', 'shutdown_race'])
def test_a_signal_during_start_up_or_teardown_is_a_stop(script):
    r = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                       timeout=60, cwd='/')
    assert (r.returncode, r.stdout, r.stderr) == (0, '', '')


def test_sigusr1_prints_the_stacks_and_the_node_goes_on(ros, f16_yaml, tmp_path):
    client = rclpy.create_node('stacks_client')
    with running('synthesis_node', '--ros-args', '--params-file', str(f16_yaml),
                 log_dir=tmp_path) as proc:
        assert get_parameters(client, '/pc_synthesis', ['order'], timeout=30) == [5]
        proc.send_signal(signal.SIGUSR1)
        log = tmp_path / 'synthesis_node.log'
        assert wait_until(lambda: 'Current thread' in log.read_text(), 10), log.read_text()
        assert 'parameters.py' in log.read_text()  # the main thread, spinning in run_node
        assert get_parameters(client, '/pc_synthesis', ['order']) == [5]
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
    client.destroy_node()


def test_atomic_model_change_and_failures(ros, f16_yaml, tmp_path):
    client = rclpy.create_node('atomic_client')
    with running('synthesis_node', '--ros-args', '--params-file', str(f16_yaml),
                 log_dir=tmp_path):
        assert trigger(client, '/pc_synthesis/synthesize').success
        gain = Latest(client, Float64MultiArray, '/pc_synthesis/gain')
        report = Latest(client, String, '/pc_synthesis/report')
        assert spin_until(client, lambda: gain.last is not None, 10)
        first = msg_to_matrix(gain.last)

        # A 2-state model needs A, B, Q, states together: one at a time is refused.
        two = {'model.states': ['x', 'v'], 'model.inputs': ['f'],
               'model.A': ['0', '1', '-2*(1 + 0.3*d)', '-0.4'], 'model.B': [0.0, 1.0],
               'model.Q': [1.0, 0.0, 0.0, 1.0], 'model.R': [1.0]}
        (r,) = set_parameters(client, '/pc_synthesis', {'model.A': two['model.A']})
        assert not r.successful and 'model.A must have 5x5 = 25 entries' in r.reason
        (r,) = set_parameters(client, '/pc_synthesis', two, atomic=True)
        assert r.successful, r.reason
        res = trigger(client, '/pc_synthesis/synthesize')
        assert res.success
        assert spin_until(client, lambda: len(gain.msgs) >= 2, 10)
        assert msg_to_matrix(gain.last).shape == (1, 2)

        # An infeasible decay rate: success=false with the reason; the gain stays.
        two_bad = {**two, 'model.A': ['-1 + 0.1*d', '0', '0', '1'], 'model.B': [0.0, 1.0]}
        assert set_parameters(client, '/pc_synthesis', two_bad, atomic=True)[0].successful
        # Together: theorem 2 alone (decay_rate 0) is refused when it is set.
        assert set_parameters(client, '/pc_synthesis', {'theorem': 2, 'decay_rate': 3.0},
                              atomic=True)[0].successful
        kept = msg_to_matrix(gain.last)
        res = trigger(client, '/pc_synthesis/synthesize')
        assert not res.success and res.message.startswith('infeasible')
        assert spin_until(client, lambda: report.last is not None and
                          json.loads(report.last.data)['status'] == 'infeasible', 10)
        rep = json.loads(report.last.data)
        assert rep['gain_published'] is False and rep['gain_unchanged'] is True
        assert 'no gain certifies decay rate 3' in rep['reason']
        late = Latest(client, Float64MultiArray, '/pc_synthesis/gain')
        assert spin_until(client, lambda: late.last is not None, 10)
        np.testing.assert_array_equal(msg_to_matrix(late.last), kept)
        assert not np.array_equal(kept, first)
    client.destroy_node()


@pytest.mark.slow  # over 5 s
def test_busy_and_responsive_during_a_solve(ros, f16_yaml, tmp_path):
    client = rclpy.create_node('busy_client')
    # Every one of 400 samples imposed, in cvxopt: a solve of a second or more (Clarabel
    # imposes them on an active subset of the blocks and takes 20 ms).
    with running('synthesis_node', '--ros-args', '--params-file', str(f16_yaml),
                 '-r', '__node:=mc_synthesis', '-p', 'mc_synthesis:method:=mc',
                 '-p', 'mc_synthesis:samples:=400',
                 '-p', 'mc_synthesis:reduce:=false', '-p', 'mc_synthesis:solver:=cvxopt',
                 log_dir=tmp_path):
        from std_srvs.srv import Trigger

        # 30 calls at once (the default service profile kept 10 and dropped the rest): one
        # solves, every other is answered busy at once, and none goes unanswered.
        cli = client.create_client(Trigger, '/mc_synthesis/synthesize', qos_profile=REQUESTS)
        assert cli.wait_for_service(timeout_sec=20)
        calls = [cli.call_async(Trigger.Request()) for _ in range(30)]
        assert spin_until(client, lambda: sum(f.done() for f in calls) >= 29, 30), \
            sum(f.done() for f in calls)
        # Parameters answer while the solve runs.
        t0 = time.monotonic()
        assert get_parameters(client, '/mc_synthesis', ['samples']) == [400]
        assert time.monotonic() - t0 < 2.0
        assert spin_until(client, lambda: all(f.done() for f in calls), 120)
        answers = sorted(f.result().message[:6] for f in calls)
        assert answers == ['busy: '] * 29 + ['optima'], answers
    client.destroy_node()


def test_bad_parameter_file_stops_with_a_clear_error(tmp_path, f16_yaml):
    import subprocess
    import sys
    from pathlib import Path

    bad = tmp_path / 'bad.yaml'
    bad.write_text(f16_yaml.with_name('nodes.yaml').read_text().replace(
        'order: 5', 'order: 5\n    ordr: 3'))
    r = subprocess.run([str(Path(sys.prefix) / 'bin' / 'synthesis_node'), '--ros-args',
                        '--params-file', str(bad)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "unknown parameter 'ordr'" in r.stderr and 'Traceback' not in r.stderr


SPRING = """\
/**:
  ros__parameters:
    model:
      states: [x, v]
      inputs: [f]
      uncertainty:
        names: [k]
        densities: ['uniform(-1, 1)']
      A: ['0', '1', '-2*(1 + 0.3*k)', '-0.4']
      B: [0.0, 1.0]
      Q: [1.0, 0.0, 0.0, 1.0]
      R: [1.0]
"""


def test_a_model_file_set_is_read_and_built_once_and_handed_to_the_worker_as_built(
        ros, f16_yaml, tmp_path, monkeypatch):
    from concurrent.futures import Future

    import pc_robust_ros.params.model_params as mp
    from pc_robust_ros.nodes.synthesis import SynthesisNode

    path = tmp_path / 'spring.yaml'
    path.write_text(SPRING)
    node = SynthesisNode(parameter_overrides=_overrides(f16_yaml))
    try:
        calls = {'read_parameters': 0, 'model_from_parameters': 0}

        def counted(name):
            real = getattr(mp, name)

            def wrapper(*args, **kwargs):
                calls[name] += 1
                return real(*args, **kwargs)
            return wrapper

        for name in calls:
            monkeypatch.setattr(mp, name, counted(name))
        (r,) = node.set_parameters([Parameter('model_file', value=str(path))])
        assert r.successful, r.reason
        # Expanded (_pre_set), judged (_on_set), applied (_after_set): one read, one build.
        assert calls == {'read_parameters': 1, 'model_from_parameters': 1}
        model = node._params.snapshot().model
        assert model.states == ('x', 'v')
        # A refused file is read once too, and the node keeps its model.
        path.with_name('bad.yaml').write_text(SPRING.replace("R: [1.0]", "R: [-1.0]"))
        (r,) = node.set_parameters([Parameter('model_file', value=str(path.with_name(
            'bad.yaml')))])
        assert not r.successful and 'model.R must be positive definite' in r.reason
        assert calls == {'read_parameters': 2, 'model_from_parameters': 2}
        assert node._params.snapshot().model is model

        handed = []

        def submit(m, settings):
            handed.append(m)
            fut: Future = Future()
            fut.set_result({'status': 'error', 'reason': 'not solved here', 'K': None})
            return fut

        monkeypatch.setattr(node._pool, 'submit', submit)
        ok, message = node.synthesize()
        assert (ok, message) == (False, 'error: not solved here')
        assert handed == [model] and handed[0] is model
        assert calls == {'read_parameters': 2, 'model_from_parameters': 2}
    finally:
        node.close()
        node.destroy_node()


def _children(pid):
    """The PIDs of a process's children, from /proc."""
    out = []
    for task in Path(f'/proc/{pid}/task').iterdir():
        out += [int(c) for c in (task / 'children').read_text().split()]
    return out


def _cmdline(pid):
    return Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')


def test_the_first_worker_is_forked_and_one_that_died_is_replaced(ros, f16_yaml, tmp_path):
    # The node forks its first worker before rclpy's context starts its DDS threads: the
    # worker runs the node's own command line, with the numerics loaded. A worker that
    # dies is replaced by a spawned one (the node runs DDS threads by then), and the
    # call after the death is answered.
    client = rclpy.create_node('worker_client')
    with running('synthesis_node', '--ros-args', '--params-file', str(f16_yaml),
                 log_dir=tmp_path) as proc:
        res = trigger(client, '/pc_synthesis/synthesize')
        assert res.success, res.message
        (worker,) = _children(proc.pid)
        assert _cmdline(worker) == _cmdline(proc.pid)
        os.kill(worker, signal.SIGKILL)
        assert wait_until(lambda: worker not in _children(proc.pid), 20)
        res = trigger(client, '/pc_synthesis/synthesize')
        assert not res.success and 'the solver process died' in res.message, res.message
        res = trigger(client, '/pc_synthesis/synthesize')
        assert res.success and 'optimal' in res.message, res.message
        spawned = [c for c in _children(proc.pid) if b'--multiprocessing-fork' in _cmdline(c)]
        assert len(spawned) == 1
    client.destroy_node()
