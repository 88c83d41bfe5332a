# The FAST-Hex (vehicle: fasthex) on its hop at three tilts of its propellers: scripts/campaign.sh
# examples/campaigns/fasthex_tilts.yaml. Each override is the flight's alpha, beta (sim/fasthex.py).
name: fasthex_tilts
description: The FAST-Hex's hop flown by its regulator at alpha, beta = 0/0 (the conventional hexarotor), 30/0 and 55/15 deg.
vehicle: fasthex
overrides:
  flat: {vehicle.fasthex.alpha_deg: 0.0, vehicle.fasthex.beta_deg: 0.0}
  tilt30: {vehicle.fasthex.alpha_deg: 30.0, vehicle.fasthex.beta_deg: 0.0}
  paper: {vehicle.fasthex.alpha_deg: 55.0, vehicle.fasthex.beta_deg: 15.0}
matrix:
  trajectories: [hop]
  overrides: [flat, tilt30, paper]
