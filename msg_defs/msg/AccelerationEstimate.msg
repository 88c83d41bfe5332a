# Acceleration estimate of the estimator (/nuc/acceleration), from the Savitzky-Golay filter
# (OMAV paper section 5.3). The two vectors are in different frames, as the jerk-level LQRI uses them.

# stamp: sim time of the newest IMU sample used (the estimate itself lags by savgol_delay);
# frame_id: "world" (applies to `linear`; `angular` is in the body frame "base_link").
std_msgs/Header header

# Linear acceleration of the body origin W a, world frame (ENU), gravity removed, m/s^2.
geometry_msgs/Vector3 linear

# Angular acceleration B psi_WB, body frame (FLU), rad/s^2.
geometry_msgs/Vector3 angular

# Group delay of the causal Savitzky-Golay estimate at low frequency, s.
float64 savgol_delay
