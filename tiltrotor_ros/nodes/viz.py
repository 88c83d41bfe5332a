"""Visualisation node: the vehicle as transforms and markers, for Foxglove and RViz, from what the graph says.

    python -m tiltrotor_ros.nodes.viz --ros-args -p viz.rate:=25.0

Publishes (tiltrotor_ros/views/scene.py has the frames and shapes):

- /tf (tf2_msgs/TFMessage): world -> base_link (ground truth, /sim/ground_truth), world -> base_link_estimate
  (the estimator's /nuc/odometry, once it has one), base_link -> arm_i at the measured tilt
  (/pixhawk/actuator_state); /tf_static once, transient local: arm_i -> rotor_j.
- /viz/vehicle (visualization_msgs/MarkerArray): core, arms, rotor discs coloured by measured speed, thrust
  arrows scaled by c_f w^2, each in its own frame (frame-locked).
- /viz/path (MarkerArray): the reference (/nuc/reference) and the flown path as line strips over the last
  viz.path_window s, in world.

It publishes one frame every 1 / viz.rate s of sim time, stamped with that tick, once every input of the
tick has come: the ground truth and actuator state, and, where graph.peers has them, the estimator's status
(and its odometry unless it is still initialising) and the reference. So its messages depend only on the
run, not on how fast it or the machine is: two runs of a seed record the same /tf and markers. Nothing waits
for it: the plant's lockstep does not count it, so visualisation costs the control loop no tick (it takes some
CPU: ``scripts/run.sh --viz off`` leaves it out). On SIGINT/SIGTERM it takes what has come, publishes the
frames it completes, and waits until the recorder acknowledged them.

In the main job it runs in the recorder's process (nodes/recorder.py ``--viz``): it then takes its inputs from
the bytes the recorder takes anyway, decoding only those of a frame's tick, instead of subscribing to them a
second time (every delivery of a tick's messages costs both its publisher and its reader).
"""

from __future__ import annotations

import signal
import sys
import time
from collections import deque

import numpy as np
import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray

from tiltrotor_msgs.msg import EstimatorStatus
from tiltrotor_ros.bagio import wire
from tiltrotor_ros.bagio.bag import cdr_stamp_ns
from tiltrotor_ros.nodes.base import declare_params, load_params, make_executor, run_node, spin_until_quiet, take
from tiltrotor_ros.nodes.handshake import ReadyGate, names
from tiltrotor_ros.nodes.topics import RELIABLE, STATIC_QOS, TOPIC_TYPE, TOPICS
from tiltrotor_ros.views.scene import BASE, ESTIMATE, WORLD, Scene, Transform

NAME = "viz"

#: a lockstep graph can run ahead of this node by many ticks: keep them all (volatile, reliable)
INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
#: frames kept while an input is missing; beyond that the oldest goes out with what it has (a broken graph)
MAX_PENDING = 250


# the outputs as wire-layer views, encoded to CDR bytes (tiltrotor_ros/bagio/wire.py)
_TF = wire.codec("tf2_msgs/msg/TFMessage")
_STAMPED = wire.codec("geometry_msgs/msg/TransformStamped").view
_TRANSFORM = wire.codec("geometry_msgs/msg/Transform").view
_MARKERS = wire.codec("visualization_msgs/msg/MarkerArray")
_MARKER = wire.codec("visualization_msgs/msg/Marker")
_HEADER = wire.codec("std_msgs/msg/Header").view
_POSE = wire.codec("geometry_msgs/msg/Pose").view


def _tf_bytes(tfs, stamp_ns: int) -> bytes:
    """The CDR bytes of a tf2_msgs/TFMessage of ``tfs`` (scene Transforms) stamped ``stamp_ns``."""
    return _TF.encode(([_STAMPED(_HEADER(stamp_ns, tf.parent), tf.child, _TRANSFORM(tf.t, tf.q)) for tf in tfs],))


def _pose_transform(odom, child: str) -> Transform:
    """The transform world -> ``child`` of a nav_msgs/Odometry view."""
    return Transform(WORLD, child, tuple(odom.pose.pose.position), tuple(odom.pose.pose.orientation))


def _marker(shape, stamp_ns: int):
    """The Marker (wire view) of ``shape`` at ``stamp_ns``, locked to its frame."""
    t, q = shape.pose
    return _MARKER.make(header=_HEADER(stamp_ns, shape.frame), ns=shape.ns, id=shape.id,
                        type=getattr(Marker, shape.kind), action=Marker.ADD, pose=_POSE(t, q), scale=shape.scale,
                        color=shape.rgba, frame_locked=True, points=shape.points)


class VehicleMarkers:
    """The /viz/vehicle bytes of a frame from a packer (wire.Packer): the markers' layout is the same in every
    frame, only their stamps, the rotor discs' colours and the thrust arrows' lengths change (Scene.rotor_looks).
    The same bytes as encoding the frame's markers whole (test_viz checks it)."""

    def __init__(self, scene: Scene):
        self.scene = scene
        shapes = scene.shapes(np.zeros(scene.vehicle.n_rotors))
        rotors = [i for i, x in enumerate(shapes) if x.ns == "rotors"]
        arrows = [i for i, x in enumerate(shapes) if x.ns == "thrust"]
        self.n = len(shapes)
        paths = [f"markers.{i}.header.stamp" for i in range(self.n)]
        paths += [f"markers.{i}.color" for i in rotors] + [f"markers.{i}.points.1.z" for i in arrows]
        self._pack = wire.Packer(_MARKERS, ([_marker(x, 0) for x in shapes],), paths).pack

    def pack(self, stamp_ns: int, rotor_speed) -> bytes:
        """The /viz/vehicle CDR bytes of the frame stamped ``stamp_ns`` (ns) with the measured rotor speeds
        ``rotor_speed`` (n_rotors,), rad/s."""
        looks = self.scene.rotor_looks(rotor_speed)
        return self._pack(*([stamp_ns] * self.n), *(c for c, _ in looks), *(length for _, length in looks))


class VizNode(Node):
    """The visualisation node (module docstring): from /sim/ground_truth, /pixhawk/actuator_state and, where
    graph.peers has their nodes, /nuc/estimator_status, /nuc/odometry and /nuc/reference, it publishes one frame
    every 1 / viz.rate s of sim time once the tick's inputs have come: /tf, /viz/vehicle, and /viz/path at
    viz.path_rate; /tf_static once."""

    handles_signals = True

    def __init__(self, argv, recorder=None):
        """``recorder``: the recorder node of this process (nodes/recorder.py RecorderWithViz), whose takes feed
        this node's inputs; None: its own subscriptions and executor."""
        super().__init__(NAME)
        self.recorder = recorder
        params = declare_params(self, load_params(NAME, argv), ("viz", "vehicle", "sim", "graph"))
        self.scene = Scene(params)
        self.vehicle_markers = VehicleMarkers(self.scene)
        peers = set(names(params["graph.peers"]))
        self.want_estimate = "estimator" in peers
        self.want_reference = "trajectory" in peers
        self.every_ns = round(1e9 / params["viz.rate"])
        self.path_every = round(params["viz.rate"] / params["viz.path_rate"])
        self.path_len = max(2, round(params["viz.path_window"] * params["viz.rate"]))
        self.flown: deque = deque(maxlen=self.path_len)
        self.planned: deque = deque(maxlen=self.path_len)
        self.frames_sent = self.frames_incomplete = 0
        self.pending: dict[int, dict] = {}       # tick stamp -> {input: message}
        self.sent_up_to = -1                     # newest stamp published (frames go out in stamp order)
        self._heard = 0                          # inputs taken so far (the drain at the end watches it)
        subs = [self._listen("ground_truth", "truth"), self._listen("actuator_state", "act")]
        if self.want_estimate:
            subs += [self._listen("estimator_status", "status"), self._listen("odometry", "estimate")]
        if self.want_reference:
            subs.append(self._listen("reference", "ref"))
        self.pub_tf = self.create_publisher(TFMessage, TOPICS["tf"], RELIABLE)
        self.pub_static = self.create_publisher(TFMessage, TOPICS["tf_static"], STATIC_QOS)
        self.pub_vehicle = self.create_publisher(MarkerArray, TOPICS["viz_vehicle"], RELIABLE)
        self.pub_path = self.create_publisher(MarkerArray, TOPICS["viz_path"], RELIABLE)
        # every message goes out as CDR bytes with zeroed padding (tiltrotor_ros/bagio/wire.py): the standard
        # TransformStamped and Marker have aligned fields after strings, whose padding rclpy leaves as it finds it
        self.pub_static.publish(_tf_bytes(self.scene.static_transforms(), 0))
        self.ready_gate = ReadyGate(self, params["graph.await_readers"],    # start-up handshake
                                    [sub for sub in subs if sub is not None])
        self.stop_signal: int | None = None
        if recorder is None:        # a process of its own (else the recorder's process spins and stops it)
            self.executor_ = make_executor(self.context)
            self.executor_.add_node(self)
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, self._on_signal)
        self.get_logger().info(f"visualisation at {params['viz.rate']:g} Hz (sim time); paths at "
                               f"{params['viz.path_rate']:g} Hz over {params['viz.path_window']:g} s")

    # ------------------------------------------------------------------ inputs
    def _listen(self, topic_key: str, slot: str):
        topic = TOPICS[topic_key]
        on_view = lambda v, s=slot: self._on_input(s, v)  # noqa: E731
        if self.recorder is None:
            return take(self, topic, on_view, INPUT_QOS)
        decode, every = wire.guard(self, topic, TOPIC_TYPE[topic], on_view), self.every_ns

        def on_bytes(data: bytes) -> None:
            if len(data) >= 12 and cdr_stamp_ns(data) % every:
                self._heard += 1                 # not a frame's tick: not decoded
                return
            decode(data)

        return self.recorder.tap(topic, on_bytes)

    def _on_input(self, slot: str, msg) -> None:
        """A message (wire view) for input ``slot`` of the frame of its stamp."""
        self._heard += 1
        stamp = msg.header.stamp
        if stamp % self.every_ns or stamp <= self.sent_up_to:
            return                               # not a frame's tick, or one already out (a re-sent tick)
        self.pending.setdefault(stamp, {})[slot] = msg
        self._send_complete()

    def _complete(self, frame: dict) -> bool:
        if "truth" not in frame or "act" not in frame:
            return False
        if self.want_reference and "ref" not in frame:
            return False
        if self.want_estimate:
            status = frame.get("status")
            if status is None or (status.state != EstimatorStatus.STATE_INITIALIZING and "estimate" not in frame):
                return False
        return True

    def _send_complete(self, final=False) -> None:
        """Publish the pending frames in stamp order while the oldest is complete (at the end: every complete
        one); a frame that waits too long goes out with what it has."""
        while self.pending:
            stamp = min(self.pending)
            frame = self.pending[stamp]
            if not self._complete(frame):
                if final:
                    self.pending.pop(stamp)
                    self.frames_incomplete += 1
                    continue
                if len(self.pending) <= MAX_PENDING:
                    return
                self.get_logger().warn(f"frame at t = {stamp * 1e-9:.2f} s: inputs missing ({', '.join(frame)} "
                                       "came); published without them", throttle_duration_sec=1.0)
                if "truth" not in frame or "act" not in frame:
                    self.pending.pop(stamp)
                    continue
            self.pending.pop(stamp)
            self._publish(stamp, frame)

    # ------------------------------------------------------------------ output
    def _publish(self, stamp: int, frame: dict) -> None:
        self.sent_up_to = stamp
        truth, act = frame["truth"], frame["act"]
        tfs = [_pose_transform(truth, BASE)]
        if "estimate" in frame:
            tfs.append(_pose_transform(frame["estimate"], ESTIMATE))
        tfs += self.scene.arm_transforms(act.tilt_angle)
        self.pub_tf.publish(_tf_bytes(tfs, stamp))
        self.pub_vehicle.publish(self.vehicle_markers.pack(stamp, act.rotor_speed))
        self.flown.append(tuple(truth.pose.pose.position))
        if "ref" in frame:
            self.planned.append(tuple(frame["ref"].position))
        self.frames_sent += 1
        if (self.frames_sent - 1) % self.path_every == 0:
            self.pub_path.publish(_MARKERS.encode(([
                self._strip("reference", self.planned, (0.1, 0.6, 1.0, 0.9), stamp),
                self._strip("flown", self.flown, (1.0, 0.45, 0.0, 0.9), stamp)],)))

    def _strip(self, ns: str, points, rgba, stamp: int):
        """A LINE_STRIP Marker (wire view) through ``points`` in world."""
        return _MARKER.make(header=_HEADER(stamp, WORLD), ns=ns, id=0, type=Marker.LINE_STRIP, action=Marker.ADD,
                            scale=np.array([0.01, 0.0, 0.0]), color=rgba, points=list(points))

    # ------------------------------------------------------------------ life
    def _on_signal(self, signum, frame):
        self.stop_signal = signum                # the loop ends within one spin (run_nodes: handles_signals)

    def run(self) -> int:
        """A process of its own: spin until a signal or shutdown, then :meth:`finish`. Returns 0."""
        while self.stop_signal is None and rclpy.ok(context=self.context):
            self.executor_.spin_once(timeout_sec=0.1)
        if rclpy.ok(context=self.context):
            self.finish(self.executor_)
        return 0

    def finish(self, executor, after=None) -> None:
        """Stopped (the run has ended): take what has come (until quiet for 0.2 s, 2 s at most:
        base.spin_until_quiet, spinning ``executor``), publish what it completes, and wait until the recorder has
        it."""
        spin_until_quiet(executor, lambda: self._heard, after=after)
        self._send_complete(final=True)
        end = time.monotonic() + 2.0
        for pub in (self.pub_tf, self.pub_vehicle, self.pub_path, self.pub_static):
            rest = end - time.monotonic()
            if rest <= 0 or not pub.wait_for_all_acked(Duration(nanoseconds=int(rest * 1e9))):
                self.get_logger().warn(f"{pub.topic_name}: not every subscriber acknowledged the last messages")
                break
        print(f"[viz] {signal.Signals(self.stop_signal).name}: {self.frames_sent} frames published "
              f"({self.frames_incomplete} left out at the end: an input of theirs never came)", file=sys.stderr,
              flush=True)


def main(argv=None) -> int:
    """Run the visualisation node as a process of its own; returns the exit code."""
    return run_node(NAME, VizNode, argv)


if __name__ == "__main__":
    sys.exit(main())
