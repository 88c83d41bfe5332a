"""Test-suite set-up: the ROS 2 environment of the hard rule, before anything imports rclpy; the short mission
that several test modules read (flown once per session)."""

import os
import subprocess
import sys

import pytest
import yaml

from tiltrotor_ros.rosenv import ensure_local_ros_env

ensure_local_ros_env()
# rosidl's Python field checks (types, fixed array lengths) are off by default since Jazzy; the tests
# run with them on, in this process and in every node process a test starts.
os.environ.setdefault("ROS_PYTHON_CHECK_FIELDS", "1")

SHORT = {"name": "short", "description": "test: a 0.4 m hop with a 30 deg yaw",
         "waypoints": [{"t": 0.0, "position": [0.0, 0.0, 1.0], "rpy_deg": [0, 0, 0]},
                       {"t": 3.0, "position": [0.4, 0.0, 1.2], "rpy_deg": [0, 0, 30]},
                       {"t": 5.0, "position": [0.4, 0.0, 1.2]}]}


@pytest.fixture(scope="session")
def short_run(tmp_path_factory):
    """(run directory, CompletedProcess) of the main job flying SHORT (5 s, LQRI, seed 0, visualisation on)."""
    d = tmp_path_factory.mktemp("short_run")
    wp = d / "short.yaml"
    wp.write_text(yaml.safe_dump(SHORT))
    out = d / "run"
    r = subprocess.run([sys.executable, "-m", "tiltrotor_ros.tools.mission", "--trajectory", str(wp),
                        "--out", str(out)], capture_output=True, text=True, timeout=300)
    return out, r
