# Hover in place at 1.3 m for 10 s, level (this project's; the start of the paper's trajectories).
# For fault scenarios flown without a manoeuvre (scripts/experiments.sh --faults).
name: hover
description: Hover in place at 1.3 m, level, for 10 s.
waypoints:
- t: 0.0
  position: [0.0, 0.0, 1.3]
  rpy_deg: [0.0, 0.0, 0.0]
- t: 10.0
  position: [0.0, 0.0, 1.3]
  rpy_deg: [0.0, 0.0, 0.0]
  stop: true
