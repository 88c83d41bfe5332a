# Fast figure-eight, tilt up to 30 deg (paper section 6.1 (c)).
# Designed for this project from the paper's description (the paper prints no waypoints).
# Fields: t [s]; position [m, world ENU]; rpy_deg (absolute roll, pitch, yaw) or rotate_deg
# (turn of the body about its own axes since the previous waypoint, may exceed 180);
# stop: true holds the vehicle still at that waypoint.
name: c
description: Fast figure-eight, tilt up to 30 deg (paper section 6.1 (c)).
waypoints:
- t: 0.0
  position: [0.0, 0.0, 1.3]
  rpy_deg: [0.0, 0.0, 0.0]
- t: 1.337
  position: [0.849, 0.6, 1.441]
  rpy_deg: [30.0, 16.971, 10.607]
- t: 2.675
  position: [1.2, 0.0, 1.5]
  rpy_deg: [0.0, 24.0, 15.0]
- t: 4.012
  position: [0.849, -0.6, 1.441]
  rpy_deg: [-30.0, 16.971, 10.607]
- t: 5.35
  position: [0.0, -0.0, 1.3]
  rpy_deg: [-0.0, 0.0, 0.0]
- t: 6.688
  position: [-0.849, 0.6, 1.159]
  rpy_deg: [30.0, -16.971, -10.607]
- t: 8.025
  position: [-1.2, 0.0, 1.1]
  rpy_deg: [0.0, -24.0, -15.0]
- t: 9.362
  position: [-0.849, -0.6, 1.159]
  rpy_deg: [-30.0, -16.971, -10.607]
- t: 10.7
  position: [-0.0, -0.0, 1.3]
  rpy_deg: [0.0, 0.0, 0.0]
