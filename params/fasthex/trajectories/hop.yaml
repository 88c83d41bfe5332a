# A short FAST-Hex flight for tests and a first try: up 0.5 m and 0.5 m sideways with 20 deg of yaw in 2 s, held 1 s.
name: hop
description: FAST-Hex hop, 0.5 m up and across with 20 deg of yaw in 2 s, then held for 1 s.
waypoints:
- t: 0.0
  position: [0.0, 0.0, 0.0]
  rpy_deg: [0.0, 0.0, 0.0]
- t: 2.0
  position: [0.5, 0.0, 0.5]
  rpy_deg: [0.0, 0.0, 20.0]
  stop: true
- t: 3.0
  position: [0.5, 0.0, 0.5]
  rpy_deg: [0.0, 0.0, 20.0]
  stop: true
