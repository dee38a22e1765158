"""Run logs: rosbag2 directories of MCAP files, written by the simulator, read without ROS.

The layer never imports rclpy: runs are written and read on any machine, and the
ROS-speaking tools (the simulator node, ``pc-robust replay``) sit above it.
"""

from .errors import RunLogError
from .reader import RunMessage, RunReader, TopicInfo, TopicSeries
from .writer import RunWriter

__all__ = ['RunLogError', 'RunReader', 'RunMessage', 'TopicInfo', 'TopicSeries', 'RunWriter']
