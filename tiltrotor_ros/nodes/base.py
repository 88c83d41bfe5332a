"""What every node process shares: parameters from the schema (declared read-only, validated), stamps,
the executor, and the main() of a node process (run_node, run_nodes)."""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
import time
from collections import deque
from typing import Callable, Iterable

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rclpy.signals import SignalHandlerOptions

from tiltrotor_ros.bagio import wire
from tiltrotor_ros.core import params as P
from tiltrotor_ros.runtime.errors import ParameterError
from tiltrotor_ros.nodes.topics import TOPIC_TYPE
from tiltrotor_ros.runtime.rosenv import apply_discovery


def load_params(node_name: str, argv: Iterable[str]) -> P.Params:
    """Defaults plus every --params-file of the command line, validated (ParameterError on a problem)."""
    return P.load(extra_files=P.files_from_argv(argv), node_name=node_name)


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
    """Set ``stamp`` (a builtin_interfaces/Time) to the time ``ns`` (ns)."""
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)


def stamp_to_ns(stamp) -> int:
    """The time of ``stamp`` (a builtin_interfaces/Time) in ns."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class Answer:
    """The messages a node published in answer to its newest tick (by stamp, ns), kept so that a tick the
    plant sends again (lockstep without the start-up handshake: sim.lockstep_resend_after) gets the same
    messages again while the node's state and counters never see the copy."""

    def __init__(self, *publishers):
        self._pubs = publishers
        self.stamp: int | None = None
        self._msgs: tuple | None = None

    def repeat(self, stamp: int) -> bool:
        """Publish the kept answer again if ``stamp`` is its tick's; whether it did."""
        if self._msgs is None or stamp != self.stamp:
            return False
        self._publish()
        return True

    def send(self, stamp: int, *msgs) -> None:
        """Publish ``msgs`` (one per publisher, in order; None: nothing on that one) as the answer to the
        tick ``stamp``, and keep them."""
        self.stamp, self._msgs = stamp, msgs
        self._publish()

    def _publish(self):
        for pub, msg in zip(self._pubs, self._msgs):
            if msg is not None:
                pub.publish(msg)


def take(node: Node, topic: str, callback, qos, type_name: str | None = None, record=None):
    """A raw subscription of ``node`` on ``topic`` (of the graph's type for it, or ``type_name``) whose
    ``callback`` gets each message as its wire-layer view (tiltrotor_ros/bagio/wire.py); malformed bytes are dropped,
    counted and warned about (wire.guard). ``record(topic, bytes)`` gets every message first."""
    type_name = type_name or TOPIC_TYPE[topic]
    decode = wire.guard(node, topic, type_name, callback)
    if record is not None:
        def on_bytes(data):
            record(topic, data)
            decode(data)
    return Node.create_subscription(node, wire.message_class(type_name), topic,
                                    decode if record is None else on_bytes, qos, raw=True)


class FramePackers(dict):
    """The wire packers (wire.Packer) of one message type and set of fields, one per header frame id: a node
    that copies the frame of its input into its output keeps the input's frame, whatever it is."""

    def __init__(self, type_name: str, *paths: str, **fixed):
        super().__init__()
        self._codec, self._paths, self._fixed = wire.codec(type_name), paths, fixed

    def __missing__(self, frame_id: str):
        packer = self[frame_id] = self._codec.packer(*self._paths, header__frame_id=frame_id, **self._fixed).pack
        return packer


class LocalBus:
    """The messages that nodes composed into one process (graph/compose.py) hand on to each other there.

    On a bus topic (``topics``: published by one node of the process and consumed by another,
    topics.local_topics) a publish goes out over DDS as always, for the recorder and every other process,
    and is queued for the subscribers inside the process, which have no DDS subscription on it: they get the
    very bytes that went out, decoded by the wire layer as a DDS subscription would (so the consumer sees the
    same values in either layout), without DDS taking and copying them, in the order they were published.
    :meth:`deliver` runs the queued callbacks from the spin loop (run_nodes), after each executor callback,
    never inside another node's callback. A publisher outside the process on a bus topic is not heard in it:
    run such a graph with each node in its own process (--nuc-process per-node).

    Publishing over DDS waits too: every publish of the process, except on the ``urgent`` topics (the answer
    another process waits for: the actuator command the plant's lockstep tick waits for; a bus topic is never
    urgent, its consumer is inside), is kept in an outbox
    and made once the in-process chain has run, at the end of :meth:`deliver`, in publish order. The answer
    then goes out as soon as it exists, and the rest (odometry, statuses, the reference, ...: a DDS publish
    costs tens of microseconds each) is published while the plant steps, instead of before the answer."""

    def __init__(self, topics: Iterable[str], nodes: Iterable[str] = (), urgent: Iterable[str] = ()):
        self.topics = frozenset(topics)
        self.nodes = frozenset(nodes)        # the names of the nodes in the process
        self.urgent = frozenset(urgent)
        self._subs: dict[str, list] = {t: [] for t in self.topics}
        self._queue: deque = deque()
        self._outbox: list = []
        self.delivered = 0
        # A recorder in the process (nodes/recorder.py RecorderNode with a bus) records what the process's nodes
        # publish and take from here: ``record(topic, bytes)``, set by the recorder; ``published`` and
        # ``taken`` are the graph topics they publish and take over DDS, which it then does not subscribe to.
        self.records = "recorder" in self.nodes
        self.record: Callable[[str, bytes], None] | None = None
        self.published: set[str] = set()
        self.taken: set[str] = set()

    def record_taken(self, topic: str, data: bytes) -> None:
        """Have the process's recorder, once it is set, record ``data``: the bytes a node here took on ``topic``."""
        if self.record is not None:
            self.record(topic, data)

    def _record(self, pub, msg) -> None:
        if self.record is not None and pub.topic_name in self.published:      # graph topics only
            data = msg if isinstance(msg, bytes) else serialize_message(msg)
            # as a DDS reader gets it: the serialized payload padded with zeros to a multiple of 4 bytes
            self.record(pub.topic_name, data + bytes(-len(data) % 4))

    def subscribe(self, topic: str, callback) -> None:
        """Have ``callback`` get every message posted on the bus topic ``topic`` (KeyError for another topic)."""
        self._subs[topic].append(callback)

    def post(self, topic: str, msg) -> None:
        """Queue ``msg`` for every subscriber of the bus topic ``topic``; :meth:`deliver` runs them."""
        for callback in self._subs[topic]:
            self._queue.append((callback, msg))

    def defer(self, pub, msg) -> None:
        """Publish ``msg`` on ``pub`` (over DDS) at the end of the next :meth:`deliver`."""
        self._outbox.append((pub, msg))

    def deliver(self) -> None:
        """Run every queued callback, in order, also those queued by the callbacks it runs; then make the
        publishes they (and the executor's callback before) deferred, in order."""
        queue = self._queue
        while queue:
            callback, msg = queue.popleft()
            self.delivered += 1
            callback(msg)
        if self._outbox:
            outbox, self._outbox = self._outbox, []
            for pub, msg in outbox:
                pub.publish(msg)
                if self.records:
                    self._record(pub, msg)


class _DeferredPublisher:
    """A publisher of a composed process (LocalBus): its DDS publishes wait for the end of the bus's delivery."""

    def __init__(self, pub, bus: LocalBus):
        self._pub, self._bus, self._topic = pub, bus, pub.topic_name

    def publish(self, msg) -> None:
        self._bus.defer(self._pub, msg)

    def __getattr__(self, name):
        return getattr(self._pub, name)


class _RecordedPublisher(_DeferredPublisher):
    """An urgent publisher of a composed process with a recorder: publishes at once, then has it recorded."""

    def publish(self, msg) -> None:
        self._pub.publish(msg)
        self._bus._record(self._pub, msg)


class _BusPublisher(_DeferredPublisher):
    """A publisher on a bus topic: queues the message for the process's subscribers, and its DDS publish."""

    def publish(self, msg) -> None:
        self._bus.post(self._topic, msg)
        self._bus.defer(self._pub, msg)


class BusNode(Node):
    """A node that can be composed with others into one process: on the topics of its ``bus`` (LocalBus;
    None: a process of its own) its publishers also hand their bytes on inside the process and its
    subscriptions (:meth:`take`) take them from there, not from DDS; its DDS publishes, but for the bus's
    urgent topics, wait for the end of the bus's delivery."""

    bus: LocalBus | None = None

    def __init__(self, name: str, bus: LocalBus | None = None, **kwargs):
        self.bus = bus
        super().__init__(name, **kwargs)

    def create_publisher(self, msg_type, topic, qos_profile, **kwargs):
        """Node.create_publisher; with a bus, the publisher also hands its messages on inside the process on a bus
        topic, publishes at once on an urgent one (recorded by a recorder in the process), and otherwise makes
        its DDS publishes at the end of the bus's delivery."""
        pub = super().create_publisher(msg_type, topic, qos_profile, **kwargs)
        bus = self.bus
        if bus is None:
            return pub
        if topic in TOPIC_TYPE:
            bus.published.add(topic)
        if topic in bus.topics:
            return _BusPublisher(pub, bus)
        if topic in bus.urgent:
            return _RecordedPublisher(pub, bus) if bus.records else pub
        return _DeferredPublisher(pub, bus)

    def take(self, topic: str, callback, qos, type_name: str | None = None):
        """:func:`take`, or on a bus topic the bytes handed on inside the process, decoded the same way."""
        bus = self.bus
        if bus is not None and topic in bus.topics:
            type_name = type_name or TOPIC_TYPE[topic]
            bus.subscribe(topic, wire.guard(self, topic, type_name, callback))
            return None
        if bus is None or not bus.records or topic not in TOPIC_TYPE:
            return take(self, topic, callback, qos, type_name)
        # a recorder in the process records what this subscription takes, first (it has none of its own on it)
        record = None if topic in bus.taken else bus.record_taken         # once, if two nodes take it
        bus.taken.add(topic)
        return take(self, topic, callback, qos, type_name, record=record)


def make_executor(context=None):
    """The executor of every node process: rclpy's EventsExecutor (an event queue in C++, in the pinned
    rclpy since 7.1.4). Measured here it costs about a fifth of the SingleThreadedExecutor's CPU per
    message, which rebuilds its wait set on every spin. No callback of this project is a coroutine (those
    were fixed in it only in 7.1.11)."""
    from rclpy.experimental import EventsExecutor

    return EventsExecutor(context=context if context is not None else rclpy.get_default_context())


def spin_until_quiet(executor, heard: Callable[[], int], quiet=0.2, at_most=2.0, after=None) -> None:
    """Spin ``executor`` until ``heard()`` (a count of what came in) has not changed for ``quiet`` s, or for
    ``at_most`` s in all: what a stopped node still takes in. A stream that does not end (a publisher outside
    the graph, or one not stopped before this node) must not keep it from stopping. ``after()`` runs after
    each spin (a composed process's LocalBus.deliver)."""
    now = time.monotonic()
    end, quiet_since, count = now + at_most, now, heard()
    while now - quiet_since < quiet and now < end:
        executor.spin_once(timeout_sec=0.05)
        if after is not None:
            after()
        now = time.monotonic()
        if heard() != count:
            count, quiet_since = heard(), now


def run_node(name: str, make: Callable[[list[str]], "Node"], argv=None) -> int:
    """The main() of every node: :func:`run_nodes` with one node."""
    return run_nodes(name, [make], argv)


def run_nodes(name: str, makes: list, argv=None, bus: LocalBus | None = None) -> int:
    """The main() of a node process: check the environment (LOCALHOST, the run's domain), init, construct
    each node (which loads and validates its parameters), run, clean shutdown. ``make(argv)`` builds a
    node (``make(argv, bus=bus)`` with a ``bus``); a single node with ``run()`` is driven by it (its
    return value is the exit code), else every node spins in one executor (several: a composed process,
    graph/compose.py, whose nodes hand on their bus topics inside it).
    Exit codes: 0 done or interrupted, 2 bad parameters or no ROS_DOMAIN_ID, run()'s own codes."""
    argv = list(sys.argv if argv is None else argv)
    # Discovery stays on this machine (or, on a side of a graph that spans hosts, reaches the
    # named peers only: rosenv.apply_discovery), on the run's own domain. A node is one process of a graph, so
    # it must not pick a domain of its own: it needs the one its run reserved.
    apply_discovery()
    if not os.environ.get("ROS_DOMAIN_ID"):
        print(f"{name}: ROS_DOMAIN_ID is not set; start nodes from a shell that sourced scripts/env.sh "
              "(it reserves a domain for the run), or set ROS_DOMAIN_ID yourself", file=sys.stderr, flush=True)
        return 2
    # a supervisor about to kill a node that does not stop asks it for its Python stacks first
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    # Nodes spun here get no rclpy signal handlers: those shut the context down at once, under callbacks still
    # running (a timer's publish then failed with "publisher's context is invalid", logged FATAL with a
    # traceback); a signal ends the spin loop below, between callbacks. A node with its own run() that handles
    # SIGINT / SIGTERM itself (the plant, viz: they end their loop and deliver their last messages) installs
    # its own handlers when it is built; one that does not gets rclpy's. A signal before either (while the
    # node loads its parameters) is noted here: the node is built, not run, and the process exits 0.
    single = len(makes) == 1 and hasattr(makes[0], "run")
    stopped: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _frame: stopped.append(signum))
    own = not single or getattr(makes[0], "handles_signals", False)
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO if own else SignalHandlerOptions.ALL)
    nodes = []
    executor = None
    code = 0
    try:
        for make in makes:
            nodes.append(make(argv) if bus is None else make(argv, bus=bus))
        if stopped:
            code = 0
        elif single:
            code = nodes[0].run()
        else:
            executor = make_executor()
            for node in nodes:
                executor.add_node(node)
            # spin_once, not spin(): a signal is seen within the timeout
            deliver = bus.deliver if bus is not None else (lambda: None)
            while rclpy.ok() and not stopped:
                executor.spin_once(timeout_sec=0.1)
                deliver()
            # stopped: the nodes that finish their output do, the last built first (a composed visualisation
            # publishes its last frames, then the recorder takes what is still coming and finishes the bag)
            for node in reversed(nodes):
                if hasattr(node, "finish") and rclpy.ok():
                    if getattr(node, "stop_signal", 0) is None:       # (the signal it would have had alone)
                        node.stop_signal = stopped[0] if stopped else signal.SIGTERM
                    node.finish(executor, after=deliver)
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
