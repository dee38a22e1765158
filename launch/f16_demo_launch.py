"""The pc-robust demo on a full ROS 2 install: three designs, the simulator, the comparison.

Starts pc_synthesis (PC, order 5), mc_synthesis (MC, S = 200) and wc_synthesis
(worst case) with synthesize_on_start, and f16_sim, which logs one run per gain
under runs/; after `compare_after` seconds it runs `pc-robust compare` on the
newest runs. Usage:
    ros2 launch pc_robust_ros f16_demo_launch.py [params_file:=FILE] [runs:=DIR]
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, ExecuteProcess, TimerAction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

PACKAGE = 'pc_robust_ros'
DESIGNS = ('pc_synthesis', 'mc_synthesis', 'wc_synthesis')


def generate_launch_description():
    default = os.path.join(get_package_share_directory(PACKAGE), 'config', 'f16.yaml')
    params = LaunchConfiguration('params_file')
    runs = LaunchConfiguration('runs')
    designs = [
        Node(package=PACKAGE, executable='synthesis_node', name=name,
             parameters=[params, {'synthesize_on_start': True}], output='screen')
        for name in DESIGNS
    ]
    sim = Node(package=PACKAGE, executable='f16_sim_node', name='f16_sim',
               parameters=[params, {'log_dir': runs}], output='screen')
    compare = TimerAction(period=LaunchConfiguration('compare_after'), actions=[
        ExecuteProcess(cmd=['pc-robust', 'compare', '--latest', str(len(DESIGNS)), runs],
                       output='screen')])
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default,
                              description='ROS parameter file with the model and node settings'),
        DeclareLaunchArgument('runs', default_value='runs',
                              description='directory of the run logs'),
        DeclareLaunchArgument('compare_after', default_value='30.0',
                              description='seconds before the comparison runs'),
        sim, *designs, compare,
    ])
