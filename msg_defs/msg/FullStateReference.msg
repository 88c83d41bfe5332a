# Full-state reference of the trajectory publisher (/nuc/reference), sampled at 100 Hz.
# Position quantities in the world frame (ENU); angular quantities of the reference body frame
# with respect to the world, expressed in the world frame (as W omega_WBd in OMAV paper eq. 21).

# stamp: sim time at which this reference applies; frame_id: world frame ("world", ENU).
std_msgs/Header header

# Reference position W p_d, m.
geometry_msgs/Point position
# Reference attitude R_WBd as a unit quaternion, order x, y, z, w.
geometry_msgs/Quaternion orientation

# Reference linear velocity, acceleration and jerk in the world frame: m/s, m/s^2, m/s^3.
geometry_msgs/Vector3 velocity
geometry_msgs/Vector3 acceleration
geometry_msgs/Vector3 jerk

# Reference angular velocity, acceleration and jerk of the reference body frame, world frame:
# rad/s, rad/s^2, rad/s^3.
geometry_msgs/Vector3 angular_velocity
geometry_msgs/Vector3 angular_acceleration
geometry_msgs/Vector3 angular_jerk
