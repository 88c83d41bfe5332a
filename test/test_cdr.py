"""tiltrotor_ros/cdr.py against rclpy's own serializer and two independent readers: the same length, every byte
the same except alignment padding (zero in ours, whatever the buffer held in rclpy's), and rclpy and rosbags
read back the message that was written. Types with strings before aligned fields, fixed and unbounded
arrays of every width, nested sequences, empty ones."""

import numpy as np
import pytest
from geometry_msgs.msg import Point, TransformStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import Imu
from std_msgs.msg import ColorRGBA, String
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray, UVCoordinate

from tiltrotor_msgs.msg import ActuatorState, ControllerStatus
from tiltrotor_ros.cdr import serialize


def _samples():
    rng = np.random.default_rng(2)
    tf = TFMessage()
    for k in range(5):
        t = TransformStamped()
        t.header.stamp.sec, t.header.stamp.nanosec = k, 40_000_000 * k
        t.header.frame_id, t.child_frame_id = "world" if k else "", "x" * k
        t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = rng.normal(size=3)
        t.transform.rotation.w, t.transform.rotation.x = 0.8, 0.6
        tf.transforms.append(t)
    arr = MarkerArray()
    for k in range(4):
        m = Marker(ns="thrust" * k, id=k, type=Marker.ARROW, frame_locked=bool(k % 2), text="é" * k)
        m.header.frame_id = f"rotor_{k}"
        m.scale.x = 0.1 * k
        m.points = [Point(x=float(i), y=-1.0, z=2.0) for i in range(k)]
        m.colors = [ColorRGBA(r=0.5, a=1.0)] * (k % 3)
        m.uv_coordinates = [UVCoordinate(u=0.25, v=0.5)] * k
        m.texture.format = "png" * (k % 2)
        m.texture.data = list(range(k * 3))
        m.mesh_file.filename, m.mesh_file.data = "m" * k, [7] * (2 * k)
        arr.markers.append(m)
    imu = Imu()
    imu.header.frame_id = "imu_link_odd"
    imu.orientation_covariance = rng.normal(size=9)
    imu.linear_acceleration.z = 9.81
    od = Odometry(child_frame_id="base_link")
    od.header.frame_id = "w"
    od.pose.covariance = rng.normal(size=36)
    st = ActuatorState(rotor_speed=rng.uniform(0, 900, 12), tilt_angle=rng.normal(size=6))
    cs = ControllerStatus(position_error=0.1, controller="pid", reason="holding: no reference")
    return [tf, TFMessage(), arr, MarkerArray(), imu, od, st, cs, String(data="abc")]


@pytest.mark.parametrize("msg", _samples(), ids=lambda m: type(m).__name__)
def test_same_bytes_as_rclpy_but_zero_padding_and_readable_back(msg):
    ours, theirs = serialize(msg), serialize_message(msg)
    assert len(ours) == len(theirs)
    a, b = np.frombuffer(ours, np.uint8), np.frombuffer(theirs, np.uint8)
    differ = np.flatnonzero(a != b)
    assert np.all(a[differ] == 0), f"bytes {differ[a[differ] != 0]} differ and are not padding"
    assert deserialize_message(ours, type(msg)) == msg


def test_rosbags_reads_what_was_written():
    store = get_typestore(Stores.ROS2_JAZZY)
    tf, _, arr = _samples()[:3]
    got = store.deserialize_cdr(serialize(tf), "tf2_msgs/msg/TFMessage")
    assert [t.child_frame_id for t in got.transforms] == [t.child_frame_id for t in tf.transforms]
    assert [t.transform.translation.y for t in got.transforms] == [t.transform.translation.y for t in tf.transforms]
    got = store.deserialize_cdr(serialize(arr), "visualization_msgs/msg/MarkerArray")
    assert [(m.ns, m.id, m.text, len(m.points), list(m.texture.data), list(m.mesh_file.data)) for m in got.markers] == \
        [(m.ns, m.id, m.text, len(m.points), list(m.texture.data), list(m.mesh_file.data)) for m in arr.markers]


def test_padding_is_where_a_string_leaves_an_aligned_field_unaligned():
    """Offsets counted after the 4-byte encapsulation header: count 0-4, sec 4-8, nanosec 8-12, frame_id ""
    (length 12-16, its NUL at 16), 3 bytes of padding before the child's length (20-24), "ab" and its NUL
    (24-27), 5 bytes of padding before the first double (32). A message without padding (a Point: three
    doubles) serializes to rclpy's bytes exactly."""
    ours = serialize(TFMessage(transforms=[TransformStamped(child_frame_id="ab")]))
    body = ours[4:]
    assert body[17:20] == b"\x00" * 3 and body[20:24] == (3).to_bytes(4, "little") and body[24:27] == b"ab\x00"
    assert body[27:32] == b"\x00" * 5 and len(body) == 32 + 7 * 8
    p = Point(x=1.5, y=-2.0, z=3.25)
    assert serialize(p) == serialize_message(p)
