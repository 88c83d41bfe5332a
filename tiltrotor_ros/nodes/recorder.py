"""Recorder node: every topic of the graph into an MCAP bag, from raw (serialized) subscriptions.

    python -m tiltrotor_ros.nodes.recorder --ros-args -p recorder.output:=bags/run1

Subscribes at once to the graph's own topics (nodes/topics.py TOPICS, before their publishers exist,
so no early message is lost to discovery) and to any other topic it discovers every
recorder.discovery_period (wall), all with raw=True: messages are stored as received (CDR), never
deserialised; the chunk in progress goes to the file every recorder.flush_period (wall), so a killed
recorder loses at most that much. A topic's channel is written on its first message, with the publishers' offered QoS.
Start-up handshake: once every topic of recorder.wait_for has a publisher and each publisher the graph
lists is matched by the recorder's subscription, the recorder announces itself on /graph/ready; the
publishers check their side (graph.await_readers: recorder), and a plant told to await them all
(graph.await_ready) starts only then, so no first message is lost to discovery. Log and publish times are the sim time
of the newest /clock (the plant's time; before the first /clock: 0), so a bag replays on the run's own
timeline (the /clock time is read from its 12 CDR bytes; no message is deserialised). Each channel's
metadata carries the publishers' offered QoS profiles. SIGINT/SIGTERM finish the file (with the
``rosbag2`` metadata record and a summary that MCAP validators accept, tiltrotor_ros/bagio/bag.py) and write
metadata.yaml; a recorder that is killed leaves the chunks written so far readable, and
``scripts/bag.sh repair BAG`` rewrites them into a complete bag (docs/bags.md).

    python -m tiltrotor_ros.nodes.recorder --viz --ros-args ...

runs the visualisation node (nodes/viz.py) in the same process and executor, fed with the bytes this node
takes (RecorderWithViz): the main job's layout. On SIGINT/SIGTERM the visualisation publishes its last frames
first, and the bag is finished once the recorder has them.
"""

from __future__ import annotations

import signal
import sys

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from tiltrotor_ros.bagio.bag import BagWriter, cdr_stamp_ns, message_class
from tiltrotor_ros.runtime.errors import ParameterError
from tiltrotor_ros.nodes.base import declare_params, load_params, make_executor, run_node, spin_until_quiet
from tiltrotor_ros.nodes.handshake import ReadyGate, names
from tiltrotor_ros.nodes.topics import READY_TOPIC, TOPIC_TYPES, TOPICS

NAME = "recorder"
#: not recorded: ROS infrastructure, and the start-up handshake (its announcements repeat on the wall clock,
#: so their number would differ between runs of the same seed)
_SKIP = {"/rosout", "/parameter_events", READY_TOPIC}

#: keep everything: depth large enough for a burst of a lockstep graph
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
#: /tf_static is published once, transient local (tf2's convention): the recorder takes its history too
STATIC_RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _qos_dict(q) -> dict:
    def dur(d):
        ns = d.nanoseconds if hasattr(d, "nanoseconds") else 0
        return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}

    return {"history": int(q.history), "depth": int(q.depth), "reliability": int(q.reliability),
            "durability": int(q.durability), "deadline": dur(q.deadline), "lifespan": dur(q.lifespan),
            "liveliness": int(q.liveliness), "liveliness_lease_duration": dur(q.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": bool(q.avoid_ros_namespace_conventions)}


class RecorderNode(Node):
    """The recorder (module docstring): every topic of the graph, and any other it discovers, into the MCAP bag
    at recorder.output, stored as received (CDR), stamped with the sim time of the newest /clock; it announces
    itself on /graph/ready once the topics of recorder.wait_for are matched. :meth:`tap` hands what it takes on
    to another node of its process."""

    def __init__(self, argv, bus=None):
        """``bus``: the LocalBus of a composed process (graph/compose.py, built after the other nodes): what its
        nodes publish and take over DDS is recorded from there (LocalBus.record), without a subscription of
        the recorder's own on those topics."""
        super().__init__(NAME)
        self._inside = frozenset(bus.published | bus.taken) if bus is not None else frozenset()
        params = declare_params(self, load_params(NAME, argv), ("recorder", "graph"))
        out = params["recorder.output"]
        if not out:
            raise ParameterError("no output directory; pass -p recorder.output:=<dir>", key="recorder.output")
        wait_for = names(params["recorder.wait_for"])
        unknown = [t for t in wait_for if t not in TOPICS.values()]
        if unknown:
            raise ParameterError(f"{', '.join(unknown)} is not a topic of the graph, which is all the recorder can "
                                 f"await; use some of {', '.join(TOPICS.values())}", key="recorder.wait_for")
        self.bag = BagWriter(out)
        try:
            self._set_up(params, wait_for)
            if bus is not None:
                bus.record = self._on_inside
        except BaseException:
            # stopped (or failed) while being set up: the bag is finished all the same, empty but valid
            self._finish_bag()
            raise
        self.get_logger().info(f"recording every topic into {self.bag.path}")

    def _set_up(self, params, wait_for):
        self.now_ns = 0
        self._subs = {}
        self._types = {}
        self._taps: dict[str, list] = {}             # topic -> callbacks of other nodes of this process
        for key, topic in TOPICS.items():          # the graph's own topics: subscribed before they exist
            if topic in self._inside:
                self._types[topic] = TOPIC_TYPES[key]
            else:
                self._subscribe(topic, TOPIC_TYPES[key])
        self.create_timer(params["recorder.discovery_period"], self._discover)
        self.create_timer(params["recorder.flush_period"], self.bag.flush)   # what a SIGKILL can lose
        self._discover()
        self.ready_gate = ReadyGate(self, params["graph.await_readers"],
                                    [self._subs[t] for t in wait_for if self._subs.get(t)])

    def _subscribe(self, topic, type_name):
        try:
            cls = message_class(type_name)
        except (ImportError, AttributeError, ValueError):
            self.get_logger().warn(f"cannot record {topic}: type {type_name} is not installed")
            self._subs[topic] = None
            return
        self._types[topic] = type_name
        clock = topic == TOPICS["clock"]
        qos = STATIC_RECORD_QOS if topic == TOPICS["tf_static"] else RECORD_QOS
        self._subs[topic] = self.create_subscription(
            cls, topic, lambda data, t=topic, c=clock: self._on_message(t, data, c), qos, raw=True)

    def _discover(self):
        for topic, types in self.get_topic_names_and_types():
            if topic not in self._subs and topic not in _SKIP and topic not in self._inside and len(types) == 1:
                self._subscribe(topic, types[0])

    def _on_inside(self, topic: str, data: bytes):
        """A message that a node of this process published or took (LocalBus.record)."""
        self._on_message(topic, data, topic == TOPICS["clock"])

    def _on_message(self, topic, data: bytes, is_clock: bool):
        if is_clock:
            self.now_ns = cdr_stamp_ns(data)
        if self.bag.closed:
            return
        if not self.bag.has_topic(topic):          # the channel is made with the publishers' offered QoS
            try:
                qos = [_qos_dict(i.qos_profile) for i in self.get_publishers_info_by_topic(topic)]
            except Exception:                      # the context is going down (a signal): no QoS to say
                qos = []
            self.bag.add_topic(topic, self._types[topic], qos)
        self.bag.write(topic, data, self.now_ns)
        for tap in self._taps.get(topic, ()):
            tap(data)

    def tap(self, topic: str, callback):
        """Hand every message taken on ``topic`` (a graph topic) to ``callback(bytes)`` too, after it is
        written; the subscription that takes them (for a start-up handshake's gate; None if the message comes
        from a node of this process)."""
        self._taps.setdefault(topic, []).append(callback)
        return self._subs.get(topic)

    def finish(self, executor, after=None) -> None:
        """Stopped: take what is still coming (base.spin_until_quiet), before the bag is finished."""
        spin_until_quiet(executor, lambda: self.bag.message_count, after=after)

    def _finish_bag(self):
        # no signal may cut the file short now (a second Ctrl-C, a supervisor's SIGTERM): they wait until the
        # process ends; only SIGKILL can still stop it, and then scripts/bag.sh repair finishes the bag
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        self.bag.close()

    def destroy_node(self):
        """Finish the bag (SIGINT and SIGTERM blocked from then on), say how many messages it holds, destroy the
        node."""
        self._finish_bag()
        # (a signal may have shut the context down already: rosout would refuse the line)
        print(f"[recorder] bag finished: {self.bag.message_count} messages in {self.bag.path}", file=sys.stderr,
              flush=True)
        return super().destroy_node()


class RecorderWithViz:
    """The recorder and the visualisation node (nodes/viz.py) in one process and executor; the visualisation's
    inputs are the recorder's takes (RecorderNode.tap). A signal stops the visualisation first (its last
    frames), then the recorder takes what is still coming (until quiet for 0.2 s, 2 s at most) and finishes the bag."""
    handles_signals = True

    def __init__(self, argv):
        from tiltrotor_ros.nodes.viz import VizNode

        self.recorder = RecorderNode(argv)
        try:
            self.viz = VizNode(argv, recorder=self.recorder)
        except BaseException:
            self.recorder.destroy_node()
            raise
        self.executor_ = make_executor()
        for node in (self.recorder, self.viz):
            self.executor_.add_node(node)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._on_signal)

    def _on_signal(self, signum, frame):
        self.viz.stop_signal = signum

    def run(self) -> int:
        """Spin both nodes until a signal or shutdown; then let the visualisation publish its last frames and the
        recorder take what is still coming. Returns 0."""
        while self.viz.stop_signal is None and rclpy.ok():
            self.executor_.spin_once(timeout_sec=0.1)
        if rclpy.ok():
            self.viz.finish(self.executor_)
            self.recorder.finish(self.executor_)
        return 0

    def destroy_node(self):
        """Destroy the visualisation node, then the recorder (which finishes the bag)."""
        self.viz.destroy_node()
        return self.recorder.destroy_node()


def main(argv=None) -> int:
    """Run the recorder as a process of its own, with the visualisation node in it when ``--viz`` comes before
    the ROS arguments; returns the exit code."""
    argv = list(sys.argv if argv is None else argv)
    if "--viz" in argv[1:argv.index("--ros-args") if "--ros-args" in argv else len(argv)]:
        argv.remove("--viz")
        return run_node(NAME, RecorderWithViz, argv)
    return run_node(NAME, RecorderNode, argv)


if __name__ == "__main__":
    sys.exit(main())
