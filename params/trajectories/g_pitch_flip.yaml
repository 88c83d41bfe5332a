# Pitch flip: a full 2 pi turn about y_B in hover (paper section 6.1 (g)).
# Designed for this project from the paper's description (the paper prints no waypoints).
# Fields: t [s]; position [m, world ENU]; rpy_deg (absolute roll, pitch, yaw) or rotate_deg
# (turn of the body about its own axes since the previous waypoint, may exceed 180);
# stop: true holds the vehicle still at that waypoint.
name: g
description: 'Pitch flip: a full 2 pi turn about y_B in hover (paper section 6.1 (g)).'
waypoints:
- t: 0.0
  position: [0, 0, 1.5]
  rpy_deg: [0, 0, 0]
- t: 2.0
  position: [0, 0, 1.5]
- t: 6.0
  position: [0, 0, 1.5]
  rotate_deg: [0, 360, 0]
- t: 8.0
  position: [0, 0, 1.5]
