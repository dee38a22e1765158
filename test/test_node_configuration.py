"""Configuration as ROS users meet it: namespaces, their own model, dumps, model_file, launch.

Cross-process: the nodes run as executables and are talked to with rclpy clients.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rosutil import (
    BIN,
    dump_parameters,
    get_parameters,
    list_parameters,
    load_parameters,
    running,
    set_parameters,
    spin_until,
    stop,
    trigger,
    wait_until,
)
from std_msgs.msg import Float64MultiArray, String

from pc_robust_ros.nodes.messages import LATCHED, VOLATILE, matrix_to_msg, msg_to_matrix
from pc_robust_ros.params import MODEL_KEYS, SYNTHESIS_SETTINGS

pytestmark = pytest.mark.ros

TWO_STATE = """\
/**:
  ros__parameters:
    model:
      description: 'a mass on a spring, damped, stiffness uncertain'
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


@pytest.fixture
def two_state(tmp_path):
    path = tmp_path / 'spring.yaml'
    path.write_text(TWO_STATE)
    return path


def ours(names, table):
    """The parameters a node declares itself (not rclpy's own)."""
    return [n for n in names if n in MODEL_KEYS or n in {s.name for s in table}]


def test_a_namespaced_renamed_node_keeps_its_section(ros, f16_yaml, nodes_yaml, tmp_path):
    client = rclpy.create_node('namespace_client')
    with running('synthesis_node', '--ros-args', '--params-file', str(f16_yaml),
                 '--params-file', str(nodes_yaml), '-r', '__ns:=/robot1',
                 '-r', '__node:=mc_synthesis', log_dir=tmp_path):
        assert get_parameters(client, '/robot1/mc_synthesis', ['method', 'samples', 'seed'],
                              timeout=30) == ['mc', 200, 0]
        res = trigger(client, '/robot1/mc_synthesis/synthesize')
        assert res.success and 'tr Y = 727.26' in res.message
    log = (tmp_path / 'synthesis_node.log').read_text()
    assert '[robot1.mc_synthesis]: ready:' in log and 'method mc' in log
    client.destroy_node()


def test_a_namespaced_simulator_follows_its_namespace(ros, f16_yaml, nodes_yaml, tmp_path):
    client = rclpy.create_node('sim_namespace_client')
    log_dir = tmp_path / 'runs'
    with running('f16_sim_node', '--ros-args', '--params-file', str(f16_yaml),
                 '--params-file', str(nodes_yaml), '-r', '__ns:=/robot1',
                 '-p', f'log_dir:={log_dir}', '-p', 'real_time_factor:=0.0',
                 log_dir=tmp_path):
        assert get_parameters(client, '/robot1/f16_sim', ['dt', 'duration', 'samples'],
                              timeout=30) == [0.05, 30.0, 1000]
        pub = client.create_publisher(Float64MultiArray, '/robot1/pc_synthesis/gain', LATCHED)
        K = np.array([[-0.03, 0.3, 0.3, 1.0, -0.006], [-4.8, 5.7, 440.0, 350.0, -1.0]])
        pub.publish(matrix_to_msg(K))
        assert wait_until(lambda: list(log_dir.glob('*/metadata.yaml')), 60)
    log = (tmp_path / 'f16_sim_node.log').read_text()
    assert 'following /robot1/pc_synthesis/gain, /robot1/mc_synthesis/gain' in log
    assert 'dt 0.05 s, 600 steps per run' in log
    client.destroy_node()


def test_the_cli_reads_a_model_only_file_and_a_dump(two_state, tmp_path):
    exe = str(BIN / 'pc-robust')
    r = subprocess.run([exe, 'synthesize', '--params', str(two_state), '--json'],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc['method'] == 'pc' and doc['order'] == 5 and np.shape(doc['K']) == (1, 2)
    r = subprocess.run([exe, 'synthesize', '--params', str(two_state), '--method', 'mc',
                        '--samples', '30', '--json'], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and json.loads(r.stdout)['samples'] == 30
    r = subprocess.run([exe, 'synthesize', '--params', str(two_state), '--node', 'mc_synthesis'],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "no section for node 'mc_synthesis'" in r.stderr and 'nodes.yaml' in r.stderr


def test_dump_load_round_trip_and_the_cli_reads_the_dump(ros, f16_yaml, nodes_yaml, tmp_path):
    client = rclpy.create_node('dump_client')
    with running('synthesis_node', '--ros-args', '--params-file', str(f16_yaml),
                 '--params-file', str(nodes_yaml), '-r', '__node:=mc_synthesis',
                 log_dir=tmp_path):
        names = list_parameters(client, '/mc_synthesis')
        assert 'use_sim_time' in names and 'start_type_description_service' in names
        for short in (False, True):
            dump = tmp_path / f'dump_{short}.yaml'
            before = dump_parameters(client, '/mc_synthesis', dump, short_floats=short)
            if short:
                assert 'scenario_beta: 1e-06' in dump.read_text()
            results = load_parameters(client, '/mc_synthesis', dump)
            mine = ours(names, SYNTHESIS_SETTINGS)
            assert all(results[n][0] for n in mine), {n: results[n] for n in mine
                                                       if not results[n][0]}
            after = dict(zip(names, get_parameters(client, '/mc_synthesis', names), strict=True))
            for n in mine:
                assert after[n] == before[n] and type(after[n]) is type(before[n]), n
    # The command line reads the dump: its /mc_synthesis section, rclpy's own keys left out.
    r = subprocess.run([str(BIN / 'pc-robust'), 'synthesize', '--params', str(dump), '--json'],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)['method'] == 'mc'
    client.destroy_node()


def test_model_file_swaps_the_model_in_one_step(ros, f16_yaml, two_state, tmp_path):
    client = rclpy.create_node('model_file_client')
    with running('synthesis_node', '--ros-args', '--params-file', str(f16_yaml),
                 log_dir=tmp_path):
        assert trigger(client, '/pc_synthesis/synthesize').success
        gain = []
        client.create_subscription(Float64MultiArray, '/pc_synthesis/gain', gain.append, LATCHED)
        assert spin_until(client, lambda: gain, 10)
        # A bad file is refused, naming the file and the field; nothing changes.
        bad = tmp_path / 'bad.yaml'
        bad.write_text(TWO_STATE.replace("'-2*(1 + 0.3*k)'", "'-2*(1 + 0.3*z)'"))
        (r,) = set_parameters(client, '/pc_synthesis', {'model_file': str(bad)})
        assert not r.successful
        assert r.reason.startswith(f'model_file {bad}: model.A[1,0]') and "'z'" in r.reason
        (r,) = set_parameters(client, '/pc_synthesis', {'model_file': str(tmp_path / 'none')})
        assert not r.successful and 'cannot read parameter file' in r.reason
        assert get_parameters(client, '/pc_synthesis', ['model.states', 'model_file']) == [
            ['V', 'alpha', 'q', 'theta', 'T'], '']
        # A good one: the whole model, of another size, in one set.
        (r,) = set_parameters(client, '/pc_synthesis', {'model_file': str(two_state)})
        assert r.successful, r.reason
        assert get_parameters(client, '/pc_synthesis', ['model.states', 'model.inputs',
                                                        'model.A', 'model.description']) == [
            ['x', 'v'], ['f'], ['0', '1', '-2*(1 + 0.3*k)', '-0.4'],
            'a mass on a spring, damped, stiffness uncertain']
        res = trigger(client, '/pc_synthesis/synthesize')
        assert res.success, res.message
        assert spin_until(client, lambda: len(gain) >= 2, 10)
        assert msg_to_matrix(gain[-1]).shape == (1, 2)
        report = []
        client.create_subscription(String, '/pc_synthesis/report', report.append, LATCHED)
        assert spin_until(client, lambda: report, 10)
        rep = json.loads(report[-1].data)
        assert rep['parameters']['model_file'] == str(two_state)
        assert rep['gain_model']['model_hash'] == rep['model_hash']
        # Setting a model key by hand: the model is no longer the file's.
        (r,) = set_parameters(client, '/pc_synthesis', {'model.R': [2.0]})
        assert r.successful
        assert get_parameters(client, '/pc_synthesis', ['model_file']) == ['']
    client.destroy_node()


def test_a_refused_solve_reports_the_model_of_the_latched_gain(ros, f16_yaml, tmp_path):
    client = rclpy.create_node('gain_model_client')
    with running('synthesis_node', '--ros-args', '--params-file', str(f16_yaml),
                 log_dir=tmp_path):
        assert trigger(client, '/pc_synthesis/synthesize').success
        report = []
        client.create_subscription(String, '/pc_synthesis/report', report.append, LATCHED)
        assert spin_until(client, lambda: report, 10)
        first = json.loads(report[-1].data)
        # Another model (its first state cannot decay at rate 3), a decay rate: refused.
        other = {'model.description': 'another model', 'model.states': ['x', 'v'],
                 'model.inputs': ['f'], 'model.A': ['-1 + 0.1*d', '0', '0', '1'],
                 'model.B': [0.0, 1.0], 'model.Q': [1.0, 0.0, 0.0, 1.0], 'model.R': [1.0]}
        assert set_parameters(client, '/pc_synthesis', other, atomic=True)[0].successful
        # Together: theorem 2 alone (decay_rate 0) is refused when it is set.
        assert set_parameters(client, '/pc_synthesis', {'theorem': 2, 'decay_rate': 3.0},
                              atomic=True)[0].successful
        res = trigger(client, '/pc_synthesis/synthesize')
        assert not res.success
        assert spin_until(client, lambda: len(report) >= 2, 10)
        rep = json.loads(report[-1].data)
        assert rep['model_hash'] != first['model_hash'] and rep['gain_published'] is False
        assert rep['gain_model'] == first['gain_model']
        assert rep['gain_model']['model_hash'] == first['model_hash']
    client.destroy_node()


def test_the_simulator_takes_gains_from_a_volatile_publisher(ros, f16_yaml, tmp_path):
    from test_f16_sim_node import runs_in, sim_args

    client = rclpy.create_node('volatile_gain_publisher')
    log_dir = tmp_path / 'runs'
    with running('f16_sim_node', *sim_args(f16_yaml, log_dir, duration=0.5),
                 log_dir=tmp_path):
        pub = client.create_publisher(Float64MultiArray, '/pc_synthesis/gain', VOLATILE)
        assert wait_until(lambda: pub.get_subscription_count() >= 1, 30)
        K = np.array([[-0.03, 0.3, 0.3, 1.0, -0.006], [-4.8, 5.7, 440.0, 350.0, -1.0]])
        for _ in range(3):  # as ros2 topic pub repeats it: one run
            pub.publish(matrix_to_msg(K))
            time.sleep(0.5)
        assert wait_until(lambda: len(list(log_dir.glob('*/metadata.yaml'))) >= 1, 30)
        time.sleep(1.0)
        assert len(runs_in(log_dir)) == 1
    log = (tmp_path / 'f16_sim_node.log').read_text()
    assert 'incompatible QoS' not in log, log
    client.destroy_node()


def test_the_simulator_paces_itself_in_real_time_by_default(ros, f16_yaml, tmp_path):
    client = rclpy.create_node('pace_client')
    with running('f16_sim_node', '--ros-args', '--params-file', str(f16_yaml),
                 '-p', f'log_dir:={tmp_path / "runs"}', log_dir=tmp_path):
        assert get_parameters(client, '/f16_sim', ['real_time_factor'], timeout=30) == [1.0]
    assert '(real time x 1)' in (tmp_path / 'f16_sim_node.log').read_text()
    client.destroy_node()


@pytest.mark.parametrize(('args', 'message'), [
    (['-p', "gain_topics:=['pc_synthesis/gain', '((']"],
     "f16_sim_node: error: gain_topics[1] = '((' is not a valid topic name"),
    (['-p', 'samples:=0'], 'f16_sim_node: error: Invalid parameter value (0) for parameter. '
                           'Reason: Parameter samples out of range. Min: 1'),
    (['-p', 'dt:=abc'], "f16_sim_node: error: dt must be a number, got 'abc'"),
    (['-p', 'model_file:=/nonexistent.yaml'],
     'f16_sim_node: error: model_file /nonexistent.yaml: cannot read parameter file'),
])
def test_bad_start_up_parameters_are_one_line_and_exit_2(f16_yaml, args, message):
    r = subprocess.run([str(BIN / 'f16_sim_node'), '--ros-args', '--params-file', str(f16_yaml),
                        *args], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(message), r.stderr


def test_a_model_file_at_start_up(ros, f16_yaml, two_state, tmp_path):
    client = rclpy.create_node('start_model_file_client')
    with running('synthesis_node', '--ros-args', '--params-file', str(f16_yaml),
                 '-p', f'model_file:={two_state}', log_dir=tmp_path):
        assert get_parameters(client, '/pc_synthesis', ['model.states'], timeout=30) == [
            ['x', 'v']]
        res = trigger(client, '/pc_synthesis/synthesize')
        assert res.success, res.message
    client.destroy_node()


# -- the launch files, run against stand-ins for launch (not installed here) --------------

class _Config:
    def __init__(self, name):
        self.name = name


class _Join:
    def __init__(self, parts):
        self.parts = parts


def _launch(name, arguments):
    """Run a launch file against stand-ins; return the node commands launch_ros would run.

    Each Node becomes ``[executable, --ros-args, -r __node:=NAME, (-r __ns:=NS),
    --params-file F ...]``, with a dict of parameters written as a ``/**`` section of a
    file of its own, in the order given, as launch_ros does.
    """
    import importlib.util
    import types

    import yaml

    made = []

    class Rec:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs
            made.append(self)

    fakes = {'launch': {'LaunchDescription': Rec}, 'launch.actions': {
        'DeclareLaunchArgument': Rec, 'ExecuteProcess': Rec, 'TimerAction': Rec,
        'EmitEvent': Rec, 'LogInfo': Rec, 'OpaqueFunction': Rec, 'RegisterEventHandler': Rec},
        'launch.event_handlers': {'OnProcessExit': Rec}, 'launch.events': {'Shutdown': Rec},
        'launch.substitutions': {'LaunchConfiguration': _Config, 'PathJoinSubstitution': _Join},
        'launch_ros': {}, 'launch_ros.actions': {'Node': Rec}}
    saved = {k: sys.modules.get(k) for k in fakes}
    try:
        for mod_name, attrs in fakes.items():
            mod = types.ModuleType(mod_name)
            mod.__dict__.update(attrs)
            sys.modules[mod_name] = mod
        share = Path(sys.prefix) / 'share' / 'pc_robust_ros'
        spec = importlib.util.spec_from_file_location(name, share / 'launch' / f'{name}.py')
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        module.generate_launch_description()
    finally:
        for k, v in saved.items():
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v
    declared = {r.args[0]: r.kwargs for r in made if r.args and 'default_value' in r.kwargs}
    unknown = set(arguments) - set(declared) - {'_tmp'}
    assert not unknown, f'{name} does not declare {unknown}'

    def value(x):
        while isinstance(x, (_Config, _Join)):
            if isinstance(x, _Join):
                return str(Path(*(str(value(p)) for p in x.parts)))
            x = arguments[x.name] if x.name in arguments else declared[x.name]['default_value']
        return x

    _launch.made, _launch.value = made, value
    nodes, commands = [], []
    for r in made:
        if 'executable' in r.kwargs:
            k = r.kwargs
            cmd = [str(BIN / k['executable']), '--ros-args', '-r', f'__node:={k["name"]}']
            ns = value(k.get('namespace', ''))
            if ns:  # launch_ros makes a relative namespace absolute
                cmd += ['-r', f'__ns:={ns if ns.startswith("/") else "/" + ns}']
            for i, p in enumerate(k.get('parameters', [])):
                if isinstance(p, dict):
                    f = Path(arguments['_tmp']) / f'{k["name"]}_{i}.yaml'
                    f.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
                        key: yaml.safe_load(str(value(v))) for key, v in p.items()}}}))
                    p = f
                cmd += ['--params-file', str(value(p))]
            nodes.append(k)
            commands.append((k['name'], cmd))
        elif 'cmd' in r.kwargs:
            commands.append(('cmd', [str(value(c)) for c in r.kwargs['cmd']]))
    return declared, commands


def test_synthesis_launch_gives_each_node_its_method_with_your_own_model(
        ros, two_state, tmp_path):
    declared, commands = _launch('synthesis_launch', {'model_file': str(two_state),
                                                      'namespace': 'robot2',
                                                      '_tmp': str(tmp_path)})
    assert set(declared) == {'params_file', 'model_file', 'settings_file', 'namespace'}
    assert [n for n, _ in commands] == ['pc_synthesis', 'mc_synthesis', 'wc_synthesis']
    assert {Path(c[0]).name for _, c in commands} == {'synthesis_node'}
    client = rclpy.create_node('launch_client')
    procs, logs = [], []
    try:
        for name, cmd in commands:
            logs.append(tmp_path / f'{name}.log')
            with logs[-1].open('w') as out:
                procs.append(subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT))
        for name, method in (('pc_synthesis', 'pc'), ('mc_synthesis', 'mc'),
                             ('wc_synthesis', 'worst_case')):
            assert get_parameters(client, f'/robot2/{name}', ['method', 'model.states'],
                                  timeout=30) == [method, ['x', 'v']]
        # params_file:= is the same argument as model_file:=.
        _, again = _launch('synthesis_launch', {'params_file': str(two_state),
                                                '_tmp': str(tmp_path)})
        assert again[0][1][again[0][1].index('--params-file') + 1] == str(two_state)
    finally:
        for p in procs:
            p.send_signal(signal.SIGINT)
        hung = [h for p, log in zip(procs, logs, strict=True) if (h := stop(p, log))]
        client.destroy_node()
    assert not hung, '\n'.join(hung)


def test_demo_launch_arguments_reach_the_nodes(ros, f16_yaml, tmp_path):
    runs = tmp_path / 'my_runs'
    declared, commands = _launch('f16_demo_launch', {'runs': str(runs),
                                                     'real_time_factor': '2.5',
                                                     '_tmp': str(tmp_path)})
    assert set(declared) == {'params_file', 'model_file', 'settings_file', 'runs',
                             'real_time_factor', 'timeout'}
    from setup_names import executables

    from pc_robust_ros.cli.main import build_parser

    assert {n for n, _ in commands} == {'pc_synthesis', 'mc_synthesis', 'wc_synthesis',
                                        'pcd_synthesis', 'f16_sim', 'f16_sim_zoh', 'cmd'}
    assert {Path(c[0]).name for n, c in commands if n != 'cmd'} <= set(executables())
    (compare,) = [c for n, c in commands if n == 'cmd']
    # The report goes under runs:=, not ./runs/compare.
    assert compare == ['pc-robust', 'compare', '--latest', '5', str(runs), '--out',
                       str(runs / 'compare')]
    args = build_parser().parse_args(compare[1:])  # the command it runs takes those options
    assert args.latest == 5 and args.runs == [runs] and args.out == runs / 'compare'
    client = rclpy.create_node('demo_launch_client')
    (sim_cmd,) = [c for n, c in commands if n == 'f16_sim']
    (pc_cmd,) = [c for n, c in commands if n == 'pc_synthesis']
    with running(Path(sim_cmd[0]).name, *sim_cmd[1:], log_dir=tmp_path), \
            running(Path(pc_cmd[0]).name, *pc_cmd[1:], log_dir=tmp_path):
        assert get_parameters(client, '/f16_sim', ['log_dir', 'real_time_factor', 'dt',
                                                   'max_runs'],
                              timeout=30) == [str(runs), 2.5, 0.05, 3]
        assert get_parameters(client, '/pc_synthesis', ['synthesize_on_start', 'method'],
                              timeout=30) == [True, 'pc']
    client.destroy_node()


def test_demo_launch_compares_when_both_simulators_have_exited(tmp_path):
    runs = tmp_path / 'runs'
    _launch('f16_demo_launch', {'runs': str(runs), '_tmp': str(tmp_path)})
    made, value = _launch.made, _launch.value
    handlers = {}
    for r in made:
        if r.kwargs.get('target_action') is not None and 'executable' in \
                r.kwargs['target_action'].kwargs:
            handlers[r.kwargs['target_action'].kwargs['name']] = r.kwargs['on_exit']
    assert set(handlers) == {'f16_sim', 'f16_sim_zoh'}
    (timer,) = [r for r in made if 'period' in r.kwargs]
    assert value(timer.kwargs['period']) == '300.0'
    (on_timeout,) = [a.kwargs['function'] for a in timer.kwargs['actions']]

    class Exit:
        def __init__(self, returncode):
            self.returncode = returncode

    def text(actions):
        return ' '.join(''.join(str(value(m)) for m in (a.kwargs['msg'] if isinstance(
            a.kwargs['msg'], list) else [a.kwargs['msg']])) for a in actions if 'msg' in
            a.kwargs)

    # One simulator done: the launch waits, and a time-out now names the one missing.
    first = handlers['f16_sim'](Exit(0), None)
    assert text(first) == 'f16_sim has logged its runs; waiting for f16_sim_zoh (2 runs)'
    late = on_timeout(None)
    assert text(late) == 'timeout after 300.0 s: f16_sim_zoh (2 runs) not finished; no ' \
                         'comparison'
    assert any(a.kwargs.get('event') is not None for a in late)  # a Shutdown
    # The second: the comparison starts, and a time-out after it does nothing.
    second = handlers['f16_sim_zoh'](Exit(0), None)
    (compare,) = [a for a in second if 'cmd' in a.kwargs]
    assert [str(value(c)) for c in compare.kwargs['cmd']][:4] == ['pc-robust', 'compare',
                                                                  '--latest', '5']
    assert on_timeout(None) == []
    # A simulator that fails ends the launch, with no comparison.
    _launch('f16_demo_launch', {'runs': str(runs), '_tmp': str(tmp_path)})
    made = _launch.made
    (h,) = [r.kwargs['on_exit'] for r in made if r.kwargs.get('target_action') is not None
            and r.kwargs['target_action'].kwargs.get('name') == 'f16_sim_zoh']
    failed = h(Exit(2), None)
    assert not any('cmd' in a.kwargs for a in failed)
    assert 'f16_sim_zoh exited with code 2: no comparison' in text(failed)
