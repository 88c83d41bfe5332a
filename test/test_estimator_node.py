"""The estimator node as a process, fed by this test (real-time mode): bad messages are dropped and
counted, the output stays finite, dropouts show in the status."""

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu

from graph import Listener, Procs
from tiltrotor_msgs.msg import EstimatorStatus, LockstepTick
from tiltrotor_ros.nodes.base import ns_to_stamp
from tiltrotor_ros.nodes.topics import RELIABLE


@pytest.fixture
def procs(tmp_path):
    p = Procs(tmp_path)
    yield p
    p.stop_all()


def test_estimator_node_drops_bad_messages_and_reports_coasting(procs):
    listener = Listener({"/nuc/odometry": Odometry, "/nuc/estimator_status": EstimatorStatus})
    imu_pub = listener.node.create_publisher(Imu, "/pixhawk/imu", RELIABLE)
    pose_pub = listener.node.create_publisher(PoseStamped, "/vicon/omav/pose", RELIABLE)
    try:
        procs.start("estimator", "tiltrotor_ros.nodes.estimator", "-p", "sim.lockstep:=false")
        listener.spin_until(lambda: listener.node.count_subscribers("/pixhawk/imu") >= 1, 30.0, "the estimator")
        listener.spin_until(lambda: imu_pub.get_subscription_count() >= 1 and pose_pub.get_subscription_count() >= 1,
                            30.0, "matching")
        bad = {100: "nan_imu", 150: "nan_pose", 160: "inf_imu"}
        for k in range(300):                      # 3 s at 100 Hz; poses at 20 Hz, none in 1.5 .. 2.5 s
            t = k * 10_000_000
            m = Imu()
            ns_to_stamp(t, m.header.stamp)
            m.linear_acceleration.z = 9.81
            if bad.get(k) == "nan_imu":
                m.linear_acceleration.x = math.nan
            if bad.get(k) == "inf_imu":
                m.angular_velocity.y = math.inf
            imu_pub.publish(m)
            j = k - 2                             # poses arrive 20 ms after they were measured
            if j >= 0 and j % 5 == 0 and not (150 < j < 250):
                p = PoseStamped()
                ns_to_stamp(j * 10_000_000, p.header.stamp)
                p.pose.position.z = 1.0
                p.pose.orientation.w = 1.0
                if bad.get(j) == "nan_pose":
                    p.pose.position.x = math.nan
                pose_pub.publish(p)
            # each sample's answer before the next: the two topics are separate queues, and published faster
            # than the node answers (beside two CPU hogs once) a pose can be handled before the IMU samples of
            # its own time ("in the future") or behind more than estimator.buffer_time of them ("stale"), a
            # fourth drop that is the test's doing
            listener.spin_until(lambda n=k: len(listener.msgs["/nuc/estimator_status"]) > n, 30.0,
                                f"the answer to {k}")
    finally:
        listener.close()
    status = listener.msgs["/nuc/estimator_status"]
    assert status[-1].messages_dropped_invalid == 3
    states = {s.header.stamp.sec * 1000 + s.header.stamp.nanosec // 1_000_000: s.state for s in status}
    assert states[2400] == EstimatorStatus.STATE_COASTING and states[1000] == EstimatorStatus.STATE_VALID
    odo = listener.msgs["/nuc/odometry"]
    assert all(np.all(np.isfinite([o.pose.pose.position.x, o.pose.pose.position.y, o.pose.pose.position.z]))
               for o in odo)
    assert abs(odo[-1].pose.pose.position.z - 1.0) < 0.05


def test_lockstep_estimator_answers_a_resent_tick_with_the_same_answer(procs):
    """The plant sends a tick again when its answer is late, with the pose due at it: the estimator repeats
    its answer without feeding either copy to the filter (no 'duplicate' drop, no extra pose counted), so
    later outputs are unchanged."""
    listener = Listener({"/nuc/odometry": Odometry, "/nuc/estimator_status": EstimatorStatus})
    imu_pub = listener.node.create_publisher(Imu, "/pixhawk/imu", RELIABLE)
    pose_pub = listener.node.create_publisher(PoseStamped, "/vicon/omav/pose", RELIABLE)
    tick_pub = listener.node.create_publisher(LockstepTick, "/sim/lockstep", RELIABLE)
    try:
        procs.start("estimator", "tiltrotor_ros.nodes.estimator")            # lockstep (default)
        listener.spin_until(lambda: imu_pub.get_subscription_count() >= 1 and pose_pub.get_subscription_count() >= 1
                            and tick_pub.get_subscription_count() >= 1
                            and listener.subs["/nuc/estimator_status"].get_publisher_count() >= 1, 30.0, "matching")

        def tick(k):
            t = k * 10_000_000
            j = k - 2                                   # the pose measured 20 ms earlier is due now
            manifest = LockstepTick()                   # the plant's list of the tick's poses
            ns_to_stamp(t, manifest.header.stamp)
            if j >= 0 and j % 5 == 0:
                manifest.mocap_stamps.append(Time(sec=0, nanosec=j * 10_000_000))
            tick_pub.publish(manifest)
            if j >= 0 and j % 5 == 0:
                p = PoseStamped()
                ns_to_stamp(j * 10_000_000, p.header.stamp)
                p.pose.position.z = 1.0
                p.pose.orientation.w = 1.0
                pose_pub.publish(p)
            m = Imu()
            ns_to_stamp(t, m.header.stamp)
            m.linear_acceleration.z = 9.81
            imu_pub.publish(m)
            n = len(listener.msgs["/nuc/estimator_status"])
            listener.spin_until(lambda: len(listener.msgs["/nuc/estimator_status"]) > n, 30.0, f"the answer to {k}")

        for k in range(18):
            tick(k)
        tick(17)                                        # sent again, with the pose measured at 150 ms
        for k in range(18, 21):
            tick(k)
    finally:
        listener.close()
    status = listener.msgs["/nuc/estimator_status"]
    odo = listener.msgs["/nuc/odometry"]
    assert len(status) == 22 and status[18] == status[17]           # the same answer, counters included
    again = [m for m in odo if m.header.stamp.nanosec == 170_000_000]
    assert len(again) == 2 and again[0] == again[1] and odo[-1].header.stamp.nanosec == 200_000_000
    assert status[-1].messages_dropped_invalid == 0 and status[-1].imu_received == 21
    assert status[-1].mocap_received == 4                           # poses at 0, 50, 100, 150 ms, each once
