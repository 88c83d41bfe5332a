# Roll flip: a full 2 pi turn about x_B in hover (paper section 6.1 (f)).
# Designed for this project from the paper's description (the paper prints no waypoints).
# Fields: t [s]; position [m, world ENU]; rpy_deg (absolute roll, pitch, yaw) or rotate_deg
# (turn of the body about its own axes since the previous waypoint, may exceed 180);
# stop: true holds the vehicle still at that waypoint.
name: f
description: 'Roll flip: a full 2 pi turn about x_B in hover (paper section 6.1 (f)).'
waypoints:
- t: 0.0
  position: [0, 0, 1.5]
  rpy_deg: [0, 0, 0]
- t: 5.0
  position: [0, 0, 1.5]
- t: 10.0
  position: [0, 0, 1.5]
  rotate_deg: [360, 0, 0]
- t: 16.0
  position: [0, 0, 1.5]
