"""The pc-robust demo on a full ROS 2 install: four designs, two simulators, the comparison.

Starts pc_synthesis (PC, order 5), mc_synthesis (MC, S = 200), wc_synthesis
(worst case) and pcd_synthesis (discrete-time PC at T = 0.4 s) with
synthesize_on_start; f16_sim logs one run per continuous gain and f16_sim_zoh the
two PC gains under sampled control at 0.4 s, under runs:=DIR; after compare_after
seconds it runs `pc-robust compare` on the newest runs there. Usage:
    ros2 launch pc_robust_ros f16_demo_launch.py [model_file:=FILE] [settings_file:=FILE]
        [runs:=DIR] [real_time_factor:=R] [compare_after:=SECONDS]

The launch values (log_dir, real_time_factor, synthesize_on_start) reach the nodes
because the settings file leaves them out: a node section of a parameter file
outranks what launch passes (ROS precedence). params_file:=FILE is model_file:=FILE.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, ExecuteProcess, TimerAction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

PACKAGE = 'pc_robust_ros'
DESIGNS = ('pc_synthesis', 'mc_synthesis', 'wc_synthesis', 'pcd_synthesis')
#: The simulators: continuous control, and sampled control at 0.4 s (config/nodes.yaml).
SIMULATORS = ('f16_sim', 'f16_sim_zoh')
#: Runs logged: one per continuous design, two under sampled control.
RUNS = 5


def generate_launch_description():
    config = os.path.join(get_package_share_directory(PACKAGE), 'config')
    files = [LaunchConfiguration('model_file'), LaunchConfiguration('settings_file')]
    runs = LaunchConfiguration('runs')
    designs = [
        Node(package=PACKAGE, executable='synthesis_node', name=name,
             parameters=[*files, {'synthesize_on_start': True}], output='screen')
        for name in DESIGNS
    ]
    sims = [Node(package=PACKAGE, executable='f16_sim_node', name=name,
                 parameters=[*files, {'log_dir': runs, 'real_time_factor':
                                      LaunchConfiguration('real_time_factor')}],
                 output='screen')
            for name in SIMULATORS]
    compare = TimerAction(period=LaunchConfiguration('compare_after'), actions=[
        ExecuteProcess(cmd=['pc-robust', 'compare', '--latest', str(RUNS), runs],
                       output='screen')])
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=os.path.join(config, 'f16.yaml'),
                              description='the model file (an older name of model_file)'),
        DeclareLaunchArgument('model_file', default_value=LaunchConfiguration('params_file'),
                              description='ROS parameter file with the model (a /** section)'),
        DeclareLaunchArgument('settings_file', default_value=os.path.join(config, 'nodes.yaml'),
                              description='the nodes\' settings, loaded after the model'),
        DeclareLaunchArgument('runs', default_value='runs',
                              description='directory of the run logs'),
        DeclareLaunchArgument('real_time_factor', default_value='0.0',
                              description='simulated seconds per wall-clock second (0: as fast '
                                          'as possible)'),
        DeclareLaunchArgument('compare_after', default_value='30.0',
                              description='seconds before the comparison runs'),
        *sims, *designs, compare,
    ])
