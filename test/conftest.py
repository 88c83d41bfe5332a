"""Test-suite set-up: the ROS 2 environment of the hard rule, before anything imports rclpy."""

import os

from tiltrotor_ros.rosenv import ensure_local_ros_env

ensure_local_ros_env()
# rosidl's Python field checks (types, fixed array lengths) are off by default since Jazzy; the tests
# run with them on, in this process and in every node process a test starts.
os.environ.setdefault("ROS_PYTHON_CHECK_FIELDS", "1")
