"""Parameter sets as `ros2 param set` makes them, across processes: refusals and conflicts.

A refused set leaves value, type and descriptor exactly as they were; a set that
conflicts with another parameter is refused when it is made, with the reason, unless
both are set together in one atomic call.
"""

from __future__ import annotations

import subprocess

import pytest
import rclpy
from rcl_interfaces.srv import DescribeParameters, GetParameterTypes
from rosutil import BIN, call, get_parameters, running, set_parameters

pytestmark = pytest.mark.ros


def described(node, target, names):
    """Return every field of each descriptor and the type of each value, as `ros2 param
    describe` and `ros2 param get` show them."""
    cli = node.create_client(DescribeParameters, f'{target}/describe_parameters')
    d = call(node, cli, DescribeParameters.Request(names=list(names)), resend=True)
    cli = node.create_client(GetParameterTypes, f'{target}/get_parameter_types')
    t = call(node, cli, GetParameterTypes.Request(names=list(names)), resend=True)
    fields = [{k: str(getattr(x, k)) for k in x.get_fields_and_field_types()}
              for x in d.descriptors]
    return list(zip(fields, t.types, get_parameters(node, target, names), strict=True))


#: Refused sets of the synthesis node: (name, value, words of the reason).
REFUSED = [
    ('order', 5.5, 'order must be an integer, got 5.5'),
    ('order', 'five', "order must be an integer, got 'five'"),
    ('order', 61, 'out of range'),
    ('sample_time', 'abc', "sample_time must be a number, got 'abc'"),
    ('sample_time', -1, 'sample_time must be >= 0'),
    ('method', 5, 'method must be a string, got 5'),
    ('maximize_decay', 'yes please', 'maximize_decay must be true or false'),
    ('model.Q', ['a'], 'model.Q must be a list of numbers'),
    ('model.A', [1.0, 2.0], 'model.A must have 5x5 = 25 entries'),
]


def test_a_refused_set_leaves_value_type_and_descriptor_as_they_were(ros, f16_yaml, tmp_path):
    client = rclpy.create_node('refused_set_client')
    names = sorted({name for name, _, _ in REFUSED})
    with running('synthesis_node', '--ros-args', '--params-file', str(f16_yaml),
                 log_dir=tmp_path):
        before = described(client, '/pc_synthesis', names)
        for name, value, reason in REFUSED:
            (r,) = set_parameters(client, '/pc_synthesis', {name: value})
            assert not r.successful and reason in r.reason, (name, value, r.reason)
            assert described(client, '/pc_synthesis', names) == before, (name, value)
        # Two at once, one refused: neither changes.
        (r,) = set_parameters(client, '/pc_synthesis', {'order': 7, 'sample_time': 'x'},
                              atomic=True)
        assert not r.successful
        assert described(client, '/pc_synthesis', names) == before
        # An accepted set keeps the declared type: 1 for a double, 6.0 for an integer.
        (r,) = set_parameters(client, '/pc_synthesis', {'sample_time': 1})
        (s,) = set_parameters(client, '/pc_synthesis', {'order': 6.0})
        assert r.successful and s.successful, (r.reason, s.reason)
        after = {n: (t, v) for n, (_, t, v) in zip(names, described(client, '/pc_synthesis',
                                                                     names), strict=True)}
        assert after['sample_time'] == (3, 1.0) and after['order'] == (2, 6)  # double, integer
    client.destroy_node()


def test_conflicts_are_refused_when_set_unless_resolved_in_one_atomic_set(ros, f16_yaml,
                                                                          tmp_path):
    client = rclpy.create_node('conflict_client')
    with running('synthesis_node', '--ros-args', '--params-file', str(f16_yaml), '-p',
                 'sample_time:=0.4', '-p', 'method:=pc_lower_bound', log_dir=tmp_path):
        (r,) = set_parameters(client, '/pc_synthesis', {'sample_time': 0.0})
        assert not r.successful and r.reason == (
            'method pc_lower_bound is a discrete-time design: give sample_time > 0 or a '
            'discrete-time model'), r.reason
        (r,) = set_parameters(client, '/pc_synthesis', {'decay_rate': 0.5})
        assert not r.successful and 'pc_lower_bound is the LQR-like design of Theorem 3' \
            in r.reason, r.reason
        (r,) = set_parameters(client, '/pc_synthesis', {'formulation': 'dense'})
        assert not r.successful and "formulation 'dense' is the continuous-time LMI" \
            in r.reason, r.reason
        assert get_parameters(client, '/pc_synthesis',
                              ['sample_time', 'method', 'decay_rate', 'formulation']) == \
            [0.4, 'pc_lower_bound', 0.0, 'auto']
        # Together, in one atomic set, the same values resolve the conflict.
        (r,) = set_parameters(client, '/pc_synthesis', {'method': 'pc', 'sample_time': 0.0,
                                                        'theorem': 2, 'decay_rate': 0.5},
                              atomic=True)
        assert r.successful, r.reason
        (r,) = set_parameters(client, '/pc_synthesis', {'decay_rate': 0.0})
        assert not r.successful and r.reason == \
            'theorem 2 needs decay_rate > 0, or maximize_decay', r.reason
        (r,) = set_parameters(client, '/pc_synthesis', {'maximize_decay': True,
                                                        'decay_rate': 0.0}, atomic=True)
        assert r.successful, r.reason
    client.destroy_node()


def test_simulator_conflicts_and_the_bound_on_steps(ros, f16_yaml, tmp_path):
    client = rclpy.create_node('sim_conflict_client')
    with running('f16_sim_node', '--ros-args', '--params-file', str(f16_yaml), '-p',
                 f'log_dir:={tmp_path}', '-p', 'controller_sample_time:=0.1', log_dir=tmp_path):
        (r,) = set_parameters(client, '/f16_sim', {'dt': 0.03})
        assert not r.successful and 'dt' in r.reason and '0.03' in r.reason, r.reason
        (r,) = set_parameters(client, '/f16_sim', {'dt': 1e-9})
        assert not r.successful and r.reason == (
            'duration / dt = 10 / 1e-09 = 1e+10 steps per run, more than the limit of '
            '1,000,000'), r.reason
        (r,) = set_parameters(client, '/f16_sim', {'dt': 0.02, 'controller_sample_time': 0.2},
                              atomic=True)
        assert r.successful, r.reason
        assert get_parameters(client, '/f16_sim', ['dt', 'controller_sample_time']) == \
            [0.02, 0.2]
    client.destroy_node()


def test_a_conflict_at_start_up_is_one_line_and_exit_2(f16_yaml):
    r = subprocess.run([str(BIN / 'f16_sim_node'), '--ros-args', '--params-file', str(f16_yaml),
                        '-p', 'dt:=1e-9'], capture_output=True, text=True, timeout=60)
    assert (r.returncode, r.stderr) == (2, (
        'f16_sim_node: error: duration / dt = 10 / 1e-09 = 1e+10 steps per run, more than '
        'the limit of 1,000,000\n'))
    r = subprocess.run([str(BIN / 'synthesis_node'), '--ros-args', '--params-file',
                        str(f16_yaml), '-p', 'method:=pc_lower_bound'],
                       capture_output=True, text=True, timeout=60)
    assert (r.returncode, r.stderr) == (2, (
        'synthesis_node: error: method pc_lower_bound is a discrete-time design: give '
        'sample_time > 0 or a discrete-time model\n'))


def hostile_files(tmp_path, f16_yaml):
    """Model files that took a running node down, or that it read for a minute: (file,
    words of the refusal)."""
    text = f16_yaml.read_text()
    deep = 'a:\n' + ''.join(' ' * (i + 1) + f'k{i}:\n' for i in range(1000)) + ' ' * 1001 + '1\n'
    A = "'" + '(' * 200 + 'd' + ')' * 200 + "'"
    files = {
        'random.yaml': (bytes(range(256)) * 64, 'is not UTF-8 text: byte 0x80 on line 2'),
        'latin1.yaml': (('# caf\xe9\n' + text).encode('latin-1'),
                        'is not UTF-8 text: byte 0xe9 on line 1'),
        'deep.yaml': (deep.encode(), 'maps and lists nested deeper than 32 levels'),
        'parens.yaml': (text.replace("'-7.2748*(1 + 0.4*d)'", A).encode(),
                        'nested deeper than 50 levels'),
        'bomb.yaml': (b'/**:\n  ros__parameters:\n    a: &a [x, x]\n    b: &b [*a, *a]\n',
                      'YAML aliases (*a) are not supported'),
        'big.yaml': (b'#' * (3 * 2**20), 'more than the limit of 2,097,152'),
        'twice.yaml': (text.replace('      R: [', '      R: [1.0, 0.0, 0.0, 1.0]\n      R: [')
                       .encode(), "key 'R' is given twice in one map"),
    }
    out = []
    for name, (data, reason) in files.items():
        (tmp_path / name).write_bytes(data)
        out.append((str(tmp_path / name), reason))
    out.append(('/dev/zero', 'not a regular file'))
    out.append((str(tmp_path), 'it is a directory'))
    return out


def test_a_hostile_model_file_is_refused_and_the_node_goes_on(ros, f16_yaml, tmp_path):
    client = rclpy.create_node('hostile_client')
    with running('synthesis_node', '--ros-args', '--params-file', str(f16_yaml),
                 log_dir=tmp_path) as proc:
        before = get_parameters(client, '/pc_synthesis', ['model.A', 'model_file'])
        for path, reason in hostile_files(tmp_path, f16_yaml):
            (r,) = set_parameters(client, '/pc_synthesis', {'model_file': path})
            assert not r.successful and reason in r.reason and path in r.reason, \
                (path, r.reason)
            assert proc.poll() is None, path
            assert get_parameters(client, '/pc_synthesis', ['model.A', 'model_file']) == before
    assert proc.returncode == 0
    client.destroy_node()


def _overrides(args):
    """What rcl gives a node named pc_synthesis for these arguments (rclpy, in-process)."""
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(args=['node', '--ros-args', *map(str, args)], context=ctx)
    try:
        node = rclpy.create_node('pc_synthesis', context=ctx)
        out = {k: p.value for k, p in node._parameter_overrides.items()}
        node.destroy_node()
        return out
    finally:
        rclpy.shutdown(context=ctx)


def test_the_precedence_rule_is_rcls_exactly(tmp_path, f16_yaml, nodes_yaml):
    # The key that first appears later wins; -p is a /** entry; the same key again
    # updates its first entry. Measured against rcl, and our reader agrees.
    from pc_robust_ros.params.ros_yaml import command_line_sections, merge_sections

    files = {'o_all': '/**', 'o_node': '/**/pc_synthesis', 'o_fq': '/pc_synthesis'}
    for name, key in files.items():
        (tmp_path / f'{name}.yaml').write_text(f'{key}:\n  ros__parameters:\n    order: 7\n')
    F, N = ['--params-file', f16_yaml], ['--params-file', nodes_yaml]

    def o(name):
        return ['--params-file', tmp_path / f'{name}.yaml']

    cases = [
        (N + ['-p', 'order:=7'], 7),       # nodes.yaml has no /**: -p's /** comes after
        (F + N + ['-p', 'order:=7'], 5),   # f16.yaml's /** came first: the node section wins
        (['-p', 'order:=7'] + F + N, 5),
        (F + N + ['-p', 'pc_synthesis:order:=7'], 7),  # a node key of its own, last
        (F + N + o('o_all'), 5),           # /** again: its first place, before the node's
        (F + N + o('o_node'), 7),          # the node's own key again: updated in place
        (F + N + o('o_fq'), 7),            # a new key, last: the override that always works
        (o('o_node') + F + N, 5),
    ]
    for args, order in cases:
        assert _overrides(args)['order'] == order, args
        merged = {}
        for e in merge_sections(command_line_sections(['--ros-args', *map(str, args)])):
            if e.key in ('/**', '/**/pc_synthesis', '/pc_synthesis'):
                merged.update(e.parameters)
        assert merged['order'] == order, args


def test_a_value_rcl_would_drop_stops_the_node_with_the_reason(tmp_path, f16_yaml, nodes_yaml):
    # nodes.yaml gives /**/f16_sim dt 0.05; a later file's 'abc' for the same section is
    # dropped by rcl (as is 5.0 for an integer): the node ran with 0.05 without a word.
    bad = tmp_path / 'override.yaml'
    bad.write_text("/**/f16_sim:\n  ros__parameters:\n    dt: 'abc'\n")
    args = ['--params-file', str(f16_yaml), '--params-file', str(nodes_yaml),
            '--params-file', str(bad)]
    r = subprocess.run([str(BIN / 'f16_sim_node'), '--ros-args', *args], capture_output=True,
                       text=True, timeout=60)
    assert (r.returncode, r.stderr) == (2, (
        f"f16_sim_node: error: dt: 'abc' in {bad} (/**/f16_sim) is of another type than 0.05 "
        f'in {nodes_yaml}, the same section: ROS drops it without a word and would run the '
        'node with 0.05; write a value of the same type\n'))
    # Duplicate keys in a --params-file: refused too (rcl keeps the last one silently).
    dup = tmp_path / 'dup.yaml'
    dup.write_text('/**:\n  ros__parameters:\n    order: 4\n    order: 6\n')
    r = subprocess.run([str(BIN / 'synthesis_node'), '--ros-args', '--params-file',
                        str(f16_yaml), '--params-file', str(dup)], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "key 'order' is given twice in one map" in r.stderr, r.stderr
