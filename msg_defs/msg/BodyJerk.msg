# Jerk command of the controller, NUC internal (/nuc/jerk_command): the input u of the
# differential allocation (OMAV paper section 4, u = [B_j; B_zeta]).

# stamp: sim time of the state the command was computed from; frame_id: body frame ("base_link", FLU).
std_msgs/Header header

# Linear jerk B(j) = d/dt of the acceleration, expressed in the body frame, m/s^3.
geometry_msgs/Vector3 linear

# Angular jerk B(zeta) = d/dt of the angular acceleration, expressed in the body frame, rad/s^3.
geometry_msgs/Vector3 angular

# Time derivative of the body actuation wrench that realises this jerk in the current state
# (rigid-body jerk dynamics, OMAV paper eqs. 17-19): force rate in N/s, torque rate in N m/s,
# body frame. This is what the differential allocation (eq. 32) consumes.
geometry_msgs/Vector3 force_rate
geometry_msgs/Vector3 torque_rate
