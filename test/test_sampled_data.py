"""Sampled-data control: the zero-order-hold simulator against closed forms, and the
simulator node running discrete gains (and continuous gains sampled) at their period."""

import json
import math
import re
import threading
import time

import numpy as np
import pytest
from models import flat_model
from scipy.integrate import solve_ivp

from pc_robust_ros.core.discretize import closed_loop, discretize_zoh, sampled_loop_exponents
from pc_robust_ros.core.errors import ArgumentError
from pc_robust_ros.core.sampling import hold_steps
from pc_robust_ros.core.simulate import BatchSimulator, simulate

# x' = a x + b u, u = K x(jT) held: x(jT + τ) = (e^(aτ) + b K (e^(aτ) - 1) / a) x(jT).
A_, B_, K_ = 0.5, 1.0, -2.0


def scalar(a=A_, b=B_):
    return flat_model([[repr(a)]], [[b]], [[1.0]], [[1.0]])


def held_step(tau, a=A_, b=B_, k=K_):
    """The closed-form transition of the scalar loop over tau after a sample."""
    growth = tau if a == 0 else math.expm1(a * tau) / a
    return math.exp(a * tau) + b * k * growth


@pytest.mark.parametrize('a', [A_, 0.0, -3.0])
def test_scalar_loop_matches_the_closed_form_at_and_between_samples(a):
    dt, T, steps, x0 = 0.01, 0.25, 400, 1.5  # 25 steps per sample, 16 samples
    N = hold_steps(T, dt)
    assert N == 25
    res = simulate(scalar(a), [[K_]], [[0.0]], [x0], dt, steps, sample_time=T)
    x = res.x[:, 0, 0]
    u = res.u[:, 0, 0]
    # At the samples: x_{j+1} = (e^(aT) + bK (e^(aT) - 1)/a) x_j.
    exact_samples = x0 * held_step(T, a) ** np.arange(steps // N + 1)
    np.testing.assert_allclose(x[::N], exact_samples, rtol=1e-12, atol=0)
    # Between them, from the last sample: x(jT + i dt) = (e^(a i dt) + ...) x_j.
    k = np.arange(steps + 1)
    j, i = k // N, k % N
    between = exact_samples[j] * np.array([held_step(ii * dt, a) for ii in i])
    err = np.abs(x - between) / np.abs(between)
    assert err.max() < 1e-12, err.max()
    # The input is the one held from the last sample, recorded as such.
    np.testing.assert_array_equal(u, K_ * x[j * N])
    assert res.sample_time == T and res.dt == dt
    # The stability verdict: the exponent of the sampled loop, ln|ρ| / T.
    assert res.max_real_eig[0] == pytest.approx(math.log(abs(held_step(T, a))) / T, rel=1e-12)


def test_a_sample_time_the_continuous_loop_survives_but_the_sampled_one_does_not():
    # a + bK = -1.5: stable continuously; sampled, ρ = 4 - 3 e^(T/2) < -1 for T > 1.02 s.
    model = scalar()
    assert closed_loop(model, [[K_]], [[0.0]])[0, 0, 0] == -1.5
    T = 1.25
    rho = held_step(T)
    assert rho < -1
    np.testing.assert_allclose(sampled_loop_exponents(model, [[K_]], [[0.0]], T),
                               [math.log(-rho) / T], rtol=1e-12)
    # Divergence is detected and frozen as in continuous runs: |x| past 1e6 |x0|.
    dt, steps = 0.05, 1000  # 50 s, 40 samples: |ρ|^40 = 1.6^40 >> 1e6
    res = simulate(model, [[K_]], [[0.0], [0.0]], [[1.0], [-2.0]], dt, steps, sample_time=T)
    assert not res.stable.any() and res.diverged.all()
    assert np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.u))
    k = res.diverged_step[0]
    assert 0 < k < steps and np.abs(res.x[k, 0, 0]) > 1e6 >= np.abs(res.x[k - 1, 0, 0])
    assert np.all(res.x[k:, 0] == res.x[k, 0])
    assert np.isinf(res.cost(model.Q, model.R)).all()
    # The same gain sampled at 0.25 s is stable, and continuously too.
    fast = simulate(model, [[K_]], [[0.0]], [1.0], dt, steps, sample_time=0.25)
    assert fast.stable.all() and not fast.diverged.any()


def test_a_multivariable_plant_matches_an_ode_solver_with_the_input_held(f16):
    # The F-16 under an arbitrary gain, each hold interval integrated by DOP853.
    K = np.array([[-0.03, 0.3, 0.3, 1.0, -0.006], [-4.8, 5.7, 440.0, 350.0, -1.0]]) * 0.01
    deltas = np.array([[-1.0], [0.3]])
    x0 = np.array([1.0, 0.1, -0.05, 0.02, 0.5])
    dt, T, steps = 0.02, 0.1, 100
    res = simulate(f16, K, deltas, x0, dt, steps, sample_time=T)
    A, B = f16.matrices(deltas)
    N = hold_steps(T, dt)
    for s in range(len(deltas)):
        x = x0.copy()
        ref = [x]
        for _j in range(steps // N):
            u = K @ x
            ivp = solve_ivp(lambda _t, z, u=u, s=s: A[s] @ z + B[s] @ u, (0.0, T), x,
                            method='DOP853', t_eval=np.arange(1, N + 1) * dt, rtol=1e-12,
                            atol=1e-14)
            assert ivp.success
            ref.extend(ivp.y.T)
            x = ivp.y[:, -1]
        ref = np.array(ref)
        assert np.abs(res.x[:, s] - ref).max() <= 1e-11 * np.abs(ref).max()
    # One step per sample (T = dt): the discrete closed loop Φ + Γ K.
    one = simulate(f16, K, deltas, x0, T, steps // N, sample_time=T)
    Phi, Gamma = discretize_zoh(f16, deltas, T)
    M = Phi + Gamma @ K
    np.testing.assert_allclose(one.x[1], M @ x0, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(one.x[-1], res.x[-1], rtol=1e-11, atol=1e-14)


def test_a_sample_time_that_is_not_a_multiple_of_dt_is_an_error_naming_both(f16):
    with pytest.raises(ArgumentError) as exc:
        hold_steps(0.25, 0.1)
    assert str(exc.value) == 'controller sample time 0.25 s is not a multiple of dt 0.1 s'
    msg = 'controller sample time 0.005 s is not a multiple of dt 0.01 s'
    with pytest.raises(ArgumentError, match=re.escape(msg)):
        BatchSimulator(f16, np.zeros((2, 5)), [[0.0]], np.ones(5), 0.01, sample_time=0.005)
    with pytest.raises(ArgumentError, match=re.escape(msg)):
        simulate(f16, np.zeros((2, 5)), [[0.0]], np.ones(5), 0.01, 10, sample_time=0.005)
    for bad in (-0.1, float('nan'), 'slow'):
        with pytest.raises(ArgumentError, match='controller sample time must be'):
            hold_steps(bad, 0.01)
    # Decimal rounding is not an error: 0.3 / 0.1 = 2.9999999999999996.
    assert hold_steps(0.3, 0.1) == 3 and hold_steps(0.4, 0.01) == 40
    assert hold_steps(0.0, 0.1) == 0


def test_sample_time_zero_is_the_continuous_simulator(f16):
    K = np.array([[-0.03, 0.3, 0.3, 1.0, -0.006], [-4.8, 5.7, 440.0, 350.0, -1.0]])
    deltas = np.array([[-1.0], [0.0], [1.0]])
    x0 = np.array([1.0, 0.1, -0.05, 0.02, 0.5])
    a = simulate(f16, K, deltas, x0, 0.01, 200)
    b = simulate(f16, K, deltas, x0, 0.01, 200, sample_time=0.0)
    for field in ('t', 'x', 'u', 'diverged', 'diverged_step', 'max_real_eig'):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert b.sample_time == 0.0
    sim = BatchSimulator(f16, K, deltas, x0, 0.01, sample_time=0)
    assert sim.hold == 0 and sim.Gamma is None and sim.sample_time == 0.0
    np.testing.assert_array_equal(sim.max_real_eig,
                                  np.linalg.eigvals(closed_loop(f16, K, deltas)).real.max(1))


def test_the_stepper_holds_the_input_between_samples(f16):
    K = np.array([[-0.03, 0.3, 0.3, 1.0, -0.006], [-4.8, 5.7, 440.0, 350.0, -1.0]])
    sim = BatchSimulator(f16, K, [[0.0], [0.5]], np.ones(5), 0.01, sample_time=0.04)
    assert sim.hold == 4
    u0 = sim.u
    np.testing.assert_array_equal(u0, sim.x @ K.T)
    seen = []
    for k in range(1, 9):
        x, u = sim.step()
        seen.append(u)
        if k % 4:
            np.testing.assert_array_equal(u, seen[0] if k > 4 else u0)
        else:
            np.testing.assert_array_equal(u, x @ K.T)
            seen = [u]
    assert sim.t == pytest.approx(0.08)


def test_a_discrete_time_model_is_stepped_at_its_own_period():
    from pc_robust_ros.params import model_from_parameters

    # x_{k+1} = 0.9 x_k + u_k with u_k = -0.5 x_k: x_k = 0.4^k x_0, period 0.5 s.
    model = model_from_parameters({
        'model.states': ['x'], 'model.inputs': ['u'], 'model.uncertainty.names': ['d'],
        'model.uncertainty.densities': ['uniform(-1, 1)'], 'model.A': ['0.9'],
        'model.B': [1.0], 'model.Q': [1.0], 'model.R': [1.0], 'model.sample_time': 0.5})
    assert model.discrete and not model.hold
    for asked in (0.0, 0.5):
        res = simulate(model, [[-0.5]], [[0.0]], [2.0], 0.5, 10, sample_time=asked)
        np.testing.assert_allclose(res.x[:, 0, 0], 2.0 * 0.4 ** np.arange(11), rtol=1e-14)
        np.testing.assert_allclose(res.u[:, 0, 0], -0.5 * res.x[:, 0, 0], rtol=1e-14)
        assert res.sample_time == 0.5
        assert res.max_real_eig[0] == pytest.approx(math.log(0.4) / 0.5, rel=1e-14)
    with pytest.raises(ArgumentError) as exc:
        simulate(model, [[-0.5]], [[0.0]], [2.0], 0.1, 10)
    assert str(exc.value) == ('the model is discrete-time with sample time 0.5 s: dt must be '
                              '0.5 s, got 0.1 s')
    with pytest.raises(ArgumentError, match='the controller sample time must be 0.5 s, got 1 s'):
        simulate(model, [[-0.5]], [[0.0]], [2.0], 0.5, 10, sample_time=1.0)
    # A model that holds a continuous one is simulated as that continuous plant.
    held = scalar().held(0.25)
    a = simulate(held, [[K_]], [[0.0]], [1.0], 0.01, 100, sample_time=0.25)
    b = simulate(scalar(), [[K_]], [[0.0]], [1.0], 0.01, 100, sample_time=0.25)
    np.testing.assert_array_equal(a.x, b.x)


def test_plants_are_discretised_in_chunks_to_bound_memory(f16, monkeypatch):
    import pc_robust_ros.analysis.metrics as metrics
    import pc_robust_ros.core.zoh as zoh_module

    deltas = np.linspace(-1, 1, 7)[:, None]
    x0 = np.ones((7, f16.n))
    K = np.array([[-0.03, 0.3, 0.3, 1.0, -0.006], [-4.8, 5.7, 440.0, 350.0, -1.0]])
    whole = discretize_zoh(f16, deltas, 0.1)
    cost = metrics.sampled_lyapunov_costs(f16, K, deltas, x0, 0.1)
    monkeypatch.setattr(zoh_module, 'ZOH_CHUNK', 3)  # the hold discretize_zoh uses
    monkeypatch.setattr(metrics, '_CHUNK', 2)
    for a, b in zip(whole, discretize_zoh(f16, deltas, 0.1), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(cost, metrics.sampled_lyapunov_costs(f16, K, deltas, x0, 0.1))


# -- the simulator node ---------------------------------------------------------------

def _sim_overrides(f16_yaml, log_dir, **settings):
    from rclpy.parameter import Parameter

    from pc_robust_ros.params import read_parameters

    params = read_parameters([f16_yaml], 'f16_sim')
    params.update({'log_dir': str(log_dir), 'samples': 20, 'dt': 0.01, 'duration': 0.4,
                   'gain_topics': ['/pc_synthesis/gain'], 'real_time_factor': 0.0,
                   **settings})
    return [Parameter(k, value=v) for k, v in params.items()]


class _Harness:
    """The simulator node in process, a publisher node beside it, one executor."""

    made = 0

    def __init__(self, overrides):
        import rclpy
        from rcl_interfaces.msg import Log
        from rclpy.executors import MultiThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64MultiArray, String

        from pc_robust_ros.nodes.messages import LATCHED
        from pc_robust_ros.nodes.simulator import SimulatorNode

        # A name of its own: rcl shares /rosout among the nodes of one name in a process
        # and unregisters it when any of them goes; once, a harness node was made while
        # another f16_sim lived ('Publisher already registered'), and its lines were lost.
        _Harness.made += 1
        name = f'f16_sim_harness{_Harness.made}'
        self.node = SimulatorNode(parameter_overrides=overrides,
                                  cli_args=['--ros-args', '-r', f'__node:={name}'])
        self.client = rclpy.create_node('sampled_data_client')
        # What the node logs, as every ROS tool sees it: on /rosout.
        self.lines = []
        self.client.create_subscription(
            Log, '/rosout',
            lambda m: self.lines.append((m.level, m.msg)) if m.name == name else None,
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.gain = self.client.create_publisher(Float64MultiArray, '/pc_synthesis/gain',
                                                 LATCHED)
        self.report = self.client.create_publisher(String, '/pc_synthesis/report', LATCHED)
        self.ex = MultiThreadedExecutor(num_threads=3)
        self.ex.add_node(self.node)
        self.ex.add_node(self.client)
        self.spinner = threading.Thread(target=self.ex.spin, daemon=True)
        self.spinner.start()
        # /rosout is volatile: a line logged before the subscription has matched is lost
        # (under load, the warning this test waits for was). Log probes until one arrives.
        end = time.monotonic() + 60
        while time.monotonic() < end and not self.logged(Log.INFO, 'harness: rosout probe',
                                                         timeout=0.5):
            self.node.get_logger().info('harness: rosout probe')

    def logged(self, level, text, timeout=10.0):
        """Wait until the node has logged text at level (Log.WARN, Log.ERROR)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if any(lv == level and text in m for lv, m in list(self.lines)):
                return True
            time.sleep(0.05)
        return False

    def publish(self, K, report=None):
        from std_msgs.msg import String

        from pc_robust_ros.nodes.messages import matrix_to_msg

        if report is not None:
            self.report.publish(String(data=json.dumps({'K': np.asarray(K).tolist(),
                                                        **report})))
            time.sleep(0.2)  # the report first, as the synthesis node latches it
        self.gain.publish(matrix_to_msg(np.asarray(K)))

    def close(self):
        self.ex.shutdown()
        self.node.close()
        self.node.destroy_node()
        self.client.destroy_node()


def _wait_runs(log_dir, count, timeout=20.0):
    """Return the finished runs, oldest first (by their start stamp), once there are count."""
    def done():
        runs = [p.parent for p in log_dir.glob('*/metadata.yaml')]
        return sorted(runs, key=lambda r: _read(r)[0]['start_stamp_ns'])

    end = time.monotonic() + timeout
    while time.monotonic() < end and len(done()) < count:
        time.sleep(0.05)
    return done()


def _read(run_dir):
    from pc_robust_ros.runs import RunReader

    with RunReader(run_dir) as r:
        (node,) = [t[:-len('/run_info')] for t in r.topics if t.endswith('/run_info')]
        info = json.loads(r.series(f'{node}/run_info').values[-1])
        states = r.series(f'{node}/states').values
        inputs = r.series(f'{node}/inputs').values
        deltas = r.series(f'{node}/samples').values[0]
        x0 = r.series(f'{node}/initial_state').values[0]
        run_record = {k: json.loads(v) for k, v in r.metadata['run'].items()}
    return info, states, inputs, deltas, x0, run_record


K_F16 = np.array([[-0.03, 0.3, 0.3, 1.0, -0.006], [-4.8, 5.7, 440.0, 350.0, -1.0]])


@pytest.mark.ros
def test_node_runs_a_discrete_gain_at_its_design_sample_time(ros, f16_yaml, f16, tmp_path):
    log_dir = tmp_path / 'runs'
    h = _Harness(_sim_overrides(f16_yaml, log_dir))
    try:
        # A discrete design (its report says T = 0.1 s): held over 10 steps of 0.01 s.
        h.publish(K_F16, {'method': 'pc', 'order': 5, 'sample_time': 0.1})
        (run,) = _wait_runs(log_dir, 1)
        info, X, U, deltas, x0, record = _read(run)
        assert info['controller_sample_time'] == 0.1 and info['design_sample_time'] == 0.1
        assert record['controller_sample_time'] == 0.1  # the metadata record too
        assert X.shape == (40, 20, 5)
        # The exact ZOH loop at the samples, and the input held between them.
        Phi, Gamma = discretize_zoh(f16, deltas, 0.1)
        M = Phi + Gamma @ K_F16
        x = x0
        for j in range(1, 5):
            x = np.einsum('sij,sj->si', M, x)
            np.testing.assert_allclose(X[10 * j - 1], x, rtol=1e-10, atol=1e-12)
        for k in range(40):  # row k is step k + 1; its input was sampled at step 10 j
            j = (k + 1) // 10 * 10
            held = (x0 if j == 0 else X[j - 1]) @ K_F16.T
            np.testing.assert_allclose(U[k], held, rtol=1e-12, atol=1e-12)

        # A continuous design, controller_sample_time unset: u = K x at every step.
        h.publish(K_F16 * 0.5, {'method': 'pc', 'order': 5})
        runs = _wait_runs(log_dir, 2)
        info, X, U, *_ = _read(runs[-1])
        assert info['controller_sample_time'] == 0.0 and info['design_sample_time'] == 0.0
        np.testing.assert_allclose(U, X @ (0.5 * K_F16).T, rtol=1e-12, atol=1e-12)
    finally:
        h.close()


@pytest.mark.ros
def test_node_samples_continuous_gains_at_controller_sample_time(ros, f16_yaml, tmp_path):
    from rcl_interfaces.msg import Log
    from rclpy.parameter import Parameter

    log_dir = tmp_path / 'runs'
    h = _Harness(_sim_overrides(f16_yaml, log_dir, controller_sample_time=0.05))
    try:
        # A gain with no report (ros2 topic pub): continuous, so sampled at 0.05 s.
        h.publish(K_F16)
        (run,) = _wait_runs(log_dir, 1)
        info, X, U, _, x0, _ = _read(run)
        assert info['controller_sample_time'] == 0.05 and info['design_sample_time'] == 0.0
        full = np.concatenate([x0[None], X])  # row k: step k
        held = full[np.arange(1, 41) // 5 * 5] @ K_F16.T  # from the last sample, 5 j <= k
        np.testing.assert_allclose(U, held, rtol=1e-12, atol=1e-12)
        assert not np.allclose(U, X @ K_F16.T)

        # A discrete gain keeps its own period, with a warning naming both.
        h.publish(0.5 * K_F16, {'method': 'pc', 'order': 5, 'sample_time': 0.1})
        runs = _wait_runs(log_dir, 2)
        info, *_ = _read(runs[-1])
        assert info['controller_sample_time'] == 0.1
        assert h.logged(Log.WARN, 'runs at its design sample time 0.1 s, not at '
                        'controller_sample_time 0.05 s'), h.lines

        # A discrete gain whose period dt does not divide: an error, no run, no crash.
        h.publish(0.25 * K_F16, {'method': 'pc', 'order': 5, 'sample_time': 0.015})
        text = 'controller sample time 0.015 s is not a multiple of dt 0.01 s'
        assert h.logged(Log.ERROR, text), h.lines
        time.sleep(0.3)
        assert len(_wait_runs(log_dir, 3, timeout=0.5)) == 2
        # A report that does not read (a sample time in words): an error naming the key.
        h.publish(0.3 * K_F16, {'method': 'pc', 'order': 5, 'sample_time': 'slow'})
        assert h.logged(Log.ERROR, 'run of pc_synthesis (/pc_synthesis/gain) skipped: its '
                        'report does not read as a synthesis report: sample_time must be a '
                        "number or null, got 'slow'"), h.lines
        assert len(_wait_runs(log_dir, 3, timeout=0.5)) == 2

        # A set that would break the rule is refused, naming both; a good one is taken.
        (r,) = h.node.set_parameters([Parameter('controller_sample_time', value=0.015)])
        assert not r.successful and r.reason == text
        (r,) = h.node.set_parameters([Parameter('dt', value=0.02)])
        assert not r.successful
        assert r.reason == 'controller sample time 0.05 s is not a multiple of dt 0.02 s'
        r = h.node.set_parameters_atomically([Parameter('dt', value=0.025),
                                                 Parameter('duration', value=0.2)])
        assert r.successful
        h.publish(0.125 * K_F16, {'method': 'pc', 'order': 5, 'sample_time': 0.0})
        runs = _wait_runs(log_dir, 3)
        info, X, *_ = _read(runs[-1])
        assert (info['dt'], info['controller_sample_time'], X.shape[0]) == (0.025, 0.05, 8)
    finally:
        h.close()


@pytest.mark.ros
def test_node_refuses_a_bad_controller_sample_time_at_start_up(ros, f16_yaml, tmp_path):
    from pc_robust_ros.nodes.simulator import SimulatorNode
    from pc_robust_ros.params import ConfigError

    overrides = _sim_overrides(f16_yaml, tmp_path, controller_sample_time=0.025, dt=0.01)
    with pytest.raises(ConfigError, match=re.escape(
            'controller sample time 0.025 s is not a multiple of dt 0.01 s')):
        SimulatorNode(parameter_overrides=overrides)
    # A discrete-time model is stepped at its own period: dt must be it.
    overrides = _sim_overrides(f16_yaml, tmp_path, **{'model.sample_time': 0.5})
    with pytest.raises(ConfigError, match=re.escape(
            'the model is discrete-time with sample time 0.5 s: dt must be 0.5 s, got 0.01 s')):
        SimulatorNode(parameter_overrides=overrides)


@pytest.mark.ros
def test_the_executable_refuses_a_bad_controller_sample_time(f16_yaml, tmp_path):
    from rosutil import running

    args = ['--ros-args', '--params-file', str(f16_yaml), '-p', 'f16_sim:dt:=0.1',
            '-p', 'f16_sim:controller_sample_time:=0.25', '-p', f'f16_sim:log_dir:={tmp_path}']
    with running('f16_sim_node', *args, log_dir=tmp_path) as proc:
        assert proc.wait(timeout=30) == 2
    out = (tmp_path / 'f16_sim_node.log').read_text().strip().splitlines()
    assert out == ['f16_sim_node: error: controller sample time 0.25 s is not a multiple of '
                   'dt 0.1 s']
