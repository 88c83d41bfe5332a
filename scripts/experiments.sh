#!/usr/bin/env bash
# The OMAV paper's experiments (section 6) in simulation: LQRI vs PID on (a)-(d), singularity handling on
# (d), the cartwheel (e), unwinding four wound arms on (a), roll and pitch flips; then a report
# (report.md + PNG + summary.json) into one directory. 20 runs of the whole graph (docs/experiments.md).
# --faults: the off-nominal set instead, 54 runs: each single rotor failure in hover and on (a), a stuck
# servo, a mocap dropout and wind, LQRI and PID, with the wrench envelopes of the faults (docs/scenarios.md).
# Each run is a task of the campaign engine (docs/campaigns.md): a local Ray, or a cluster with --address.
#   scripts/experiments.sh [--faults] [--out DIR] [--only ID,ID] [--reuse] [--list] [--address ADDR]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SETUP_QUIET=1 "$root/scripts/setup.sh" >&2   # shows set-up steps only when they run
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
cd "$root"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$root/bags/ros_log}"
exec python -m tiltrotor_ros.tools.experiments "$@"
