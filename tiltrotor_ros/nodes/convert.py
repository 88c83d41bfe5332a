"""Wire-layer views (tiltrotor_ros/bagio/wire.py) to core objects (quaternions: x, y, z, w in messages and scipy)."""

from __future__ import annotations

from tiltrotor_ros.core import so3
from tiltrotor_ros.core.control import Reference, State


def state_from(odom, accel) -> State:
    """State from the views of a nav_msgs/Odometry (pose world, twist in the body frame) and an
    AccelerationEstimate (linear world, angular body); ValueError for a quaternion that is not finite or has
    zero norm."""
    R = so3.matrix_xyzw(odom.pose.pose.orientation)
    twist = odom.twist.twist
    return State(p=odom.pose.pose.position, v=R @ twist.linear, a=accel.linear, R=R, omega=twist.angular,
                 psi=accel.angular)


def reference_from(msg) -> Reference:
    """Reference from the view of a FullStateReference; ValueError for a bad quaternion."""
    return Reference(p=msg.position, v=msg.velocity, a=msg.acceleration, j=msg.jerk,
                     R=so3.matrix_xyzw(msg.orientation), omega=msg.angular_velocity, psi=msg.angular_acceleration,
                     zeta=msg.angular_jerk)
