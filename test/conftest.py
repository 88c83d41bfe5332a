"""Test-suite set-up: the ROS 2 environment (DDS discovery on this machine only), before anything imports rclpy
(a domain of its own for each pytest-xdist worker); the tiers, turns, progress and guard of test/suite.py; the
default parameters and vehicle; the short mission that several test modules read (flown once per test run)."""

import os
import subprocess
import sys

import pytest
import yaml

from suite import (pytest_addoption, pytest_collection_finish, pytest_collection_modifyitems,  # noqa: F401
                   pytest_configure, pytest_runtest_logreport, pytest_runtest_protocol, pytest_sessionfinish)
from tiltrotor_ros.runtime.rosenv import ensure_local_ros_env

if os.environ.get("PYTEST_XDIST_WORKER"):
    # the workers run graphs at the same time: each takes a domain of its own from the pool, held while it lives
    os.environ.pop("ROS_DOMAIN_ID", None)
    os.environ.pop("TILTROTOR_DOMAIN_LOCK_FD", None)
ensure_local_ros_env()
# rosidl's Python field checks (types, fixed array lengths) are off by default since Jazzy; the tests
# run with them on, in this process and in every node process a test starts.
os.environ.setdefault("ROS_PYTHON_CHECK_FIELDS", "1")

@pytest.fixture(scope="module")
def params():
    """The default parameters (params/*.yaml)."""
    from tiltrotor_ros.core import params as P
    return P.load()


@pytest.fixture(scope="module")
def omav(params):
    """The OMAV of the default parameters."""
    from tiltrotor_ros.core.vehicle import Vehicle
    return Vehicle.from_params(params)


SHORT = {"name": "short", "description": "test: a 0.4 m hop with a 30 deg yaw",
         "waypoints": [{"t": 0.0, "position": [0.0, 0.0, 1.0], "rpy_deg": [0, 0, 0]},
                       {"t": 3.0, "position": [0.4, 0.0, 1.2], "rpy_deg": [0, 0, 30]},
                       {"t": 5.0, "position": [0.4, 0.0, 1.2]}]}

HOP = {"name": "hop", "description": "test: a 0.3 m hop with a 20 deg roll",
       "waypoints": [{"t": 0.0, "position": [0.0, 0.0, 1.0], "rpy_deg": [0, 0, 0]},
                     {"t": 2.0, "position": [0.3, 0.0, 1.1], "rpy_deg": [20, 0, 0]},
                     {"t": 3.0, "position": [0.3, 0.0, 1.1]}]}


def fly(waypoint_file, out, *args, timeout=400):
    """The main job on ``waypoint_file`` with ``args``, into ``out``: CompletedProcess."""
    return subprocess.run([sys.executable, "-m", "tiltrotor_ros.tools.mission", "--trajectory", str(waypoint_file),
                           "--out", str(out), *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="session")
def hop_file(tmp_path_factory):
    """HOP as a waypoint file, one for the session: runs that compare summaries fly the same file."""
    wp = tmp_path_factory.mktemp("hop") / "hop.yaml"
    wp.write_text(yaml.safe_dump(HOP))
    return wp


@pytest.fixture(scope="session")
def hop_seed7(tmp_path_factory, hop_file):
    """(run directory, CompletedProcess) of HOP with seed 7, the whole graph on this machine, the NUC nodes in
    one process: the reference recording of test_determinism and test_two_hosts."""
    out = tmp_path_factory.mktemp("hop_seed7") / "run"
    return out, fly(hop_file, out, "--seed", "7", "--nuc-process", "one")


@pytest.fixture(scope="session")
def short_run(tmp_path_factory):
    """(run directory, CompletedProcess) of the main job flying SHORT (5 s, LQRI, seed 0, visualisation on)."""
    d = tmp_path_factory.mktemp("short_run")
    wp = d / "short.yaml"
    wp.write_text(yaml.safe_dump(SHORT))
    return d / "run", fly(wp, d / "run", timeout=300)
