"""The start-up handshake's readers of single topics (nodes/handshake.py, graph.await_topic_readers): a publisher
that is told a listener needs a topic announces itself only once that listener's subscription exists and is
matched by its writer. Without it the listener of a run (graph/run.py) could miss a NUC node's first ticks: a
reliable, volatile writer sends nothing to a reader it has not matched yet."""

import time

import pytest
import rclpy
from rclpy.node import Node

from tiltrotor_msgs.msg import BodyJerk
from tiltrotor_ros.runtime.errors import ParameterError
from tiltrotor_ros.graph.run import LISTENER, listener_readers
from tiltrotor_ros.nodes.base import make_executor
from tiltrotor_ros.nodes.controller import ControllerNode
from tiltrotor_ros.nodes.handshake import parse_topic_readers
from tiltrotor_ros.nodes.topics import RELIABLE, TOPICS


def test_topic_readers_are_parsed_and_a_bad_entry_names_the_parameter():
    assert parse_topic_readers("") == {}
    assert parse_topic_readers(" a@/nuc/reference, b@/nuc/reference ,a@/clock") == {
        "/nuc/reference": ["a", "b"], "/clock": ["a"]}
    for bad in ("a", "a@", "@/clock", "a@/not/a/graph/topic"):
        with pytest.raises(ParameterError, match="graph.await_topic_readers"):
            parse_topic_readers(bad)
    # what run_graph hands every node: its listener on each topic it takes, and the readers on the other host
    got = parse_topic_readers(listener_readers(["/nuc/reference", "/sim/plant_status"], {"/clock": ["far"]}))
    assert got["/nuc/reference"] == [LISTENER] and got["/clock"] == ["far"]
    assert got["/sim/plant_status"] == [LISTENER]                  # taken always, and named once
    assert set(got) == {"/sim/plant_status", "/nuc/reference", "/clock"}


def _spin_until(ex, cond, timeout=15.0):
    end = time.monotonic() + timeout
    while not cond() and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    return cond()


def test_a_publisher_announces_itself_only_once_the_named_listener_has_matched_it():
    jerk = TOPICS["jerk_command"]
    argv = ["controller", "--ros-args", "-p", f"graph.await_topic_readers:=late_listener@{jerk}"]
    rclpy.init(args=argv)
    try:
        ctl = ControllerNode(argv)
        ex = make_executor()
        ex.add_node(ctl)
        # the controller has nothing else to wait for (no await_readers, no peers): only the named listener
        assert not _spin_until(ex, lambda: ctl.ready_gate.ready, timeout=1.0)
        assert ctl.ready_gate.pending() == [f"late_listener has no subscription on {jerk} yet"]
        late = Node("late_listener")
        late.create_subscription(BodyJerk, jerk, lambda m: None, RELIABLE)
        ex.add_node(late)
        assert _spin_until(ex, lambda: ctl.ready_gate.ready), ctl.ready_gate.pending()
        pub = next(p for p in ctl.publishers if p.topic_name == jerk)
        assert pub.get_subscription_count() >= 1                   # its writer matched the listener's reader
        ex.shutdown()
        late.destroy_node()
        ctl.destroy_node()
    finally:
        rclpy.shutdown()
