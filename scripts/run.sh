#!/usr/bin/env bash
# The main job: set everything up (scripts/setup.sh), then fly a trajectory with the whole graph, one
# process per node (MuJoCo plant, estimator, controller, allocator, trajectory publisher, recorder),
# in lockstep, and write the run directory: bag/ (MCAP of every topic + metadata.yaml), summary.json,
# tracking.png, errors.png, actuators.png. Default: trajectory (a) with LQRI. The last line is the verdict
# (TRACKED, DEGRADED or LOST and why; params/verdict.yaml), or STOPPED and why. Exit: 0 completed (tracked or
# degraded), 4 lost, 1 did not complete otherwise (a node died, the graph stalled), 130 / 143 interrupted by
# SIGINT / SIGTERM (the bag is finished and summary.json written all the same), 2 bad input.
#   scripts/run.sh [--vehicle omav|fasthex] [--trajectory NAME|FILE] [--controller lqri|pid] [--seed N] [--out DIR]
#                  [--realtime]
#                  [--singularity on|off] [--unwinding on|off] [--params-file FILE ...]
#                  [--scenario NAME|FILE] [--viz on|off] [--video [--video-fps N] [--video-size WxH]]
#                                                                                        (--help for more)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SETUP_QUIET=1 "$root/scripts/setup.sh" >&2   # shows set-up steps only when they run
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
cd "$root"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$root/bags/ros_log}"
exec python -m tiltrotor_ros.tools.mission "$@"
