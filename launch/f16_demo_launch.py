"""The pc-robust demo on a full ROS 2 install: four designs, two simulators, the comparison.

Starts pc_synthesis (PC, order 5), mc_synthesis (MC, S = 200), wc_synthesis
(worst case) and pcd_synthesis (discrete-time PC at T = 0.4 s) with
synthesize_on_start; f16_sim logs one run per continuous gain and f16_sim_zoh the
two PC gains under sampled control at 0.4 s, under runs:=DIR. Each simulator exits
once it has logged its runs (max_runs); when both have exited, `pc-robust compare`
compares the 5 newest runs into DIR/compare. If they have not finished after
timeout:=SECONDS, the launch says which runs are missing and shuts down. Usage:
    ros2 launch pc_robust_ros f16_demo_launch.py [model_file:=FILE] [settings_file:=FILE]
        [runs:=DIR] [real_time_factor:=R] [timeout:=SECONDS]

The launch values (log_dir, real_time_factor, max_runs, synthesize_on_start) reach
the nodes because the settings file leaves them out: a node section of a parameter
file outranks what launch passes (ROS precedence). params_file:=FILE is model_file:=FILE.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    ExecuteProcess,
    LogInfo,
    OpaqueFunction,
    RegisterEventHandler,
    TimerAction,
)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node

from launch import LaunchDescription

PACKAGE = 'pc_robust_ros'
DESIGNS = ('pc_synthesis', 'mc_synthesis', 'wc_synthesis', 'pcd_synthesis')
#: The simulators and the runs each logs: one per continuous design, and the two PC
#: gains under sampled control at 0.4 s (config/nodes.yaml).
SIMULATORS = {'f16_sim': 3, 'f16_sim_zoh': 2}
#: Runs logged in all.
RUNS = sum(SIMULATORS.values())


class Progress:
    """Which simulators have finished their runs: the comparison starts after the last."""

    def __init__(self, simulators):
        self.expected = dict(simulators)
        self.finished = set()
        self.started = False

    def exited(self, name, returncode):
        """Record a simulator's exit; return what to do: 'compare', 'fail' or 'wait'."""
        if returncode != 0:
            return 'fail'
        self.finished.add(name)
        if self.finished == set(self.expected) and not self.started:
            self.started = True
            return 'compare'
        return 'wait'

    def missing(self):
        """Return what has not finished, for the time-out message ('' when nothing)."""
        return ', '.join(f'{name} ({runs} runs)' for name, runs in self.expected.items()
                         if name not in self.finished)


def generate_launch_description():
    config = os.path.join(get_package_share_directory(PACKAGE), 'config')
    files = [LaunchConfiguration('model_file'), LaunchConfiguration('settings_file')]
    runs = LaunchConfiguration('runs')
    progress = Progress(SIMULATORS)
    designs = [
        Node(package=PACKAGE, executable='synthesis_node', name=name,
             parameters=[*files, {'synthesize_on_start': True}], output='screen')
        for name in DESIGNS
    ]
    sims = {name: Node(package=PACKAGE, executable='f16_sim_node', name=name,
                       parameters=[*files, {'log_dir': runs, 'max_runs': count,
                                            'real_time_factor':
                                            LaunchConfiguration('real_time_factor')}],
                       output='screen')
            for name, count in SIMULATORS.items()}
    out = PathJoinSubstitution([runs, 'compare'])
    compare = ExecuteProcess(cmd=['pc-robust', 'compare', '--latest', str(RUNS), runs,
                                  '--out', out], output='screen')

    def on_exit(name):
        def handle(event, context):
            what = progress.exited(name, event.returncode)
            if what == 'fail':
                return [LogInfo(msg=f'{name} exited with code {event.returncode}: no '
                                    'comparison'),
                        EmitEvent(event=Shutdown(reason=f'{name} failed'))]
            if what == 'compare':
                return [LogInfo(msg=f'all {RUNS} runs logged: comparing'), compare]
            return [LogInfo(msg=f'{name} has logged its runs; waiting for '
                                f'{progress.missing()}')]
        return handle

    def on_timeout(context):
        if progress.started:
            return []
        return [LogInfo(msg=['timeout after ', LaunchConfiguration('timeout'),
                             f' s: {progress.missing()} not finished; no comparison']),
                EmitEvent(event=Shutdown(reason='the runs did not finish in time'))]

    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=os.path.join(config, 'f16.yaml'),
                              description='the model file (an older name of model_file)'),
        DeclareLaunchArgument('model_file', default_value=LaunchConfiguration('params_file'),
                              description='ROS parameter file with the model (a /** section)'),
        DeclareLaunchArgument('settings_file', default_value=os.path.join(config, 'nodes.yaml'),
                              description='the nodes\' settings, loaded after the model'),
        DeclareLaunchArgument('runs', default_value='runs',
                              description='directory of the run logs; the comparison goes '
                                          'to its compare/'),
        DeclareLaunchArgument('real_time_factor', default_value='0.0',
                              description='simulated seconds per wall-clock second (0: as fast '
                                          'as possible)'),
        DeclareLaunchArgument('timeout', default_value='300.0',
                              description='seconds after which runs still missing end the '
                                          'launch (a last resort)'),
        *sims.values(), *designs,
        *(RegisterEventHandler(OnProcessExit(target_action=sim, on_exit=on_exit(name)))
          for name, sim in sims.items()),
        RegisterEventHandler(OnProcessExit(target_action=compare, on_exit=[
            LogInfo(msg=['the comparison is in ', out])])),
        TimerAction(period=LaunchConfiguration('timeout'),
                    actions=[OpaqueFunction(function=on_timeout)]),
    ])
