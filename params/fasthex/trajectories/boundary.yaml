# The FAST-Hex paper's boundary problem (section IV): at rest at the origin, at rest at [4, 6, 8] m with 45 deg of
# yaw 15 s later; one rest-to-rest segment (core/trajectory.py: septic position, the attitude's rest-to-rest
# profile). What the regulator tracks in the paper's closed-loop comparison (scripts/fasthex.sh flown).
name: boundary
description: The FAST-Hex paper's boundary problem, origin to [4, 6, 8] m and 45 deg of yaw in 15 s, rest to rest.
waypoints:
- t: 0.0
  position: [0.0, 0.0, 0.0]
  rpy_deg: [0.0, 0.0, 0.0]
- t: 15.0
  position: [4.0, 6.0, 8.0]
  rpy_deg: [0.0, 0.0, 45.0]
  stop: true
