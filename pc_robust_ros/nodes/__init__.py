"""The ROS 2 side: the synthesis and simulator nodes, their parameters and messages, replay.

Nodes are thin: they convert parameters and messages, call :mod:`pc_robust_ros.core`,
and publish. Only this layer and the command line import rclpy.
"""
