# Figure-eight with varying height and attitude, tilt up to 30 deg (paper section 6.1 (a)).
# Designed for this project from the paper's description (the paper prints no waypoints).
# Fields: t [s]; position [m, world ENU]; rpy_deg (absolute roll, pitch, yaw) or rotate_deg
# (turn of the body about its own axes since the previous waypoint, may exceed 180);
# stop: true holds the vehicle still at that waypoint.
name: a
description: Figure-eight with varying height and attitude, tilt up to 30 deg (paper
  section 6.1 (a)).
waypoints:
- t: 0.0
  position: [0.0, 0.0, 1.3]
  rpy_deg: [0.0, 0.0, 0.0]
- t: 2.45
  position: [0.65, 0.606, 1.45]
  rpy_deg: [25.981, 12.0, 10.0]
- t: 4.9
  position: [1.126, 0.606, 1.56]
  rpy_deg: [25.981, 20.785, 17.321]
- t: 7.35
  position: [1.3, 0.0, 1.6]
  rpy_deg: [0.0, 24.0, 20.0]
- t: 9.8
  position: [1.126, -0.606, 1.56]
  rpy_deg: [-25.981, 20.785, 17.321]
- t: 12.25
  position: [0.65, -0.606, 1.45]
  rpy_deg: [-25.981, 12.0, 10.0]
- t: 14.7
  position: [0.0, -0.0, 1.3]
  rpy_deg: [-0.0, 0.0, 0.0]
- t: 17.15
  position: [-0.65, 0.606, 1.15]
  rpy_deg: [25.981, -12.0, -10.0]
- t: 19.6
  position: [-1.126, 0.606, 1.04]
  rpy_deg: [25.981, -20.785, -17.321]
- t: 22.05
  position: [-1.3, 0.0, 1.0]
  rpy_deg: [0.0, -24.0, -20.0]
- t: 24.5
  position: [-1.126, -0.606, 1.04]
  rpy_deg: [-25.981, -20.785, -17.321]
- t: 26.95
  position: [-0.65, -0.606, 1.15]
  rpy_deg: [-25.981, -12.0, -10.0]
- t: 29.4
  position: [-0.0, -0.0, 1.3]
  rpy_deg: [0.0, 0.0, 0.0]
