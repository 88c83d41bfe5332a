"""tiltrotor_msgs: built into the venv, typed as documented, and carried between processes by Fast DDS."""

import math
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import deserialize_message, serialize_message

import tiltrotor_msgs.msg as m

MSG_DIR = Path(__file__).resolve().parents[1] / "msg_defs" / "msg"


def test_every_msg_file_is_built():
    names = sorted(p.stem for p in MSG_DIR.glob("*.msg"))
    assert names == sorted(n for n in dir(m) if not n.startswith("_") and n[0].isupper())
    cmake = (MSG_DIR.parent / "CMakeLists.txt").read_text()
    for n in names:
        assert f'"msg/{n}.msg"' in cmake


def _variable(type_name: str) -> bool:
    return type_name == "string" or type_name.startswith(("sequence<", "string<"))


@pytest.mark.parametrize("name", sorted(p.stem for p in MSG_DIR.glob("*.msg")))
def test_strings_come_last_so_equal_messages_serialise_to_equal_bytes(name):
    """The CDR serialiser leaves alignment padding unwritten: after a variable-length field the padding
    moves with its length and shows bytes of an earlier message (seen: equal controller statuses that
    differed in 3 padding bytes). With every variable-length field at the end (of the message and of each
    nested type of this package) the padding sits where nothing else is ever written (the recording
    itself: test/test_determinism.py)."""
    fields = list(getattr(m, name).get_fields_and_field_types().values())
    first = next((i for i, t in enumerate(fields) if _variable(t)), len(fields))
    assert all(_variable(t) for t in fields[first:]), (name, fields)


@pytest.mark.parametrize("cls,field,size", [
    (m.ActuatorCommand, "rotor_speed", 12), (m.ActuatorCommand, "tilt_angle", 6),
    (m.ActuatorState, "rotor_speed", 12), (m.ActuatorState, "tilt_angle", 6), (m.ActuatorState, "tilt_rate", 6),
    (m.AllocationStatus, "rotor_speed_saturated", 12), (m.AllocationStatus, "tilt_rate_saturated", 6),
])
def test_fixed_array_sizes(cls, field, size):
    assert cls.get_fields_and_field_types()[field].endswith(f"[{size}]")
    msg = cls()
    assert len(getattr(msg, field)) == size
    # conftest.py turns on ROS_PYTHON_CHECK_FIELDS (off by default since Jazzy), so a wrong length
    # is refused at assignment in every test process
    with pytest.raises(AssertionError, match=f"length {size}"):
        setattr(msg, field, [getattr(msg, field)[0]] * (size + 1))


def test_round_trip_through_cdr():
    rng = np.random.default_rng(0)
    cmd = m.ActuatorCommand()
    cmd.header.stamp.sec, cmd.header.stamp.nanosec = 12, 345
    cmd.header.frame_id = "base_link"
    cmd.rotor_speed = rng.uniform(200, 1250, 12)
    cmd.tilt_angle = rng.uniform(-7, 7, 6)
    back = deserialize_message(serialize_message(cmd), m.ActuatorCommand)
    assert back == cmd
    ref = m.FullStateReference()
    ref.orientation.w = math.cos(0.3)
    ref.orientation.z = math.sin(0.3)
    ref.angular_jerk.x = -1.5
    assert deserialize_message(serialize_message(ref), m.FullStateReference) == ref
    st = m.EstimatorStatus(state=m.EstimatorStatus.STATE_COASTING, mocap_rejected_outliers=3)
    assert deserialize_message(serialize_message(st), m.EstimatorStatus).state == 2


PUBLISHER = textwrap.dedent("""
    import sys, time, rclpy
    from tiltrotor_ros.runtime.rosenv import ensure_local_ros_env
    ensure_local_ros_env()
    rclpy.init()
    import tiltrotor_msgs.msg as m
    node = rclpy.create_node("test_publisher")
    pub = node.create_publisher(m.ActuatorCommand, "/pixhawk/actuator_command", 10)
    deadline = time.monotonic() + float(sys.argv[1])
    k = 0
    while time.monotonic() < deadline:
        msg = m.ActuatorCommand()
        msg.rotor_speed[0] = float(k)
        msg.tilt_angle[5] = 6.5
        pub.publish(msg)
        k += 1
        time.sleep(0.02)
    node.destroy_node()
    rclpy.try_shutdown()
""")


def test_two_processes_exchange_a_project_message():
    """Fast DDS with LOCALHOST discovery: a separate publisher process reaches this process."""
    pub = subprocess.Popen([sys.executable, "-c", PUBLISHER, "30"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("test_subscriber", context=ctx)
        got = []
        node.create_subscription(m.ActuatorCommand, "/pixhawk/actuator_command", got.append, 10)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        deadline = time.monotonic() + 25.0
        while len(got) < 5 and time.monotonic() < deadline and pub.poll() is None:
            ex.spin_once(timeout_sec=0.1)
        assert len(got) >= 5, (f"received {len(got)} messages before the deadline; publisher exit={pub.poll()} "
                               f"stderr={pub.stderr.read1().decode() if pub.poll() is not None else ''}")
        assert got[-1].tilt_angle[5] == 6.5
        counts = [g.rotor_speed[0] for g in got]
        assert counts == sorted(counts)    # in order
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        pub.kill()
        pub.wait(timeout=10)
