"""Estimator node: EKF + Savitzky-Golay on the NUC (paper sections 5.2-5.3).

    python -m tiltrotor_ros.nodes.estimator [--ros-args --params-file F ...]

Subscribes /vicon/omav/pose and /pixhawk/imu; for every IMU sample publishes /nuc/odometry
(nav_msgs/Odometry: pose in the world frame, twist in the body frame, covariances from the filter),
/nuc/acceleration (linear world, angular body) and /nuc/estimator_status, stamped with the sample.

Lockstep: the plant's /sim/lockstep message of each tick lists the poses it published in that tick
(none in a mocap dropout, a late one in the tick it comes out). The node answers an IMU sample once it
has that tick's list and every pose on it, and corrects with them in stamp order before the sample, so
that the output does not depend on which message the executor happened to see first; after
sim.lockstep_wall_timeout of wall time it answers without them (counted as missed poses, which the
filter treats like any gap). A tick the plant sends again gets the same answer again (the filter never
sees the copy). Real time: every message is used as it comes.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from nav_msgs.msg import Odometry

from tiltrotor_msgs.msg import AccelerationEstimate, EstimatorStatus
from tiltrotor_ros.core import so3
from tiltrotor_ros.core.estimator import Estimator, ImuMeasurement, PoseMeasurement
from tiltrotor_ros.nodes.base import Answer, BusNode, FramePackers, declare_params, load_params, run_node
from tiltrotor_ros.nodes.handshake import ReadyGate
from tiltrotor_ros.nodes.topics import RELIABLE, TOPICS

NAME = "estimator"
WORLD, BODY = "world", "base_link"


def _cov6(A, B) -> np.ndarray:
    """The 6 x 6 block-diagonal covariance of A and B, row-major (the 36 numbers of a nav_msgs covariance)."""
    M = np.zeros((6, 6))
    M[0:3, 0:3], M[3:6, 3:6] = A, B
    return M.ravel()


class EstimatorNode(BusNode):
    """The NUC's estimator (module docstring): takes /vicon/omav/pose, /pixhawk/imu and /sim/lockstep, and for
    every IMU sample publishes /nuc/odometry, /nuc/acceleration and /nuc/estimator_status stamped with it.
    ``bus``: the LocalBus of a composed process (None: a process of its own)."""

    def __init__(self, argv, bus=None):
        super().__init__(NAME, bus)
        params = declare_params(self, load_params(NAME, argv), ("vehicle", "estimator", "sim", "graph"))
        self.est = Estimator(params)
        self.lockstep = params["sim.lockstep"]
        self.mocap_period_ns = int(round(1e9 / params["sim.mocap_rate"]))
        self.tick_ns = int(round(1e9 / params["sim.control_rate"]))      # the IMU samples of a tick end at it
        # the plant re-sends a tick (pose included) after sim.lockstep_resend_after; give up only much later
        self.wait_s = params["sim.lockstep_wall_timeout"]
        rate = params["sim.imu_rate"]
        self.gyro_var = (params["estimator.gyro_noise_density"] * np.sqrt(rate)) ** 2
        # mocap first: when both are ready the executor serves subscriptions in creation order
        self.take(TOPICS["mocap"], self._on_pose, RELIABLE)
        self.take(TOPICS["imu"], self._on_imu, RELIABLE)
        self.take(TOPICS["lockstep"], self._on_tick, RELIABLE)
        self.pub_odom = self.create_publisher(Odometry, TOPICS["odometry"], RELIABLE)
        self.pub_acc = self.create_publisher(AccelerationEstimate, TOPICS["acceleration"], RELIABLE)
        self.pub_status = self.create_publisher(EstimatorStatus, TOPICS["estimator_status"], RELIABLE)
        # the outputs as CDR bytes (tiltrotor_ros/bagio/wire.py): a prototype each, the tick's numbers written in
        self._pack_odom = FramePackers("nav_msgs/msg/Odometry", "header.stamp", "pose.pose.position",
                                       "pose.pose.orientation", "pose.covariance", "twist.twist.linear",
                                       "twist.twist.angular", "twist.covariance", child_frame_id=BODY)[WORLD]
        self._pack_acc = FramePackers("tiltrotor_msgs/msg/AccelerationEstimate", "header.stamp", "linear", "angular",
                                      savgol_delay=self.est.savgol_delay)[WORLD]
        self._pack_status = FramePackers("tiltrotor_msgs/msg/EstimatorStatus", "header.stamp", "state",
                                         "time_since_mocap", "position_std", "attitude_std", "last_mocap_nis",
                                         "imu_received", "mocap_received", "mocap_rejected_outliers",
                                         "messages_dropped_invalid", "resets")[WORLD]
        self.ready_gate = ReadyGate(self, params["graph.await_readers"])   # start-up handshake
        self._pending: list = []                # IMU samples waiting for their tick's poses (lockstep)
        self._pending_since = None
        self._poses_seen: set[int] = set()
        self._poses: dict[int, PoseMeasurement] = {}     # lockstep: poses not yet applied, by stamp
        self._ticks: dict[int, list[int]] = {}           # lockstep: the pose stamps of each tick's list
        self._applied: set[int] = set()                  # lockstep: ticks whose poses were applied
        self.missed_poses = 0
        self.answer = Answer(self.pub_odom, self.pub_acc, self.pub_status)
        self._dropped_logged = 0
        self.create_timer(0.02, self._check_waiting)
        self.get_logger().info(f"estimator: Savitzky-Golay window {params['estimator.savgol_window']}, order "
                               f"{params['estimator.savgol_order']}, delay {self.est.savgol_delay * 1e3:.2f} ms")

    # ------------------------------------------------------------------ inputs
    def _on_pose(self, msg):
        """A geometry_msgs/PoseStamped (wire view)."""
        stamp = msg.header.stamp
        if self.lockstep and (stamp in self._poses_seen or stamp in self._poses):
            return          # the same pose again (the plant re-sent its tick): not new data, not counted
        try:
            R = so3.matrix_xyzw(msg.pose.orientation)
        except ValueError:
            R = np.full((3, 3), np.nan)
        pose = PoseMeasurement(stamp, msg.pose.position, R)
        if not self.lockstep:
            self.est.correct(pose)
            return
        self._poses[stamp] = pose               # applied with its tick, in stamp order (_drain)
        self._drain()

    def _on_tick(self, msg):
        """A tiltrotor_msgs/LockstepTick (wire view)."""
        if self.lockstep:
            self._ticks.setdefault(msg.header.stamp, list(msg.mocap_stamps))
            self._drain()

    def _on_imu(self, msg):
        """A sensor_msgs/Imu (wire view)."""
        stamp = msg.header.stamp
        if any(m.header.stamp == stamp for m in self._pending):
            return                                   # a re-sent tick while its poses are still awaited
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
            stamp = msg.header.stamp
            tick = -(-stamp // self.tick_ns) * self.tick_ns          # the tick the sample was published in
            if self.lockstep and tick not in self._applied:
                listed = self._ticks.get(tick)
                if not force and (listed is None or any(s not in self._poses for s in listed)):
                    return                      # this tick's list, or a pose on it, has not come yet
                for s in sorted(listed or []):
                    if s in self._poses:
                        self.est.correct(self._poses.pop(s))
                        self._poses_seen.add(s)
                    else:
                        self.missed_poses += 1
                self._applied.add(tick)
            self._pending.pop(0)
            self._pending_since = time.monotonic() if self._pending else None
            self._process(msg)
            force = False
        if self.est.ekf.initialized:
            keep = self.est.ekf.stamp_ns - 10 * self.mocap_period_ns
            self._poses_seen = {s for s in self._poses_seen if s > keep}
            self._ticks = {s: v for s, v in self._ticks.items() if s > keep}
            self._applied = {s for s in self._applied if s > keep}

    def _check_waiting(self):
        if self._pending_since is not None and time.monotonic() - self._pending_since > self.wait_s:
            self._drain(force=True)
            self.get_logger().warn(f"lockstep: the tick's list (/sim/lockstep) or a pose on it did not come; went on "
                                   f"without it ({self.missed_poses} poses missed so far)", throttle_duration_sec=1.0)

    # ------------------------------------------------------------------ output
    def _process(self, msg):
        stamp = msg.header.stamp
        self.est.predict(ImuMeasurement(stamp, msg.linear_acceleration, msg.angular_velocity))
        out = self.est.output()
        c = self.est.counters
        if c.messages_dropped_invalid != self._dropped_logged:
            self._dropped_logged = c.messages_dropped_invalid
            self.get_logger().warn(f"inputs dropped so far: {c.drop_reasons}", throttle_duration_sec=1.0)
        counts = (c.last_nis, c.imu_received, c.mocap_received, c.mocap_rejected_outliers, c.messages_dropped_invalid,
                  c.resets)
        if out is None:
            st = self._pack_status(stamp, EstimatorStatus.STATE_INITIALIZING, 0.0, 0.0, 0.0, *counts)
            self.answer.send(stamp, None, None, st)
            return
        st = self._pack_status(stamp, out.state, out.time_since_mocap,
                               float(np.sqrt(np.linalg.eigvalsh(out.P[0:3, 0:3]).max())),
                               float(np.sqrt(np.linalg.eigvalsh(out.P[6:9, 6:9]).max())), *counts)
        # stamped with the sample, also when the sample itself was dropped (then this is the estimate at the
        # previous sample): every tick gets an answer, so a lockstep graph never waits on a bad sample
        R = out.R
        od = self._pack_odom(stamp, out.p, so3.quat_xyzw(R),
                             _cov6(out.P[0:3, 0:3], R @ out.P[6:9, 6:9] @ R.T),          # attitude in world axes
                             R.T @ out.v, out.omega,
                             _cov6(R.T @ out.P[3:6, 3:6] @ R, out.P[12:15, 12:15] + np.eye(3) * self.gyro_var))
        acc = self._pack_acc(stamp, out.accel_world, out.psi)
        self.answer.send(stamp, od, acc, st)


def main(argv=None) -> int:
    """Run the estimator node as a process of its own; returns the exit code."""
    return run_node(NAME, EstimatorNode, argv)


if __name__ == "__main__":
    sys.exit(main())
