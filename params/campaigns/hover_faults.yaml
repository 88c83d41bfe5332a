# Hover under each shipped off-nominal scenario, both controllers, two seeds: 28 missions of 10 s each
# (scripts/campaign.sh hover_faults), a few minutes per mission here.
name: hover_faults
description: Hover with every scenario of params/scenarios/ and without, LQRI and PID, seeds 0 and 1.
matrix:
  trajectories: [hover]
  controllers: [lqri, pid]
  seeds: [0, 1]
  scenarios: [nominal, mocap_dropout, rotor_damaged, rotor_failure, sensor_glitches, servo_stuck, wind_moderate]
