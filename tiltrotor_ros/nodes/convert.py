"""Message <-> core object conversions (quaternions: x, y, z, w in messages and scipy)."""

from __future__ import annotations

import numpy as np

from tiltrotor_ros.core import so3
from tiltrotor_ros.core.control import Reference, State


def vec(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z], dtype=float)


def set_vec(v, xyz) -> None:
    xyz.x, xyz.y, xyz.z = float(v[0]), float(v[1]), float(v[2])


def rot(q) -> np.ndarray:
    """R from a geometry_msgs/Quaternion; ValueError if it is not finite or has zero norm."""
    return so3.matrix_xyzw((q.x, q.y, q.z, q.w))


def state_from(odom, accel) -> State:
    """State from nav_msgs/Odometry (pose world, twist in the body frame) and an AccelerationEstimate
    (linear world, angular body)."""
    R = rot(odom.pose.pose.orientation)
    return State(p=vec(odom.pose.pose.position), v=R @ vec(odom.twist.twist.linear), a=vec(accel.linear), R=R,
                 omega=vec(odom.twist.twist.angular), psi=vec(accel.angular))


def reference_from(msg) -> Reference:
    return Reference(p=vec(msg.position), v=vec(msg.velocity), a=vec(msg.acceleration), j=vec(msg.jerk),
                     R=rot(msg.orientation), omega=vec(msg.angular_velocity), psi=vec(msg.angular_acceleration),
                     zeta=vec(msg.angular_jerk))
