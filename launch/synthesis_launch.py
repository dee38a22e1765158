"""Start the PC, MC and worst-case synthesis nodes on the F-16 model (config/f16.yaml).

Usage on a full ROS 2 install:
    ros2 launch pc_robust_ros synthesis_launch.py [params_file:=FILE]
then, for instance:
    ros2 service call /pc_synthesis/synthesize std_srvs/srv/Trigger
    ros2 topic echo /pc_synthesis/gain
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

PACKAGE = 'pc_robust_ros'
DESIGNS = ('pc_synthesis', 'mc_synthesis', 'wc_synthesis')


def generate_launch_description():
    default = os.path.join(get_package_share_directory(PACKAGE), 'config', 'f16.yaml')
    params = LaunchConfiguration('params_file')
    nodes = [
        Node(package=PACKAGE, executable='synthesis_node', name=name, parameters=[params],
             output='screen', emulate_tty=True)
        for name in DESIGNS
    ]
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=default,
                              description='ROS parameter file with the model and node settings'),
        *nodes,
    ])
