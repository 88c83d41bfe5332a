# Cartwheel: roll to 90 deg, then two full turns about z_B while translating once around a 1 m circle (paper section 6.1 (e)).
# Designed for this project from the paper's description (the paper prints no waypoints).
# Fields: t [s]; position [m, world ENU]; rpy_deg (absolute roll, pitch, yaw) or rotate_deg
# (turn of the body about its own axes since the previous waypoint, may exceed 180);
# stop: true holds the vehicle still at that waypoint.
name: e
description: 'Cartwheel: roll to 90 deg, then two full turns about z_B while translating
  once around a 1 m circle (paper section 6.1 (e)).'
waypoints:
- t: 0.0
  position: [1.0, 0, 1.5]
  rpy_deg: [0, 0, 0]
- t: 4.0
  position: [1.0, 0, 1.5]
  rpy_deg: [90, 0, 0]
  stop: true
- t: 7.375
  position: [0.707, 0.707, 1.5]
  rotate_deg: [0, 0, 90]
- t: 10.75
  position: [0.0, 1.0, 1.5]
  rotate_deg: [0, 0, 90]
- t: 14.125
  position: [-0.707, 0.707, 1.5]
  rotate_deg: [0, 0, 90]
- t: 17.5
  position: [-1.0, 0.0, 1.5]
  rotate_deg: [0, 0, 90]
- t: 20.875
  position: [-0.707, -0.707, 1.5]
  rotate_deg: [0, 0, 90]
- t: 24.25
  position: [-0.0, -1.0, 1.5]
  rotate_deg: [0, 0, 90]
- t: 27.625
  position: [0.707, -0.707, 1.5]
  rotate_deg: [0, 0, 90]
- t: 31.0
  position: [1.0, -0.0, 1.5]
  rotate_deg: [0, 0, 90]
  stop: true
- t: 35.5
  position: [1.0, 0, 1.5]
  rpy_deg: [0, 0, 0]
