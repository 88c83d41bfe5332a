# Status of the state estimator (/nuc/estimator_status).

uint8 STATE_INITIALIZING = 0  # waiting for the first mocap pose and IMU samples
uint8 STATE_VALID = 1         # fusing mocap and IMU
uint8 STATE_COASTING = 2      # no recent mocap: IMU dead reckoning, covariance growing
uint8 STATE_INVALID = 3       # no mocap for longer than the configured limit: do not fly on this

# stamp: sim time of the newest fused measurement; frame_id: "world".
std_msgs/Header header

uint8 state

# Time since the last accepted mocap pose, s.
float64 time_since_mocap
# Square root of the largest eigenvalue of the position covariance, m, and of the attitude error
# covariance, rad.
float64 position_std
float64 attitude_std

# Normalised innovation squared of the last mocap correction (chi-square, 6 degrees of freedom).
float64 last_mocap_nis

# Counters since start-up.
uint32 imu_received
uint32 mocap_received
uint32 mocap_rejected_outliers
uint32 messages_dropped_invalid   # non-finite values, out-of-order, duplicate, future or stale stamps
uint32 resets
