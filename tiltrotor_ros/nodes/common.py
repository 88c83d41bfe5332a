"""What every node shares: parameters from the schema, the main() pattern, stamps and topic names."""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
from typing import Callable, Iterable

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.clock import Clock, ClockType
from rclpy.signals import SignalHandlerOptions
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from tiltrotor_ros.core import params as P
from tiltrotor_ros.errors import ParameterError
from tiltrotor_ros.rosenv import use_dds_profile

# The one documented list of topic names (README.md "Topics").
TOPICS = {
    "clock": "/clock",
    "imu": "/pixhawk/imu",
    "mocap": "/vicon/omav/pose",
    "actuator_state": "/pixhawk/actuator_state",
    "actuator_command": "/pixhawk/actuator_command",
    "ground_truth": "/sim/ground_truth",
    "ground_truth_accel": "/sim/ground_truth_acceleration",
    "imu_bias": "/sim/imu_bias",
    "plant_status": "/sim/plant_status",
    "failsafe": "/sim/failsafe",
    "odometry": "/nuc/odometry",
    "acceleration": "/nuc/acceleration",
    "estimator_status": "/nuc/estimator_status",
    "reference": "/nuc/reference",
    "jerk_command": "/nuc/jerk_command",
    "controller_status": "/nuc/controller_status",
    "allocation_status": "/nuc/allocation_status",
}

#: Message type of each topic of the graph (the recorder subscribes to these at once, before their
#: publishers exist, so that no early message is lost to discovery).
TOPIC_TYPES = {
    "clock": "rosgraph_msgs/msg/Clock", "imu": "sensor_msgs/msg/Imu", "mocap": "geometry_msgs/msg/PoseStamped",
    "actuator_state": "tiltrotor_msgs/msg/ActuatorState", "actuator_command": "tiltrotor_msgs/msg/ActuatorCommand",
    "ground_truth": "nav_msgs/msg/Odometry", "ground_truth_accel": "tiltrotor_msgs/msg/AccelerationEstimate",
    "imu_bias": "sensor_msgs/msg/Imu", "plant_status": "tiltrotor_msgs/msg/PlantStatus",
    "failsafe": "tiltrotor_msgs/msg/FailsafeEvent",
    "odometry": "nav_msgs/msg/Odometry", "acceleration": "tiltrotor_msgs/msg/AccelerationEstimate",
    "estimator_status": "tiltrotor_msgs/msg/EstimatorStatus", "reference": "tiltrotor_msgs/msg/FullStateReference",
    "jerk_command": "tiltrotor_msgs/msg/BodyJerk", "controller_status": "tiltrotor_msgs/msg/ControllerStatus",
    "allocation_status": "tiltrotor_msgs/msg/AllocationStatus",
}

#: Which nodes of the graph subscribe to which topic (besides a recorder, which takes every topic). A node's
#: start-up handshake waits for those of them that are among its graph.peers (ReadyGate).
CONSUMERS = {
    "imu": ("estimator",), "mocap": ("estimator",), "actuator_state": ("allocator",), "clock": ("trajectory",),
    "odometry": ("controller",), "acceleration": ("controller",), "estimator_status": ("controller",),
    "reference": ("controller",), "jerk_command": ("allocator",), "actuator_command": ("plant",),
}

#: Reliable, volatile, depth 100: nothing is lost between processes on one machine in lockstep.
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


#: The start-up handshake: each node announces its name here once it is ready (see ReadyGate). Transient
#: local, so an announcement made before the plant's subscription matched still reaches it.
READY_TOPIC = "/graph/ready"
READY_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)


def names(csv: str) -> list[str]:
    """The items of a comma-separated parameter."""
    return [n.strip() for n in csv.split(",") if n.strip()]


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
    is lost to the consumer that its writer has not matched yet."""

    def __init__(self, node: Node, await_readers: str, subscriptions=(), announce=True, period=0.05,
                 warn_after=10.0, announce_period=0.5, peers=None):
        self.node = node
        self._announce_period = announce_period
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._since = self._steady.now()
        self._warn_after = warn_after
        self.readers = names(await_readers)
        if peers is None:
            peers = node.get_parameter("graph.peers").value if node.has_parameter("graph.peers") else ""
        peers = set(names(peers)) - {node.get_name()}
        self.consumers = {TOPICS[k]: [n for n in c if n in peers] for k, c in CONSUMERS.items()}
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
                    if n not in listed]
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
        if self.ready:
            return True
        pending = self.pending()
        if pending:
            if (self._steady.now() - self._since).nanoseconds * 1e-9 > self._warn_after:
                self.node.get_logger().warn("not ready yet (graph.await_readers, recorder.wait_for): "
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


def params_files_from_argv(argv: Iterable[str]) -> list[str]:
    """The ``--params-file`` arguments inside ``--ros-args`` sections of ``argv``."""
    files, in_ros, it = [], False, iter(argv)
    for a in it:
        if a == "--ros-args":
            in_ros = True
        elif a == "--":
            in_ros = False
        elif in_ros and a == "--params-file":
            files.append(next(it, ""))
    return files


def load_params(node_name: str, argv: Iterable[str]) -> P.Params:
    """Defaults plus every --params-file of the command line, validated (ParameterError on a problem)."""
    return P.load(extra_files=[f for f in params_files_from_argv(argv)], node_name=node_name)


def _descriptor(key: str) -> ParameterDescriptor:
    spec = P.SCHEMA[key]
    d = ParameterDescriptor(description=spec.description + (f" [{spec.unit}]" if spec.unit else ""),
                            additional_constraints=spec.allowed(), read_only=True)
    if spec.size is None and spec.kind is float and spec.lo is not None and spec.hi is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.lo), to_value=float(spec.hi))]
    if spec.size is None and spec.kind is int and spec.lo is not None and spec.hi is not None \
            and spec.hi <= 2 ** 31:
        d.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=1)]
    return d


def declare_params(node: Node, params: P.Params, sections: Iterable[str]) -> P.Params:
    """Declare the keys of ``sections`` as read-only ROS parameters (description, range) with the
    validated values; apply command-line ``-p`` overrides, re-validated. Returns the final Params."""
    changed = {}
    for key in P.SCHEMA:
        if key.split(".")[0] not in sections:
            continue
        value = params[key]
        default = list(value) if isinstance(value, tuple) else value
        try:
            got = node.declare_parameter(key, default, _descriptor(key)).value
        except Exception as exc:  # rclpy raises several types for a bad override
            raise ParameterError(f"command-line override refused by ROS: {exc}", key=key) from None
        got = tuple(got) if isinstance(value, tuple) else got
        if got != value:
            changed[key] = got
    return params.with_overrides(changed, source="--ros-args -p") if changed else params


def ns_to_stamp(ns: int, stamp) -> None:
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)


def stamp_to_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def make_executor(context=None):
    """The executor of every node process: rclpy's EventsExecutor (an event queue in C++, in the pinned
    rclpy since 7.1.4). Measured here it costs about a fifth of the SingleThreadedExecutor's CPU per
    message, which rebuilds its wait set on every spin. No callback of this project is a coroutine (those
    were fixed in it only in 7.1.11)."""
    from rclpy.experimental import EventsExecutor

    return EventsExecutor(context=context if context is not None else rclpy.get_default_context())


def run_node(name: str, make: Callable[[list[str]], "Node"], argv=None) -> int:
    """The main() of every node: :func:`run_nodes` with one node."""
    return run_nodes(name, [make], argv)


def run_nodes(name: str, makes: list, argv=None) -> int:
    """The main() of a node process: check the environment (LOCALHOST, the run's domain), init, construct
    each node (which loads and validates its parameters), run, clean shutdown. ``make(argv)`` builds a
    node; a single node with ``run()`` is driven by it (its return value is the exit code), else every
    node spins in one executor (several: a composed process, graph/compose.py).
    Exit codes: 0 done or interrupted, 2 bad parameters or no ROS_DOMAIN_ID, run()'s own codes."""
    argv = list(sys.argv if argv is None else argv)
    # The hard rule: discovery stays on this machine, on the run's own domain. A node is one process of
    # a graph, so it must not pick a domain of its own: it needs the one its run reserved.
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    use_dds_profile()
    if not os.environ.get("ROS_DOMAIN_ID"):
        print(f"{name}: ROS_DOMAIN_ID is not set; start nodes from a shell that sourced scripts/env.sh "
              "(it reserves a domain for the run), or set ROS_DOMAIN_ID yourself", file=sys.stderr, flush=True)
        return 2
    # a supervisor about to kill a node that does not stop asks it for its Python stacks first
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    # a node that handles SIGINT / SIGTERM itself (the plant: it ends its loop and delivers its last
    # messages) gets no rclpy handlers, which would shut the context down at once
    own = len(makes) == 1 and getattr(makes[0], "handles_signals", False)
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO if own else SignalHandlerOptions.ALL)
    nodes = []
    executor = None
    code = 0
    try:
        for make in makes:
            nodes.append(make(argv))
        if len(nodes) == 1 and hasattr(nodes[0], "run"):
            code = nodes[0].run()
        else:
            executor = make_executor()
            for node in nodes:
                executor.add_node(node)
            # not executor.spin(): the EventsExecutor's spin() does not return when a signal shuts the
            # context down (rclpy 7.1.6); spin_once does, within its timeout
            while rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
    except ParameterError as exc:
        print(f"{name}: {exc}", file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    except Exception:
        # a signal shut the context down between a check and a call (e.g. RCLError "context is not
        # valid" from a publish): an interrupted node, not a failure; anything else is a real error
        if rclpy.ok():
            raise
        code = 0
    finally:
        # executors first: one collected after rclpy's shutdown raises InvalidHandle in __del__
        for ex in (executor, *(getattr(node, "executor_", None) for node in nodes)):
            if ex is not None:
                ex.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
