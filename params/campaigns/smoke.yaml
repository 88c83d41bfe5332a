# Five short missions (hover, 10 s): both controllers, two seeds, and one LQRI with a softer position weight:
# the campaign machinery end to end in a few minutes (scripts/campaign.sh smoke).
name: smoke
description: Hover with LQRI and PID, two seeds, and LQRI with a softer position weight.
overrides:
  soft_position: {lqri.k_p: [20.0, 20.0, 20.0]}
matrix:
  trajectories: [hover]
  controllers: [lqri, pid]
  seeds: [0, 1]
missions:
  - {trajectory: hover, controller: lqri, seed: 0, override: soft_position}
