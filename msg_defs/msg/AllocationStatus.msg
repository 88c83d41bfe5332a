# Status of the differential actuator allocation (/nuc/allocation_status), one per control tick.

# stamp: sim time of the control tick; frame_id: body frame ("base_link", FLU).
std_msgs/Header header

# Condition number kappa(A_alpha) = sigma_max / sigma_min of the instantaneous allocation matrix at
# the commanded tilt angles (OMAV paper eq. 37); +inf when A_alpha loses rank. Dimensionless.
float64 condition_number

# Force efficiency index eta_f = |B f| / sum_i |B f_ri| of the commanded actuators (eq. 11), in [0, 1].
float64 force_efficiency

# Saturation flags, rotor order as in ActuatorCommand.msg.
bool[12] rotor_speed_saturated
bool[12] rotor_acceleration_saturated
bool[6] tilt_rate_saturated

# Secondary tasks that acted in the null space on this tick.
bool efficient_configuration_active
bool unwinding_active
bool singularity_bias_active

# |requested - achieved| wrench derivative after saturation: force part N/s, torque part N m/s.
float64 force_rate_error
float64 torque_rate_error

# Actuators the allocation no longer uses (allocation.fault_detection: the measured speeds and tilts of
# /pixhawk/actuator_state against the commands): a rotor as stopped, a tilt servo as stuck at its angle;
# latched. *_since: sim time in s when each was excluded, -1 while it is in use.
bool[12] rotor_excluded
bool[6] tilt_excluded
float64[12] rotor_excluded_since
float64[6] tilt_excluded_since
