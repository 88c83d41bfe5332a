"""MCAP bags: written from serialized messages, read back by independent readers (mcap_ros2's decoder
and rosbags); a truncated file stays readable; the recorder node records a lockstep run."""

import shutil
import signal

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader

from graph import Procs
from tiltrotor_msgs.msg import ActuatorCommand
from tiltrotor_ros.bagio.bag import BagWriter, message_definition, read_records

QOS = [{"history": 1, "depth": 100, "reliability": 1, "durability": 2, "deadline": {"sec": 0, "nsec": 0},
        "lifespan": {"sec": 0, "nsec": 0}, "liveliness": 1, "liveliness_lease_duration": {"sec": 0, "nsec": 0},
        "avoid_ros_namespace_conventions": False}]


def sample_messages(n=50):
    rng = np.random.default_rng(0)
    out = []
    for k in range(n):
        c = ActuatorCommand()
        c.header.stamp.sec, c.header.stamp.nanosec = divmod(k * 10_000_000, 1_000_000_000)
        c.rotor_speed = rng.uniform(200, 1250, 12)
        c.tilt_angle = rng.uniform(-7, 7, 6)
        o = Odometry()
        o.pose.pose.position.x = float(k)
        o.pose.covariance[7] = 0.5
        out.append((k * 10_000_000, c, o))
    return out


def write_bag(directory, msgs, close=True):
    bag = BagWriter(directory, chunk_size=4096)
    bag.add_topic("/pixhawk/actuator_command", "tiltrotor_msgs/msg/ActuatorCommand", QOS)
    bag.add_topic("/nuc/odometry", "nav_msgs/msg/Odometry", QOS)
    for t, c, o in msgs:
        bag.write("/pixhawk/actuator_command", serialize_message(c), t)
        bag.write("/nuc/odometry", serialize_message(o), t)
    if close:
        bag.close()
    return bag


def test_definitions_are_complete_and_concatenated():
    text = message_definition("nav_msgs/msg/Odometry")
    names = [line for line in text.splitlines() if line.startswith("MSG: ")]
    assert "MSG: std_msgs/msg/Header" in names and "MSG: builtin_interfaces/msg/Time" in names
    assert "MSG: geometry_msgs/msg/TwistWithCovariance" in names and len(names) == len(set(names))
    with pytest.raises(FileNotFoundError, match="AMENT_PREFIX_PATH"):
        message_definition("no_such_msgs/msg/Thing")


def test_bag_round_trip_through_two_independent_readers(tmp_path):
    msgs = sample_messages()
    write_bag(tmp_path / "bag", msgs)
    path = tmp_path / "bag" / "bag.mcap"
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == "ros2"
        got = list(reader.iter_decoded_messages())
    assert len(got) == 100
    summary_channels = {c.topic: c for _, c, _, _ in [(s, c, m, d) for s, c, m, d in got]}
    ch = summary_channels["/pixhawk/actuator_command"]
    assert ch.message_encoding == "cdr" and "offered_qos_profiles" in ch.metadata
    cmds = [d for s, c, m, d in got if c.topic == "/pixhawk/actuator_command"]
    assert np.allclose([list(d.rotor_speed) for d in cmds], [list(c.rotor_speed) for _, c, _ in msgs])
    assert got[0][0].encoding == "ros2msg"
    # rosbags: reads the rosbag2 directory (metadata.yaml + mcap) with its own CDR decoder
    with AnyReader([tmp_path / "bag"]) as r:
        counts = {c.topic: c.msgcount for c in r.connections}
        assert counts == {"/pixhawk/actuator_command": 50, "/nuc/odometry": 50}
        xs = [r.deserialize(raw, conn.msgtype).pose.pose.position.x
              for conn, _, raw in r.messages() if conn.topic == "/nuc/odometry"]
    assert xs == [float(k) for k in range(50)]
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == 100 and meta["storage_identifier"] == "mcap"


def test_an_unfinished_bag_is_readable_up_to_its_last_chunk(tmp_path):
    bag = write_bag(tmp_path / "bag", sample_messages(200), close=False)
    bag._f.flush()                                     # what a killed process leaves on disk
    cut = tmp_path / "cut.mcap"
    shutil.copy(bag.path, cut)
    schemas, channels, msgs, complete = read_records(cut)
    assert not complete and 0 < len(msgs) <= 400        # the complete chunks, in order (no footer)
    assert {c.topic for c in channels.values()} == {"/pixhawk/actuator_command", "/nuc/odometry"}
    times = [m.log_time for m in msgs]
    assert times == sorted(times)
    bag.close()
    assert read_records(bag.path)[3] and len(read_records(bag.path)[2]) == 400
    # cut anywhere, even inside a record's length or a chunk's header fields (the mcap reader's own stream
    # failed there in struct): the messages read are a prefix of the file's, never a partial one
    full = bag.path.read_bytes()
    whole = [(m.channel_id, m.log_time, m.data) for m in read_records(bag.path)[2]]
    for n in range(len(full) // 2, len(full) // 2 + 1100, 7):
        cut.write_bytes(full[:n])
        got = [(m.channel_id, m.log_time, m.data) for m in read_records(cut)[2]]
        assert got == whole[:len(got)] and len(got) < len(whole)
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(ValueError, match="junk.mcap: not a readable MCAP"):
        read_records(tmp_path / "junk.mcap")


def test_an_existing_bag_is_never_overwritten(tmp_path):
    write_bag(tmp_path / "bag", sample_messages(3))
    before = (tmp_path / "bag" / "bag.mcap").read_bytes()
    with pytest.raises(FileExistsError, match="nothing was overwritten"):
        BagWriter(tmp_path / "bag")
    assert (tmp_path / "bag" / "bag.mcap").read_bytes() == before


AWAITED = ("/clock", "/pixhawk/imu", "/pixhawk/actuator_state", "/sim/ground_truth", "/vicon/omav/pose",
           "/sim/plant_status", "/pixhawk/actuator_command")


def _last_plant_status(path):
    with open(path, "rb") as f:
        return [d for _, _, _, d in make_reader(f, decoder_factories=[DecoderFactory()])
                .iter_decoded_messages(topics=["/sim/plant_status"])][-1]


def test_recorder_node_records_a_lockstep_run(tmp_path):
    procs = Procs(tmp_path)
    out = tmp_path / "run"
    try:
        # the start-up handshake: the recorder announces itself once it matched the publishers of the
        # topics it awaits, the commander and the plant once the recorder matched theirs; the plant waits
        rec = procs.start("recorder", "tiltrotor_ros.nodes.recorder", "-p", f"recorder.output:={out}",
                          "-p", f"recorder.wait_for:={','.join(AWAITED)}")
        procs.start("echo", "tiltrotor_ros.stand_ins.echo_commander", "-p", "graph.await_readers:=recorder")
        plant = procs.start("plant", "tiltrotor_ros.nodes.plant", "-p", "sim.duration:=1.0",
                            "-p", "graph.await_readers:=recorder", "-p", "graph.await_ready:=recorder,echo_commander",
                            "-p", "sim.lockstep_min_subscribers:=1")
        plant.wait(timeout=120)
        assert plant.returncode == 0, procs.log("plant")
        procs.stop("echo")
        rec.send_signal(signal.SIGTERM)
        rec.wait(timeout=30)
        assert rec.returncode == 0, procs.log("recorder")
    finally:
        procs.stop_all()
    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    # 1 s at 100 Hz: ticks 0, 0.01, ..., 1.0, none missing and none twice
    for topic in AWAITED:
        n = {"/vicon/omav/pose": 20, "/sim/plant_status": 11}.get(topic, 101)
        assert counts[topic] == n, (topic, counts[topic])
    with open(out / "run.mcap", "rb") as f:
        decoded = [(s.name, m.log_time, d) for s, c, m, d in
                   make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=["/pixhawk/imu"])]
    assert {name for name, _, _ in decoded} == {"sensor_msgs/msg/Imu"}
    # log time is sim time: each IMU sample is logged at the /clock of its own tick
    assert all(abs(t - (d.header.stamp.sec * 1_000_000_000 + d.header.stamp.nanosec)) <= 10_000_000
               for _, t, d in decoded)
    # the plant hovers: specific force ~ +g along body z in every recorded sample
    assert all(abs(d.linear_acceleration.z - 9.81) < 0.5 for _, _, d in decoded)


def test_a_recorder_killed_with_sigkill_leaves_a_bag_that_repair_completes(tmp_path, capsys):
    from io import BytesIO

    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    from tiltrotor_ros.tools.bag_tool import main as bag_main

    procs = Procs(tmp_path)
    out = tmp_path / "run"
    try:
        rec = procs.start("recorder", "tiltrotor_ros.nodes.recorder", "-p", f"recorder.output:={out}",
                          "-p", f"recorder.wait_for:={','.join(AWAITED)}")
        procs.start("echo", "tiltrotor_ros.stand_ins.echo_commander", "-p", "graph.await_readers:=recorder")
        plant = procs.start("plant", "tiltrotor_ros.nodes.plant", "-p", "sim.duration:=4.0",
                            "-p", "graph.await_readers:=recorder", "-p", "graph.await_ready:=recorder,echo_commander",
                            "-p", "sim.lockstep_min_subscribers:=1")
        plant.wait(timeout=120)
        assert plant.returncode == 0, procs.log("plant")
        rec.send_signal(signal.SIGKILL)
        rec.wait(timeout=30)
    finally:
        procs.stop_all()
    assert not (out / "metadata.yaml").exists()
    killed = (out / "run.mcap").read_bytes()
    # what mcap's own streaming reader gets out of it before it stops (no footer)
    streamed, old_topic = [], {}
    # the cut can fall anywhere in a record: any error the reader gives ends it
    with pytest.raises(Exception):  # noqa: B017
        for r in StreamReader(BytesIO(killed)).records:
            if isinstance(r, Channel):
                old_topic[r.id] = r.topic
            elif isinstance(r, Message):
                streamed.append((r.channel_id, r.log_time, r.sequence, r.data))
    assert len(streamed) > 500                         # 4 s at 100 Hz, ~7 topics: some chunks reached the file
    assert bag_main(["repair", str(out)]) == 0
    report = capsys.readouterr().out
    assert f"recovered {len(streamed)} messages" in report, report
    assert (out / "run.mcap.truncated").read_bytes() == killed
    with open(out / "run.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert len(summary.chunk_indexes) > 0 and summary.statistics.message_count == len(streamed)
        topic_of = {c.id: c.topic for c in summary.channels.values()}
        got = sorted((topic_of[m.channel_id], m.log_time, m.sequence, m.data) for _, _, m in reader.iter_messages())
    assert got == sorted((old_topic[c], t, q, d) for c, t, q, d in streamed)     # bit-identical, none lost
    with AnyReader([out]) as r:
        assert sum(1 for _ in r.messages()) == len(streamed)


def test_recorder_refuses_to_await_a_topic_it_cannot_know(tmp_path):
    procs = Procs(tmp_path)
    try:
        rec = procs.start("recorder", "tiltrotor_ros.nodes.recorder", "-p", f"recorder.output:={tmp_path / 'bag'}",
                          "-p", "recorder.wait_for:=/pixhawk/imu,/nuc/odometryy")
        assert rec.wait(timeout=60) == 2
    finally:
        procs.stop_all()
    log = procs.log("recorder")
    assert "recorder.wait_for" in log and "/nuc/odometryy is not a topic of the graph" in log
    assert not (tmp_path / "bag").exists()                # refused before a file was made
