name: sensor_glitches
description: an IMU bias step at 2 s and a 0.1 s mocap latency spike for 1 s at 5 s
events:
  - {t: 2.0, kind: imu_bias_step, accel: [0.2, -0.1, 0.0], gyro: [0.0, 0.0, 0.01]}
  - {t: 5.0, kind: mocap_latency, duration: 1.0, latency: 0.1}
