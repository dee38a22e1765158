"""Start the PC, MC and worst-case synthesis nodes on a model (default: the paper's F-16).

Usage on a full ROS 2 install:
    ros2 launch pc_robust_ros synthesis_launch.py [model_file:=FILE] [settings_file:=FILE]
        [namespace:=NS]
then, for instance:
    ros2 service call /pc_synthesis/synthesize std_srvs/srv/Trigger
    ros2 topic echo /pc_synthesis/gain

Each node loads the model file, then the settings file (config/nodes.yaml, whose
/**/pc_synthesis, /**/mc_synthesis and /**/wc_synthesis sections give each node its
method, in any namespace). A model file of your own holds the model alone (a /**
section); every node keeps its method. params_file:=FILE is model_file:=FILE.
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
    config = os.path.join(get_package_share_directory(PACKAGE), 'config')
    model = LaunchConfiguration('model_file')
    settings = LaunchConfiguration('settings_file')
    nodes = [
        Node(package=PACKAGE, executable='synthesis_node', name=name,
             namespace=LaunchConfiguration('namespace'), parameters=[model, settings],
             output='screen', emulate_tty=True)
        for name in DESIGNS
    ]
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=os.path.join(config, 'f16.yaml'),
                              description='the model file (an older name of model_file)'),
        DeclareLaunchArgument('model_file', default_value=LaunchConfiguration('params_file'),
                              description='ROS parameter file with the model (a /** section)'),
        DeclareLaunchArgument('settings_file', default_value=os.path.join(config, 'nodes.yaml'),
                              description='the nodes\' settings (method, order, ...), loaded '
                                          'after the model'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the three nodes'),
        *nodes,
    ])
