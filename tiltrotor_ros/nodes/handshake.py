"""The start-up handshake of a node (ReadyGate): it announces itself on /graph/ready once its publishers and
subscriptions have matched what the graph needs, so that no first message is lost to discovery."""

from __future__ import annotations

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import String

from tiltrotor_ros.runtime.errors import ParameterError
from tiltrotor_ros.nodes.topics import CONSUMERS, READY_QOS, READY_TOPIC, TOPICS


def names(csv: str) -> list[str]:
    """The items of a comma-separated parameter."""
    return [n.strip() for n in csv.split(",") if n.strip()]


def parse_topic_readers(csv: str) -> dict[str, list[str]]:
    """{topic: [node, ...]} of graph.await_topic_readers ("node@/topic,..."); ParameterError for an entry
    that is not a node name, an @ and a topic of the graph."""
    out: dict[str, list[str]] = {}
    graph = set(TOPICS.values())
    for entry in names(csv):
        node, _, topic = entry.partition("@")
        if not node or topic not in graph:
            raise ParameterError(f"{entry!r}: each entry is node@topic with a topic of the graph (one of "
                                 f"{', '.join(sorted(graph))})", key="graph.await_topic_readers")
        out.setdefault(topic, []).append(node)
    return out


class ReadyGate:
    """Start-up handshake of one node, from its own endpoints' point of view.

    DDS discovery is asymmetric: a subscription may already list a publisher whose writer has not matched
    it, and a reliable, volatile writer sends only to readers it has matched (a reader drops data from
    writers it has not matched). So each side checks its own matches. The node is ready when, for every
    graph topic it publishes, each node of ``await_readers`` has a subscription on the topic and every
    subscription the graph lists is matched by the publisher; and, for each of ``subscriptions``, the topic
    has a publisher and every listed publisher is matched by the subscription. Then it publishes its name
    on /graph/ready (if ``announce``), and again every ``announce_period`` s for the rest of its life.
    ``check()`` is polled by a steady timer (sim time may not run yet).

    ``peers`` (default: the node's parameter graph.peers) names the graph's nodes: for each topic this
    node publishes, those of them that consume it (CONSUMERS) must have a subscription on it too, matched
    by the publisher. A node can otherwise announce itself before a consumer exists, and its first message
    is lost to the consumer that its writer has not matched yet. ``topic_readers`` (default: the node's
    parameter graph.await_topic_readers, "node@/topic,...") adds readers of single topics the same way: the
    listener of the tool that started the graph (graph/run.py), which needs every message of a few topics."""

    def __init__(self, node: Node, await_readers: str, subscriptions=(), announce=True, period=0.05,
                 warn_after=10.0, announce_period=0.5, peers=None, topic_readers=None):
        self.node = node
        self._announce_period = announce_period
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._since = self._steady.now()
        self._warn_after = warn_after
        self.readers = names(await_readers)
        key = "graph.recorder_mates"
        self.recorder_mates = set(names(node.get_parameter(key).value if node.has_parameter(key) else ""))
        if peers is None:
            peers = node.get_parameter("graph.peers").value if node.has_parameter("graph.peers") else ""
        peers = set(names(peers)) - {node.get_name()}
        # a consumer fed by the recorder's subscriptions (nodes/recorder.py --viz) is awaited as the recorder
        key = "graph.recorder_feeds"
        peers -= set(names(node.get_parameter(key).value if node.has_parameter(key) else ""))
        # a consumer in this node's own process takes a bus topic from there, not over DDS (base.LocalBus)
        bus = getattr(node, "bus", None)
        inside = bus.nodes if bus is not None else frozenset()
        if bus is not None and bus.records:     # and a recorder in it records what this node publishes there
            self.readers = [n for n in self.readers if n != "recorder"]
        self.consumers = {TOPICS[k]: [n for n in c if n in peers and not (n in inside and TOPICS[k] in bus.topics)]
                          for k, c in CONSUMERS.items()}
        if topic_readers is None:
            key = "graph.await_topic_readers"
            topic_readers = node.get_parameter(key).value if node.has_parameter(key) else ""
        for topic, readers in parse_topic_readers(topic_readers).items():
            self.consumers[topic] = [*self.consumers.get(topic, []), *readers]
        self.subscriptions = list(subscriptions)
        self.ready = False
        self._pub = node.create_publisher(String, READY_TOPIC, READY_QOS) if announce else None
        self._timer = node.create_timer(period, self.check, clock=self._steady)

    def pending(self) -> list[str]:
        """What the node still waits for, one line each (empty: ready)."""
        out = []
        graph = set(TOPICS.values())
        for pub in self.node.publishers:
            topic = pub.topic_name
            if topic not in graph:
                continue
            infos = self.node.get_subscriptions_info_by_topic(topic)
            listed = {i.node_name for i in infos}
            out += [f"{n} has no subscription on {topic} yet" for n in self.readers + self.consumers.get(topic, [])
                    if n not in listed and not (n == "recorder" and listed & self.recorder_mates)]
            matched = pub.get_subscription_count()
            if matched < len(infos):
                out.append(f"{topic}: {matched} of {len(infos)} subscription(s) matched by this publisher")
        for sub in self.subscriptions:
            topic = sub.topic_name
            infos = self.node.get_publishers_info_by_topic(topic)
            matched = sub.get_publisher_count()
            if not infos:
                out.append(f"no publisher on {topic} yet")
            elif matched < len(infos):
                out.append(f"{topic}: {matched} of {len(infos)} publisher(s) matched by this subscription")
        return out

    def check(self) -> bool:
        """Whether the node is ready; the first time it is, stop polling and start announcing (if ``announce``).
        While not, warn (throttled) what it waits for once ``warn_after`` s have passed."""
        if self.ready:
            return True
        pending = self.pending()
        if pending:
            if (self._steady.now() - self._since).nanoseconds * 1e-9 > self._warn_after:
                self.node.get_logger().warn("not ready yet (graph.await_readers, graph.await_topic_readers, "
                                            "recorder.wait_for): "
                                            + "; ".join(pending), throttle_duration_sec=self._warn_after)
            return False
        self.ready = True
        self._timer.cancel()
        if self._pub is not None:
            self._announce()
            # and again every announce_period: a transient-local sample can still be lost to asymmetric
            # discovery (seen here: a plant that matched late never received one node's first announcement)
            self.node.create_timer(self._announce_period, self._announce, clock=self._steady)
            self.node.get_logger().info(f"ready: announced on {READY_TOPIC}")
        return True

    def _announce(self):
        self._pub.publish(String(data=self.node.get_name()))
