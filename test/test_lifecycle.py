"""The managed synthesis node, driven as `ros2 lifecycle set` drives it: lifecycle_msgs services.

`ros2 lifecycle set NODE LABEL` asks ``~/get_available_transitions``, picks the
transition by its label, and sends it to ``~/change_state``; ``ros2 lifecycle get``
asks ``~/get_state``. So does this test, across processes.
"""

from __future__ import annotations

import os
import signal

import pytest
import rclpy
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
from rosutil import BIN, call, process_group, set_parameters, spin_until, trigger, wait_for_text
from std_msgs.msg import Float64MultiArray

from pc_robust_ros.nodes.messages import LATCHED, msg_to_matrix

pytestmark = pytest.mark.ros
NODE = '/pc_synthesis'


def state(client):
    cli = client.create_client(GetState, f'{NODE}/get_state')
    return call(client, cli, GetState.Request(), 30, resend=True).current_state.label


def transition(client, label):
    """Do what `ros2 lifecycle set` does; return whether the transition succeeded."""
    cli = client.create_client(GetAvailableTransitions, f'{NODE}/get_available_transitions')
    available = call(client, cli, GetAvailableTransitions.Request(), 30, resend=True)
    (t,) = [d.transition for d in available.available_transitions
            if d.transition.label == label]
    cli = client.create_client(ChangeState, f'{NODE}/change_state')
    return call(client, cli, ChangeState.Request(transition=t), 120).success


def service_up(client):
    """Whether the node serves ~/synthesize (the graph by node: servers, not clients)."""
    try:
        served = client.get_service_names_and_types_by_node('pc_synthesis', '/')
    except Exception:  # noqa: BLE001 - the node is not discovered yet
        return False
    return any(name == f'{NODE}/synthesize' for name, _ in served)


def test_the_lifecycle_transitions(ros, f16_yaml, tmp_path):
    client = rclpy.create_node('lifecycle_client')
    gains = []
    client.create_subscription(Float64MultiArray, f'{NODE}/gain', gains.append, LATCHED)
    log = tmp_path / 'node.log'
    with process_group(BIN / 'synthesis_lifecycle_node', '--ros-args', '--params-file',
                       f16_yaml, '-p', 'method:=pc_lower_bound', log=log) as proc:
        assert state(client) == 'unconfigured'
        assert not service_up(client)
        # A bad parameter fails configure, with the reason logged; the node stays.
        assert not transition(client, 'configure')
        assert state(client) == 'unconfigured'
        assert wait_for_text(log, 'configure failed: method pc_lower_bound is a discrete-time '
                             'design', 10), log.read_text()
        (r,) = set_parameters(client, NODE, {'method': 'pc'})
        assert r.successful, r.reason
        # configure: the model is built; nothing is served or published yet.
        assert transition(client, 'configure') and state(client) == 'inactive'
        assert wait_for_text(log, 'configured: model 618388350978fb7d (5 states', 10)
        assert not service_up(client) and gains == []
        # Sets are judged now: a conflict is refused.
        (r,) = set_parameters(client, NODE, {'method': 'pc_lower_bound'})
        assert not r.successful and 'discrete-time design' in r.reason
        # activate: ~/synthesize opens, the gain is published.
        assert transition(client, 'activate') and state(client) == 'active'
        res = trigger(client, f'{NODE}/synthesize')
        assert res.success and 'tr Y = 733.08' in res.message, res.message
        assert spin_until(client, lambda: len(gains) == 1, 10)
        K = msg_to_matrix(gains[0])
        # deactivate: the service closes, nothing more is published.
        assert transition(client, 'deactivate') and state(client) == 'inactive'
        assert spin_until(client, lambda: not service_up(client), 10)
        # activate again: the latched gain is published again, the service is back.
        assert transition(client, 'activate')
        assert spin_until(client, lambda: len(gains) == 2, 10)
        assert (msg_to_matrix(gains[1]) == K).all()
        assert trigger(client, f'{NODE}/synthesize').success
        # deactivate, cleanup: back to unconfigured, the worker ended.
        assert transition(client, 'deactivate') and transition(client, 'cleanup')
        assert state(client) == 'unconfigured'
        assert wait_for_text(log, 'unconfigured: worker ended, publishers released', 10)
        # configure and shut down: finalized, from inactive.
        assert transition(client, 'configure')
        assert transition(client, 'shutdown') and state(client) == 'finalized'
        os.killpg(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=30) == 0
    text = log.read_text()
    assert 'Traceback' not in text and 'Process SpawnProcess' not in text, text
    client.destroy_node()


@pytest.mark.slow  # over 5 s
def test_ctrl_c_in_every_state_is_a_clean_stop(ros, f16_yaml, tmp_path):
    client = rclpy.create_node('lifecycle_stop_client')
    for steps in ([], ['configure'], ['configure', 'activate']):
        log = tmp_path / f'node{len(steps)}.log'
        with process_group(BIN / 'synthesis_lifecycle_node', '--ros-args', '--params-file',
                           f16_yaml, log=log) as proc:
            assert wait_for_text(log, 'ready:', 60, proc)
            for label in steps:
                assert transition(client, label), label
            os.killpg(proc.pid, signal.SIGINT)
            assert proc.wait(timeout=30) == 0, log.read_text()
        text = log.read_text()
        assert 'Traceback' not in text and 'Exception' not in text, text
    client.destroy_node()

