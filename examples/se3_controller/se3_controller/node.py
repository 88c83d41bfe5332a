"""The SE(3) controller as a node in the controller role of the OMAV graph (tiltrotor_ros docs/contract.md).

    python3 -m se3_controller.node [--ros-args -p se3.k_p:=30.0 ...]

A plain rclpy node: it needs the graph's messages (tiltrotor_msgs) and nothing of tiltrotor_ros. It takes
/nuc/odometry, /nuc/acceleration, /nuc/estimator_status and /nuc/reference, and answers every tick with
/nuc/jerk_command (and /nuc/controller_status) stamped with the tick:

- a tick is the odometry and the acceleration of one stamp, answered once both and the reference of the same
  stamp are in (in lockstep the reference of each tick comes; after 0.5 s without it the newest one is used);
- a status saying the estimator is initialising (no state yet) is answered with a zero wrench rate;
- every answer is published once per stamp.

It announces itself on /graph/ready once each reader the graph names in graph.await_topic_readers has a
subscription on its topic, matched by this node's publisher.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import rclpy
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from se3_controller.controller import Gains, SE3Controller
from tiltrotor_msgs.msg import AccelerationEstimate, BodyJerk, ControllerStatus, EstimatorStatus, FullStateReference

QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.VOLATILE)
READY_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
NAME = "se3"


def quat_to_R(q):
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def vec(v):
    return np.array([v.x, v.y, v.z])


def ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class Ref:
    """The reference of one FullStateReference (world)."""

    def __init__(self, m: FullStateReference):
        self.p, self.R = vec(m.position), quat_to_R(m.orientation)
        self.v, self.a, self.j = vec(m.velocity), vec(m.acceleration), vec(m.jerk)
        self.omega, self.psi, self.zeta = vec(m.angular_velocity), vec(m.angular_acceleration), vec(m.angular_jerk)


class SE3Node(Node):
    def __init__(self):
        super().__init__("se3_controller")
        d = Gains()
        gains = {k: self.declare_parameter(f"se3.{k}", float(getattr(d, k))).value for k in d.__dataclass_fields__}
        vehicle = {k: self.declare_parameter(f"vehicle.{k}", v).value for k, v in
                   (("mass", 4.27), ("inertia", [0.086, 0.088, 0.16]), ("com_offset", [0.0, 0.0, 0.0]),
                    ("gravity", 9.81))}
        self.ctl = SE3Controller(vehicle["mass"], vehicle["inertia"], vehicle["com_offset"], vehicle["gravity"],
                                 Gains(**gains))
        self.readers = self.declare_parameter("graph.await_topic_readers", "").value
        self.pub_jerk = self.create_publisher(BodyJerk, "/nuc/jerk_command", QOS)
        self.pub_status = self.create_publisher(ControllerStatus, "/nuc/controller_status", QOS)
        self.create_subscription(Odometry, "/nuc/odometry", lambda m: self._part(m, 0), QOS)
        self.create_subscription(AccelerationEstimate, "/nuc/acceleration", lambda m: self._part(m, 1), QOS)
        self.create_subscription(EstimatorStatus, "/nuc/estimator_status", self._on_status, QOS)
        self.create_subscription(FullStateReference, "/nuc/reference", self._on_reference, QOS)
        self.pub_ready = self.create_publisher(String, "/graph/ready", READY_QOS)
        self._ready_timer = self.create_timer(0.05, self._check_ready)
        self.create_timer(0.02, self._check_parked)
        self.parts: dict[int, list] = {}
        self.refs: dict[int, Ref] = {}
        self.parked = None                  # (stamp, odom, accel, since): waiting for its reference
        self.answered = -1                  # the newest stamp answered

    # -------------------------------------------------------------------------------- the announcement
    def _check_ready(self):
        for entry in filter(None, (e.strip() for e in self.readers.split(","))):
            node, _, topic = entry.partition("@")
            if node not in {i.node_name for i in self.get_subscriptions_info_by_topic(topic)}:
                return
        for pub in (self.pub_jerk, self.pub_status):
            if pub.get_subscription_count() < len(self.get_subscriptions_info_by_topic(pub.topic_name)):
                return
        self._ready_timer.cancel()
        self.create_timer(0.5, self._announce)
        self._announce()
        self.get_logger().info("ready: announced on /graph/ready")

    def _announce(self):
        self.pub_ready.publish(String(data=self.get_name()))

    # -------------------------------------------------------------------------------- the ticks
    def _on_reference(self, m):
        self.refs[ns(m.header.stamp)] = Ref(m)
        if len(self.refs) > 200:
            del self.refs[min(self.refs)]
        if self.parked is not None and self.parked[0] in self.refs:
            self._run_parked()

    def _part(self, m, i):
        s = ns(m.header.stamp)
        slot = self.parts.setdefault(s, [None, None])
        slot[i] = m
        if slot[0] is None or slot[1] is None:
            return
        for old in [x for x in self.parts if x <= s]:
            del self.parts[old]
        if self.parked is not None:           # an older tick still waits: it goes first, with what there is
            self._run_parked()
        if s in self.refs:
            self._tick(s, slot[0], slot[1], self.refs[s])
        else:
            self.parked = (s, slot[0], slot[1], time.monotonic())

    def _check_parked(self):
        if self.parked is not None and time.monotonic() - self.parked[3] > 0.5:
            self._run_parked()

    def _run_parked(self):
        s, odom, accel, _ = self.parked
        self.parked = None
        ref = self.refs.get(s) or (self.refs[max(x for x in self.refs if x <= s)]
                                   if any(x <= s for x in self.refs) else None)
        self._tick(s, odom, accel, ref)

    def _on_status(self, m):
        s = ns(m.header.stamp)
        if m.state == EstimatorStatus.STATE_INITIALIZING and s > self.answered:
            z = np.zeros(3)
            self._send(m.header, z, z, z, z, 0.0, 0.0, ControllerStatus.MODE_HOLDING, "estimator initialising")

    def _tick(self, s, odom, accel, ref):
        if s <= self.answered:
            return
        R = quat_to_R(odom.pose.pose.orientation)
        p = vec(odom.pose.pose.position)
        v = R @ vec(odom.twist.twist.linear)                 # nav_msgs: twist in the body frame
        omega = vec(odom.twist.twist.angular)
        a, psi = vec(accel.linear), vec(accel.angular)
        header = odom.header
        header.frame_id = "base_link"
        if ref is None or not all(np.all(np.isfinite(x)) for x in (p, v, omega, a, psi, R)):
            z = np.zeros(3)
            self._send(header, z, z, z, z, 0.0, 0.0, ControllerStatus.MODE_HOLDING, "no reference or state")
            return
        out = self.ctl.update(s * 1e-9, p, v, a, R, omega, psi, ref)
        self._send(header, out.jerk_body, out.angular_jerk_body, out.force_rate, out.torque_rate, out.position_error,
                   out.attitude_error, ControllerStatus.MODE_TRACKING, "")

    def _send(self, header, jerk, zeta, f_rate, tau_rate, e_p, e_R, mode, reason):
        msg = BodyJerk()
        msg.header.stamp = header.stamp
        msg.header.frame_id = "base_link"
        for field, value in (("linear", jerk), ("angular", zeta), ("force_rate", f_rate), ("torque_rate", tau_rate)):
            target = getattr(msg, field)
            target.x, target.y, target.z = (float(x) for x in value)
        st = ControllerStatus()
        st.header.stamp = header.stamp
        st.header.frame_id = "world"
        st.position_error, st.attitude_error, st.mode = float(e_p), float(e_R), mode
        st.controller, st.reason = NAME, reason
        self.answered = ns(header.stamp)
        self.pub_jerk.publish(msg)
        self.pub_status.publish(st)


def main(argv=None) -> int:
    rclpy.init(args=sys.argv if argv is None else argv)
    node = SE3Node()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
