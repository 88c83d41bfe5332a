"""Estimator node: EKF + Savitzky-Golay on the NUC (paper sections 5.2-5.3).

    python -m tiltrotor_ros.nodes.estimator [--ros-args --params-file F ...]

Subscribes /vicon/omav/pose and /pixhawk/imu; for every IMU sample publishes /nuc/odometry
(nav_msgs/Odometry: pose in the world frame, twist in the body frame, covariances from the filter),
/nuc/acceleration (linear world, angular body) and /nuc/estimator_status, stamped with the sample.

Lockstep: a pose is due with an IMU sample when its measurement time (sample time minus
sim.mocap.latency) falls on the mocap schedule (sim.mocap_rate). The node then waits for that
pose before answering the sample, so that the output does not depend on which message the executor
happened to see first; after sim.lockstep_wall_timeout of wall time it answers without it (counted as
a missed pose, which the filter treats like any gap). A tick the plant sends again gets the same answer
again (the filter never sees the copy). Real time: every message is used as it comes.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import Imu

from tiltrotor_msgs.msg import AccelerationEstimate, EstimatorStatus
from tiltrotor_ros.core import so3
from tiltrotor_ros.core.estimator import Estimator, ImuMeasurement, PoseMeasurement
from tiltrotor_ros.nodes.base import Answer, declare_params, load_params, ns_to_stamp, run_node, stamp_to_ns
from tiltrotor_ros.nodes.handshake import ReadyGate
from tiltrotor_ros.nodes.topics import RELIABLE, TOPICS
from tiltrotor_ros.nodes.convert import rot, set_vec, vec

NAME = "estimator"


def _cov6(A, B, out):
    M = np.zeros((6, 6))
    M[0:3, 0:3], M[3:6, 3:6] = A, B
    out[:] = M.ravel().tolist()


class EstimatorNode(Node):
    def __init__(self, argv):
        super().__init__(NAME)
        params = declare_params(self, load_params(NAME, argv), ("vehicle", "estimator", "sim", "graph"))
        self.est = Estimator(params)
        self.lockstep = params["sim.lockstep"]
        self.mocap_period_ns = int(round(1e9 / params["sim.mocap_rate"]))
        # the plant's publishing schedule decides which pose comes with which IMU sample
        self.latency_ns = int(round(params["sim.mocap.latency"] * 1e9))
        # the plant re-sends a tick (pose included) after sim.lockstep_resend_after; give up only much later
        self.wait_s = params["sim.lockstep_wall_timeout"]
        rate = params["sim.imu_rate"]
        self.gyro_var = (params["estimator.gyro_noise_density"] * np.sqrt(rate)) ** 2
        # mocap first: when both are ready the executor serves subscriptions in creation order
        self.create_subscription(PoseStamped, TOPICS["mocap"], self._on_pose, RELIABLE)
        self.create_subscription(Imu, TOPICS["imu"], self._on_imu, RELIABLE)
        self.pub_odom = self.create_publisher(Odometry, TOPICS["odometry"], RELIABLE)
        self.pub_acc = self.create_publisher(AccelerationEstimate, TOPICS["acceleration"], RELIABLE)
        self.pub_status = self.create_publisher(EstimatorStatus, TOPICS["estimator_status"], RELIABLE)
        self.ready_gate = ReadyGate(self, params["graph.await_readers"])   # start-up handshake
        self._pending: list = []                # IMU samples waiting for their pose (lockstep)
        self._pending_since = None
        self._poses_seen: set[int] = set()
        self.missed_poses = 0
        self.answer = Answer(self.pub_odom, self.pub_acc, self.pub_status)
        self._dropped_logged = 0
        self.create_timer(0.02, self._check_waiting)
        self.get_logger().info(f"estimator: Savitzky-Golay window {params['estimator.savgol_window']}, order "
                               f"{params['estimator.savgol_order']}, delay {self.est.savgol_delay * 1e3:.2f} ms")

    # ------------------------------------------------------------------ inputs
    def _on_pose(self, msg: PoseStamped):
        stamp = stamp_to_ns(msg.header.stamp)
        if self.lockstep and stamp in self._poses_seen:
            return          # the same pose again (the plant re-sent its tick): not new data, not counted
        try:
            R = rot(msg.pose.orientation)
        except ValueError:
            R = np.full((3, 3), np.nan)
        self.est.correct(PoseMeasurement(stamp, vec(msg.pose.position), R))
        self._poses_seen.add(stamp)
        self._drain()

    def _due_pose(self, imu_stamp: int) -> int | None:
        t_m = imu_stamp - self.latency_ns
        if not self.lockstep or t_m < 0 or t_m % self.mocap_period_ns != 0:
            return None
        return t_m

    def _on_imu(self, msg: Imu):
        stamp = stamp_to_ns(msg.header.stamp)
        if any(stamp_to_ns(m.header.stamp) == stamp for m in self._pending):
            return                                   # a re-sent tick while its pose is still awaited
        if self.lockstep and self.answer.repeat(stamp):
            # a tick the plant sent again (its answer was late or lost): the same answer again; the filter
            # and its counters never see the copy, so the outputs do not depend on the resend
            return
        self._pending.append(msg)
        if self._pending_since is None:
            self._pending_since = time.monotonic()
        self._drain()

    def _drain(self, force=False):
        while self._pending:
            msg = self._pending[0]
            due = self._due_pose(stamp_to_ns(msg.header.stamp))
            if due is not None and due not in self._poses_seen and not force:
                return
            if due is not None and due not in self._poses_seen:
                self.missed_poses += 1
            self._pending.pop(0)
            self._pending_since = time.monotonic() if self._pending else None
            self._process(msg)
            force = False
        self._poses_seen = {s for s in self._poses_seen if s > self.est.ekf.stamp_ns - 10 * self.mocap_period_ns} \
            if self.est.ekf.initialized else self._poses_seen

    def _check_waiting(self):
        if self._pending_since is not None and time.monotonic() - self._pending_since > self.wait_s:
            self._drain(force=True)
            self.get_logger().warn(f"lockstep: the mocap pose due with an IMU sample did not come; went on without "
                                   f"it ({self.missed_poses} so far)", throttle_duration_sec=1.0)

    # ------------------------------------------------------------------ output
    def _process(self, msg: Imu):
        stamp = stamp_to_ns(msg.header.stamp)
        self.est.predict(ImuMeasurement(stamp, vec(msg.linear_acceleration), vec(msg.angular_velocity)))
        out = self.est.output()
        c = self.est.counters
        if c.messages_dropped_invalid != self._dropped_logged:
            self._dropped_logged = c.messages_dropped_invalid
            self.get_logger().warn(f"inputs dropped so far: {c.drop_reasons}", throttle_duration_sec=1.0)
        st = EstimatorStatus()
        ns_to_stamp(stamp, st.header.stamp)
        st.header.frame_id = "world"
        st.imu_received, st.mocap_received = c.imu_received, c.mocap_received
        st.mocap_rejected_outliers, st.messages_dropped_invalid, st.resets = \
            c.mocap_rejected_outliers, c.messages_dropped_invalid, c.resets
        st.last_mocap_nis = c.last_nis
        if out is None:
            st.state = EstimatorStatus.STATE_INITIALIZING
            self.answer.send(stamp, None, None, st)
            return
        st.state = out.state
        st.time_since_mocap = out.time_since_mocap
        st.position_std = float(np.sqrt(np.linalg.eigvalsh(out.P[0:3, 0:3]).max()))
        st.attitude_std = float(np.sqrt(np.linalg.eigvalsh(out.P[6:9, 6:9]).max()))
        od = Odometry()
        # stamped with the sample, also when the sample itself was dropped (then this is the estimate at the
        # previous sample): every tick gets an answer, so a lockstep graph never waits on a bad sample
        ns_to_stamp(stamp, od.header.stamp)
        od.header.frame_id, od.child_frame_id = "world", "base_link"
        set_vec(out.p, od.pose.pose.position)
        q = so3.quat_xyzw(out.R)
        od.pose.pose.orientation.x, od.pose.pose.orientation.y, od.pose.pose.orientation.z, \
            od.pose.pose.orientation.w = (float(x) for x in q)
        set_vec(out.R.T @ out.v, od.twist.twist.linear)
        set_vec(out.omega, od.twist.twist.angular)
        R = out.R
        _cov6(out.P[0:3, 0:3], R @ out.P[6:9, 6:9] @ R.T, od.pose.covariance)        # attitude in world axes
        _cov6(R.T @ out.P[3:6, 3:6] @ R, out.P[12:15, 12:15] + np.eye(3) * self.gyro_var, od.twist.covariance)
        acc = AccelerationEstimate()
        acc.header = od.header
        set_vec(out.accel_world, acc.linear)
        set_vec(out.psi, acc.angular)
        acc.savgol_delay = self.est.savgol_delay
        self.answer.send(stamp, od, acc, st)


def main(argv=None) -> int:
    return run_node(NAME, EstimatorNode, argv)


if __name__ == "__main__":
    sys.exit(main())
