# Singular translation: roll to 90 deg, translate along x_W and back, rotate about y_B, return level (paper section 6.1 (d)).
# Designed for this project from the paper's description (the paper prints no waypoints).
# Fields: t [s]; position [m, world ENU]; rpy_deg (absolute roll, pitch, yaw) or rotate_deg
# (turn of the body about its own axes since the previous waypoint, may exceed 180);
# stop: true holds the vehicle still at that waypoint.
name: d
description: 'Singular translation: roll to 90 deg, translate along x_W and back,
  rotate about y_B, return level (paper section 6.1 (d)).'
waypoints:
- t: 0.0
  position: [0, 0, 1.2]
  rpy_deg: [0, 0, 0]
- t: 4.0
  position: [0, 0, 1.2]
  rpy_deg: [90, 0, 0]
  stop: true
- t: 12.0
  position: [1.2, 0, 1.2]
  stop: true
- t: 24.0
  position: [-1.2, 0, 1.2]
  stop: true
- t: 28.0
  position: [0, 0, 1.2]
  stop: true
- t: 32.1
  position: [0, 0, 1.2]
  rotate_deg: [0, 90, 0]
  stop: true
- t: 36.1
  position: [0, 0, 1.2]
  rpy_deg: [0, 0, 0]
