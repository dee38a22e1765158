"""The synthesis node's coverage and confidence, across processes (an rclpy client)."""

import json
import signal

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rosutil import get_parameters, running, set_parameters, spin_until, trigger
from std_msgs.msg import String

from pc_robust_ros.nodes.messages import LATCHED

pytestmark = pytest.mark.ros


def test_coverage_through_the_parameters_the_report_and_diagnostics(ros, f16_yaml, tmp_path):
    model = tmp_path / 'f16_normal.yaml'
    model.write_text(f16_yaml.read_text().replace("densities: ['uniform(-1, 1)']",
                                                  "densities: ['normal(0, 0.5)']"))
    client = rclpy.create_node('coverage_client')
    reports, diags = [], []
    client.create_subscription(String, '/pc_synthesis/report',
                               lambda m: reports.append(json.loads(m.data)), LATCHED)
    client.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
    with running('synthesis_node', '--ros-args', '--params-file', str(model),
                 log_dir=tmp_path) as proc:
        assert get_parameters(client, '/pc_synthesis', ['coverage', 'confidence']) == \
            [0.0, 0.99]
        # Validated like every setting, by the descriptor's range: the field is named.
        for name, value, rule in (('coverage', 1.5, 'Min: 0.0, Max: 1.0, value: 1.5'),
                                  ('confidence', 0.2, 'Min: 0.5, Max: 0.999999, value: 0.2')):
            (r,) = set_parameters(client, '/pc_synthesis', {name: value})
            assert not r.successful and r.reason == f'Parameter {name} out of range {rule}'
        (r,) = set_parameters(client, '/pc_synthesis', {'coverage': 'high'})
        assert not r.successful and 'coverage' in r.reason
        (r,) = set_parameters(client, '/pc_synthesis', {'coverage': 0.999})
        assert r.successful
        res = trigger(client, '/pc_synthesis/synthesize')
        assert res.success, res.message
        assert res.message.startswith('optimal: tr Y = 680.70')
        assert 'coverage 0.999: certified mass 0.999 (vertices)' in res.message
        assert spin_until(client, lambda: reports, 10)
        rep = reports[-1]
        assert rep['method'] == 'coverage' and rep['parameters']['coverage'] == 0.999
        assert rep['coverage']['requested'] == 0.999 and rep['coverage']['met']
        assert rep['certified_mass'] >= 0.999
        assert rep['certified_region']['mass_method'].startswith('exact')

        def diag_has_coverage():
            return any(dict((kv.key, kv.value) for kv in s.values).get('coverage') == '0.999'
                       for d in diags for s in d.status if s.name.startswith('pc_synthesis'))

        assert spin_until(client, diag_has_coverage, 10)
        last = next(dict((kv.key, kv.value) for kv in s.values) for d in reversed(diags)
                    for s in d.status if s.name.startswith('pc_synthesis'))
        assert float(last['certified_mass']) >= 0.999 and last['coverage_met'] == 'True'
        assert last['certified_mass_method'].startswith('exact')

        # A coverage with another method is a conflict, refused when it is set.
        (r,) = set_parameters(client, '/pc_synthesis', {'method': 'mc'})
        assert not r.successful and r.reason == (
            'coverage 0.999 designs for a probability in place of method mc: use method pc '
            '(the default) or coverage 0'), r.reason
        assert get_parameters(client, '/pc_synthesis', ['method', 'coverage']) == ['pc', 0.999]

        # Set together, atomically, it resolves: coverage 0 is off, the Monte-Carlo
        # design, with both scenario bounds.
        (r,) = set_parameters(client, '/pc_synthesis', {'method': 'mc', 'coverage': 0.0},
                              atomic=True)
        assert r.successful, r.reason
        res = trigger(client, '/pc_synthesis/synthesize')
        assert res.success and spin_until(client, lambda: len(reports) >= 2, 10)
        sc = reports[-1]['scenario']
        assert sc['support_constraints'] == 2
        assert sc['a_posteriori_epsilon'] < sc['a_priori_epsilon']
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
    client.destroy_node()
