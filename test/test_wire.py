"""The wire layer (tiltrotor_ros/bagio/wire.py) against rclpy's serializer and two independent readers, for every
message type of the graph: random messages (NaN, infinities, extreme integers, empty and long strings with non-ASCII
characters, sequences empty and long, fixed arrays full) encoded by the layer are rclpy's bytes except for
alignment padding (zero in the layer's, whatever the buffer held in rclpy's); the layer decodes rclpy's bytes to
the message that was written; rclpy, rosbags and mcap_ros2 decode the layer's bytes to it. The packers write the
same bytes as the encoder. Bytes that are not a message are refused with a WireError, and a node that gets them
drops them with a counted warning naming the topic."""

from __future__ import annotations

import math
import struct
from types import SimpleNamespace

import numpy as np
import pytest
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore

from tiltrotor_ros.bagio import wire
from tiltrotor_ros.bagio.bag import message_definition
from tiltrotor_ros.nodes.topics import TOPIC_TYPES

TYPES = sorted(set(TOPIC_TYPES.values()) | {"std_msgs/msg/String", "builtin_interfaces/msg/Duration"})
_LIMITS = {"int8": 8, "int16": 16, "int32": 32, "int64": 64}
_ULIMITS = {"uint8": 8, "octet": 8, "char": 8, "uint16": 16, "uint32": 32, "uint64": 64}
_FLOATS = [math.nan, math.inf, -math.inf, 0.0, -0.0, 5e-324, 1.7976931348623157e308, 1.5, -2.25e-7]
_TEXT = ["", "a", "world", "é" * 3, "日本語の名前", "x" * 1000, "tab\tand newline\n", "ünïcödé 🚁"]


def _basic(rng, typename):
    if typename == "boolean":
        return bool(rng.integers(2))
    if typename in ("float", "double"):
        if rng.random() < 0.4:
            x = _FLOATS[rng.integers(len(_FLOATS))]
            if typename == "float" and math.isfinite(x) and x != 0.0:
                x = float(np.float32(1.5))         # doubles beyond float32's range do not fit a float
            return x
        x = float(rng.normal() * 10.0 ** rng.integers(-6, 6))
        return float(np.float32(x)) if typename == "float" else x
    if typename in _LIMITS:
        b = _LIMITS[typename]
        return int(rng.choice([-(2 ** (b - 1)), 2 ** (b - 1) - 1, 0, int(rng.integers(-100, 100))]))
    b = _ULIMITS[typename]
    return int(rng.choice([0, 2 ** b - 1, int(rng.integers(0, 2 ** min(b, 31)))]))


def _random(rng, kind, cls_of):
    """A random value of ``kind`` as rclpy takes it (messages as rclpy objects)."""
    tag = kind[0]
    if tag == "basic":
        return _basic(rng, kind[1])
    if tag == "string":
        return _TEXT[rng.integers(len(_TEXT))]
    if tag == "msg":
        msg = cls_of(kind[1])()
        if kind[1] in wire.TIME_TYPES:
            # a valid stamp: nanosec in [0, 1e9) (builtin_interfaces), which the layer's int of ns represents
            msg.sec = int(rng.choice([-(2 ** 31), 2 ** 31 - 1, 0, int(rng.integers(-100, 10 ** 6))]))
            msg.nanosec = int(rng.choice([0, 999_999_999, int(rng.integers(0, 10 ** 9))]))
            return msg
        for name, k in wire.definition(kind[1]):
            setattr(msg, name, _random(rng, k, cls_of))
        return msg
    element = kind[1]
    n = kind[2] if tag == "array" else int(rng.choice([0, 1, 3, 64 if element[0] == "basic" else 4]))
    values = [_random(rng, element, cls_of) for _ in range(n)]
    if element[0] == "basic" and element[1] in ("octet",):
        return bytes(values)
    return values


def _plain(kind, v):
    """Any reader's decoded value (rclpy object, rosbags or mcap_ros2 object, wire view) as nested Python lists,
    numbers and strings, NaN as a string, so that equal messages compare equal."""
    tag = kind[0]
    if tag == "basic":
        if kind[1] in ("float", "double"):
            x = float(v)
            return "nan" if math.isnan(x) else x
        return bool(v) if kind[1] == "boolean" else int(v)
    if tag == "string":
        return v
    if tag == "msg":
        if kind[1] in wire.TIME_TYPES:
            return tuple(divmod(v, 1_000_000_000)) if isinstance(v, int) else (v.sec, v.nanosec)
        fields = wire.definition(kind[1])
        if isinstance(v, np.ndarray):                     # a vector message in a wire view
            return [_plain(k, x) for (_, k), x in zip(fields, v)]
        return [_plain(k, getattr(v, name)) for name, k in fields]
    element = kind[1]
    if isinstance(v, (bytes, bytearray)):
        v = list(v)
    return [_plain(element, x) for x in v]


def _differ_only_in_padding(ours: bytes, theirs: bytes):
    assert len(ours) == len(theirs)
    a, b = np.frombuffer(ours, np.uint8), np.frombuffer(theirs, np.uint8)
    differ = np.flatnonzero(a != b)
    assert np.all(a[differ] == 0), f"bytes {differ[a[differ] != 0]} differ and are not padding"


@pytest.fixture(scope="module")
def readers():
    store = get_typestore(Stores.ROS2_JAZZY)
    factory = DecoderFactory()

    def mcap_ros2(type_name, data):
        schema = SimpleNamespace(id=TYPES.index(type_name) + 1, name=type_name, encoding="ros2msg",   # (its cache key)
                                 data=message_definition(type_name).encode())
        return factory.decoder_for("cdr", schema)(data)

    # rosbags knows the standard types; the project's are registered from their definitions
    from rosbags.typesys import get_types_from_msg
    for t in TYPES:
        if t.startswith("tiltrotor_msgs/"):
            store.register(get_types_from_msg(message_definition(t).split("=" * 80)[0], t))
    return {"rosbags": lambda t, d: store.deserialize_cdr(d, t), "mcap_ros2": mcap_ros2}


@pytest.mark.parametrize("type_name", TYPES)
def test_random_messages_are_rclpys_bytes_and_every_reader_reads_them_back(type_name, readers):
    rng = np.random.default_rng(sum(map(ord, type_name)))
    codec, cls = wire.codec(type_name), wire.message_class(type_name)
    kind = ("msg", type_name)
    for i in range(25):
        msg = cls() if i == 0 else _random(rng, kind, wire.message_class)       # the defaults, then random
        expected = _plain(kind, msg)
        theirs = serialize_message(msg)
        ours = codec.encode(wire.view_of(msg))
        _differ_only_in_padding(ours, theirs)
        view = codec.decode(theirs)
        assert _plain(kind, view) == expected
        assert codec.encode(view) == ours                                     # round trip, padding zero
        assert _plain(kind, deserialize_message(ours, cls)) == expected
        for name, read in readers.items():
            assert _plain(kind, read(type_name, ours)) == expected, name


def test_the_defaults_are_the_definitions():
    """A default view is the installed class's default message: a quaternion's w is 1."""
    q = wire.codec("geometry_msgs/msg/PoseStamped").make().pose.orientation
    assert list(q) == [0.0, 0.0, 0.0, 1.0]


def test_a_packer_writes_the_encoders_bytes():
    rng = np.random.default_rng(5)
    codec = wire.codec("nav_msgs/msg/Odometry")
    pack = codec.packer("header.stamp", "pose.pose.position", "pose.pose.orientation", "pose.covariance",
                        "twist.twist.angular", header__frame_id="world", child_frame_id="base_link").pack
    for stamp in (0, 1, 999_999_999, 1_000_000_000, 12_345_678_901_234):
        p, q, cov, w = rng.normal(size=3), rng.normal(size=4), rng.normal(size=36), rng.normal(size=3)
        proto = codec.make(child_frame_id="base_link")
        view = proto._replace(header=proto.header._replace(stamp=stamp, frame_id="world"),
                              pose=proto.pose._replace(pose=proto.pose.pose._replace(position=p, orientation=q),
                                                       covariance=cov),
                              twist=proto.twist._replace(twist=proto.twist.twist._replace(angular=w)))
        data = pack(stamp, p, q, cov, w)
        assert data == codec.encode(view)
        got = codec.decode(data)
        assert got.header.stamp == stamp and np.array_equal(got.pose.covariance, cov)
    with pytest.raises(ValueError, match="pose.pose.position"):
        pack(0, [1.0, 2.0], q, cov, w)                    # a vector of the wrong size
    with pytest.raises(KeyError, match="child_frame_id"):
        codec.packer("child_frame_id")                    # a string is not a fixed-size field


def test_values_that_do_not_fit_the_type_are_refused():
    codec = wire.codec("tiltrotor_msgs/msg/ActuatorCommand")
    good = codec.make()
    with pytest.raises(ValueError, match="array of 12"):
        codec.encode(good._replace(rotor_speed=np.zeros(11)))
    with pytest.raises(struct.error):
        wire.codec("std_msgs/msg/Header").encode((2 ** 80, "x"))        # a stamp beyond int32 seconds


def _truncations(data: bytes):
    return [data[:k] for k in (0, 3, 4, 5, 11, len(data) // 2, len(data) - 1) if k < len(data)]


@pytest.mark.parametrize("type_name", TYPES)
def test_bytes_that_are_not_a_message_are_refused(type_name):
    codec, cls = wire.codec(type_name), wire.message_class(type_name)
    rng = np.random.default_rng(1)
    msg = cls() if type_name == "std_msgs/msg/String" else _random(rng, ("msg", type_name), wire.message_class)
    data = serialize_message(msg)
    bad = [b"\x00\x00" + data[2:], b"\x00\x03" + data[2:], b"\x01\x01" + data[2:]]      # another encapsulation
    # a message's last bytes can be padding, never read: cut into its last read field instead
    bad += [d for d in _truncations(data) if len(d) < len(codec.encode(wire.view_of(msg))) - 7]
    strings = [o for o in range(4, len(data) - 3, 4) if struct.unpack_from("<I", data, o)[0] in
               {len(s.encode()) + 1 for s in _strings(msg)}]
    for o in strings[:3]:                              # a string's length past the end
        bad.append(data[:o] + struct.pack("<I", 2 ** 31) + data[o + 4:])
    assert bad
    for b in bad:
        with pytest.raises(wire.WireError):
            codec.decode(b)


def _strings(msg):
    out = []
    for name in type(msg).get_fields_and_field_types():
        v = getattr(msg, name)
        if isinstance(v, str):
            out.append(v)
        elif hasattr(v, "get_fields_and_field_types"):
            out += _strings(v)
    return out


def test_padding_is_where_a_string_leaves_an_aligned_field_unaligned():
    """Offsets counted after the 4-byte encapsulation header: count 0-4, sec 4-8, nanosec 8-12, frame_id ""
    (length 12-16, its NUL at 16), 3 bytes of padding before the child's length (20-24), "ab" and its NUL
    (24-27), 5 bytes of padding before the first double (32). A message without padding (a Point: three
    doubles) encodes to rclpy's bytes exactly."""
    from geometry_msgs.msg import Point, TransformStamped
    from tf2_msgs.msg import TFMessage

    ours = wire.encode_message(TFMessage(transforms=[TransformStamped(child_frame_id="ab")]))
    body = ours[4:]
    assert body[17:20] == b"\x00" * 3 and body[20:24] == (3).to_bytes(4, "little") and body[24:27] == b"ab\x00"
    assert body[27:32] == b"\x00" * 5 and len(body) == 32 + 7 * 8
    p = Point(x=1.5, y=-2.0, z=3.25)
    assert wire.encode_message(p) == serialize_message(p)


#: which node takes which topic over DDS, each node in a process of its own (the visualisation with the estimator
#: and the trajectory publisher among its peers)
TAKERS = {"plant": ("actuator_command",), "estimator": ("imu", "mocap", "lockstep"),
          "controller": ("odometry", "acceleration", "reference", "estimator_status"),
          "allocator": ("actuator_state", "jerk_command"), "trajectory": ("clock",),
          "viz": ("ground_truth", "actuator_state", "estimator_status", "odometry", "reference")}


def _bad_payloads(type_name: str) -> list[bytes]:
    """A truncated message, one with another encapsulation header, and (where it begins with a header, whose frame
    id is a string) one whose string length runs past its end."""
    good = wire.codec(type_name).encode(wire.codec(type_name).make())
    out = [good[:5], b"\x00\x00\x00\x00" + good[4:]]
    if wire.definition(type_name)[0][1] == ("msg", "std_msgs/msg/Header"):
        out.append(good[:12] + struct.pack("<I", 0x7FFFFFFF) + good[16:])
    return out


def test_every_node_drops_malformed_bytes_with_a_warning_and_keeps_running(tmp_path):
    """Bad bytes on every topic a node takes: each node says, per topic, that it dropped a malformed message,
    keeps running, and stops cleanly on SIGINT (exit 0, no traceback)."""
    import time

    import rclpy

    from graph import Procs
    from tiltrotor_ros.nodes.topics import RELIABLE, TOPICS

    procs = Procs(tmp_path)
    ctx = rclpy.Context()
    try:
        peers = ("-p", "graph.peers:=plant,estimator,controller,allocator,trajectory,viz")
        for name in TAKERS:
            procs.start(name, f"tiltrotor_ros.nodes.{name}", *peers)
        rclpy.init(context=ctx)
        node = rclpy.create_node("malformed_sender", context=ctx)
        keys = sorted({k for ks in TAKERS.values() for k in ks})
        pubs = {k: node.create_publisher(wire.message_class(TOPIC_TYPES[k]), TOPICS[k], RELIABLE) for k in keys}
        takers = {k: sum(k in ks for ks in TAKERS.values()) for k in keys}
        from rclpy.executors import SingleThreadedExecutor
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        deadline = time.monotonic() + 120.0
        while any(pubs[k].get_subscription_count() < takers[k] for k in keys):
            dead = {n: p.returncode for n, p in procs.procs.items() if p.poll() is not None}
            assert not dead, f"nodes ended before the test began: {dead}\n" + "\n".join(procs.log(n) for n in dead)
            assert time.monotonic() < deadline, {k: (pubs[k].get_subscription_count(), takers[k]) for k in keys}
            ex.spin_once(timeout_sec=0.05)
        for k in keys:
            for data in _bad_payloads(TOPIC_TYPES[k]):
                pubs[k].publish(data)

        def said(name, key):
            return f"{TOPICS[key]}: a malformed message dropped" in procs.log(name)

        deadline = time.monotonic() + 60.0
        while not all(said(n, k) for n, ks in TAKERS.items() for k in ks):
            assert time.monotonic() < deadline, {n: [k for k in ks if not said(n, k)] for n, ks in TAKERS.items()}
            ex.spin_once(timeout_sec=0.05)
        for name in TAKERS:
            assert procs.procs[name].poll() is None, f"{name} ended:\n{procs.log(name)}"
        for name in TAKERS:
            code = procs.stop(name)
            assert code == 0 and "Traceback" not in procs.log(name), f"{name} exit {code}:\n{procs.log(name)}"
        ex.shutdown()
        node.destroy_node()
    finally:
        procs.stop_all()
        rclpy.try_shutdown(context=ctx)
