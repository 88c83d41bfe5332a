"""Nodes composed into one process hand their topics on inside it (nodes/base.py LocalBus): the consumer there
has no DDS subscription on such a topic and gets the very bytes the publisher sent, from the spin loop and in
publish order, while the message still goes out over DDS to everyone else (the recorder). The whole graph's
recording is the same in either layout: test_determinism.py."""

import time

import numpy as np
import rclpy

from tiltrotor_msgs.msg import ActuatorState, BodyJerk, EstimatorStatus
from tiltrotor_ros.bagio import wire
from tiltrotor_ros.graph.compose import NUC_NODES
from tiltrotor_ros.nodes.allocator import AllocatorNode
from tiltrotor_ros.nodes.base import LocalBus, make_executor, ns_to_stamp
from tiltrotor_ros.nodes.controller import ControllerNode
from tiltrotor_ros.nodes.topics import RELIABLE, TOPICS, local_topics


def test_the_bus_topics_are_those_published_and_consumed_inside_the_process():
    assert local_topics(NUC_NODES) == {TOPICS[k] for k in ("odometry", "acceleration", "estimator_status",
                                                           "reference", "jerk_command")}
    assert local_topics(["controller", "allocator"]) == {TOPICS["jerk_command"]}
    # the estimator's consumer is not in the process: its topics go over DDS only
    assert local_topics(["estimator", "allocator"]) == frozenset()


def test_the_bus_delivers_in_publish_order_and_never_inside_a_publish():
    bus = LocalBus(["/a", "/b"])
    seen = []

    def on_a(msg):
        seen.append(("a", msg))
        if msg == 1:
            bus.post("/b", "from a")        # queued behind what was already posted
            assert seen[-1] == ("a", 1)     # not delivered inside this callback

    bus.subscribe("/a", on_a)
    bus.subscribe("/b", lambda m: seen.append(("b", m)))
    bus.subscribe("/b", lambda m: seen.append(("b2", m)))
    bus.post("/a", 1)
    bus.post("/a", 2)
    assert seen == []
    bus.deliver()
    assert seen == [("a", 1), ("a", 2), ("b", "from a"), ("b2", "from a")]
    assert bus.delivered == 4


def _stamped(msg, ns):
    """The wire view of ``msg`` stamped ``ns`` (what a node's subscription callback gets)."""
    ns_to_stamp(ns, msg.header.stamp)
    return wire.view_of(msg)


def test_composed_nodes_hand_a_topic_on_inside_the_process_and_still_publish_it():
    argv = ["compose", "--ros-args", "-p", "graph.peers:=controller,allocator"]
    rclpy.init(args=argv)
    try:
        bus = LocalBus(local_topics(["controller", "allocator"]), ["controller", "allocator"])
        ctl, alloc = ControllerNode(argv, bus=bus), AllocatorNode(argv, bus=bus)
        alone = ControllerNode(argv)                 # the same node in a process of its own
        jerk = TOPICS["jerk_command"]
        assert jerk not in {s.topic_name for s in alloc.subscriptions}
        assert TOPICS["actuator_state"] in {s.topic_name for s in alloc.subscriptions}
        assert jerk in {p.topic_name for p in ctl.publishers}
        # the handshake does not wait for a DDS subscription the consumer inside the process never makes
        assert ctl.ready_gate.consumers[jerk] == [] and alone.ready_gate.consumers[jerk] == ["allocator"]
        alone.destroy_node()

        outside = rclpy.create_node("outside")
        heard = []
        outside.create_subscription(BodyJerk, jerk, heard.append, RELIABLE)
        ex = make_executor()
        ex.add_node(outside)
        end = time.monotonic() + 10.0
        while ctl.pub_out.get_subscription_count() < 1 and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        assert ctl.pub_out.get_subscription_count() == 1

        stamp = 10_000_000
        w, _ = alloc.alloc.v.hover()
        alloc._on_state(_stamped(ActuatorState(rotor_speed=[float(x) for x in w]), stamp))
        # the estimator still initialises: the controller answers the tick with a zero wrench rate
        ctl._on_estimator_status(_stamped(EstimatorStatus(state=EstimatorStatus.STATE_INITIALIZING), stamp))
        assert ctl.answer.stamp == stamp
        assert alloc.answer.stamp != stamp                   # queued, not delivered inside the publish
        sent = ctl.answer._msgs[0]
        assert [m for _, m in bus._queue] == [sent] and bus._queue[0][1] is sent   # the very bytes it sent
        bus.deliver()
        assert alloc.answer.stamp == stamp
        command = wire.codec("tiltrotor_msgs/msg/ActuatorCommand").decode(alloc.answer._msgs[0])
        assert command.header.stamp == stamp and np.allclose(command.rotor_speed, w, atol=1.0)

        end = time.monotonic() + 10.0
        while not heard and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        assert [m.header.stamp.nanosec for m in heard] == [stamp]
        ex.shutdown()
        for node in (outside, ctl, alloc):
            node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_a_composed_node_is_still_a_node_of_the_graph():
    """Every node of a composed process has its own name and its DDS topics (the recorder's view)."""
    names = list(NUC_NODES)
    argv = ["compose", "--ros-args", "-p", "graph.peers:=" + ",".join(names)]
    rclpy.init(args=argv)
    try:
        from tiltrotor_ros.graph.compose import node_classes

        bus = LocalBus(local_topics(names), names)
        nodes = [cls(argv, bus=bus) for cls in node_classes(names)]
        assert [n.get_name() for n in nodes] == names
        published = {p.topic_name for n in nodes for p in n.publishers}
        assert bus.topics <= published                      # every bus topic is still published over DDS
        subscribed = {s.topic_name for n in nodes for s in n.subscriptions}
        assert not (bus.topics & subscribed)                # and taken from the bus, not from DDS, inside
        assert {TOPICS["imu"], TOPICS["mocap"], TOPICS["lockstep"], TOPICS["actuator_state"],
                TOPICS["clock"]} <= subscribed
        for n in nodes:
            n.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_a_composed_process_sends_its_answer_first_and_the_rest_after_the_chain():
    """In a composed process the urgent topic (the plant's answer) is published at once, inside the callback
    that makes it; every other DDS publish, on a bus topic or not, waits for the end of the bus's delivery and
    is then made in publish order."""
    from std_msgs.msg import String

    from tiltrotor_ros.nodes.base import BusNode

    rclpy.init(args=["bus_outbox"])
    try:
        bus = LocalBus(["/a"], ["n"], urgent=["/cmd"])
        node = BusNode("n", bus)
        pubs = {t: node.create_publisher(String, t, RELIABLE) for t in ("/a", "/s", "/cmd")}
        sent = []
        for t, p in pubs.items():
            getattr(p, "_pub", p).publish = lambda m, t=t: sent.append((t, m))   # the DDS publish itself

        def on_a(msg):
            pubs["/s"].publish("status")
            pubs["/cmd"].publish("answer")
            assert sent == [("/cmd", "answer")]          # out at once, before what was published earlier

        bus.subscribe("/a", on_a)
        pubs["/a"].publish("tick")
        assert sent == []
        bus.deliver()
        assert sent == [("/cmd", "answer"), ("/a", "tick"), ("/s", "status")]
        bus.deliver()
        assert len(sent) == 3                             # each publish made once
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_a_recorder_in_the_process_records_what_its_nodes_publish_and_take_once_each():
    """With a recorder among the process's nodes (the default layout) every graph topic its nodes publish is
    recorded when it goes out over DDS (the answer at once, the rest after the chain), every graph topic they
    take over DDS when it is taken, once even if two nodes take it; other topics are not; and the recorder
    learns which topics not to subscribe to itself."""
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    from tiltrotor_ros.nodes.base import BusNode

    rclpy.init(args=["bus_recorder"])
    try:
        odom, cmd, status = TOPICS["odometry"], TOPICS["actuator_command"], TOPICS["estimator_status"]
        bus = LocalBus([odom], ["a", "b", "recorder"], urgent=[cmd])
        recorded = []
        bus.record = lambda topic, data: recorded.append((topic, data))
        a, b = BusNode("a", bus), BusNode("b", bus)
        pubs = {t: a.create_publisher(String, t, RELIABLE) for t in (odom, cmd, status, "/not_of_the_graph")}
        for p in pubs.values():
            getattr(p, "_pub", p).publish = lambda m: None                        # no DDS here
        clock = [n.take(TOPICS["clock"], lambda v: None, RELIABLE) for n in (a, b)]
        assert bus.published == {odom, cmd, status} and bus.taken == {TOPICS["clock"]}
        pubs[odom].publish(b"odometry")
        pubs[status].publish(b"status")
        pubs[cmd].publish(b"command")
        pubs["/not_of_the_graph"].publish(b"x")
        # (padded with zeros to a multiple of 4 bytes, as a DDS reader gets a payload)
        assert recorded == [(cmd, b"command\0")]                               # the answer at once
        bus.deliver()
        assert recorded == [(cmd, b"command\0"), (odom, b"odometry"), (status, b"status\0\0")]
        tick = wire.codec("rosgraph_msgs/msg/Clock").encode(wire.view_of(Clock()))
        for sub in clock:
            sub.callback(tick)                                                   # what the executor calls
        assert recorded[3:] == [(TOPICS["clock"], tick)]
        for n in (a, b):
            n.destroy_node()
    finally:
        rclpy.try_shutdown()
