# State estimator (EKF + Savitzky-Golay), ROS 2 parameter file. These are the filter's assumed noise
# figures; the plant's true sensor noise is set separately in sim.yaml (defaults equal).
/**:
  ros__parameters:
    estimator:
      accel_noise_density: 2.0e-3      # m/s^2/sqrt(Hz), as sim.imu (the ADIS16448 of EuRoC).
      gyro_noise_density: 1.6968e-4    # rad/s/sqrt(Hz).
      accel_bias_random_walk: 3.0e-3   # m/s^3/sqrt(Hz).
      gyro_bias_random_walk: 1.9393e-5 # rad/s^2/sqrt(Hz).
      mocap_position_std: 5.0e-4       # m.
      mocap_attitude_std: 1.7e-3       # rad.
      mocap_latency: 0.02              # s, compensated by buffering states and re-propagating.
      outlier_chi2_threshold: 27.86    # chi-square quantile 0.9999 for 6 degrees of freedom.
      outlier_reset_count: 10          # consecutive rejected poses (0.5 s at 20 Hz) -> reset to mocap.
      coast_after: 0.15                # s without mocap: COASTING (three missed 20 Hz poses).
      invalid_after: 1.0               # s without mocap: INVALID.
      align_at_rest: true              # the plant starts hovering still (a real OMAV sits on the ground
                                       # before take-off): the first IMU sample gives the initial biases.
                                       # Without it a 0.2 m/s^2 turn-on accelerometer bias costs ~36 mm
                                       # during the first second of hover (seed 0).
      buffer_time: 0.5                 # s of IMU history for delayed poses (latency 0.02 s + margin).
      reentry_blend_time: 0.2          # s: published estimate blends into the corrected one after a
                                       # dropout (converged to 1% within 1 s).
      reentry_max_jump: 0.002          # m per IMU sample at most while blending (0.2 m/s at 100 Hz).
      max_future: 0.5                  # s: an IMU stamp this far past the previous one is dropped.
      savgol_window: 7                 # IMU samples (0.06 s at 100 Hz). ASSUMPTION: section 5.3 gives the
                                       # order (first) but no window; 11 (50 ms derivative lag) left
                                       # 2.35 deg attitude RMSE on the pitch flip (g) with PID, 7 gives 1.25.
      savgol_order: 1                  # Section 5.3: first-order Savitzky-Golay filter.
