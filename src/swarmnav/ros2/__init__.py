"""A ROS 2 bridge: the controller driving a fleet over topics, and a fleet simulated behind them.

Nothing here imports rclpy at import time of ``swarmnav``: ``load_rclpy`` (in ``env``) does,
when a bridge or simulator is built, and says in one line what is missing when it is.
"""

from swarmnav.ros2.env import MISSING_EXTRA, RosUnavailable, load_rclpy, ros_library_dirs

__all__ = ["MISSING_EXTRA", "RosUnavailable", "load_rclpy", "ros_library_dirs"]
