#!/usr/bin/env bash
# Many missions of the main job from one campaign file (params/campaigns/*.yaml), each a task on Ray: a
# local Ray of this machine only by default (127.0.0.1, no dashboard, no usage statistics), a running
# cluster with --address. Output: DIR/runs/<id>/, campaign.csv, campaign.json, report.md, plots.
# Rerun with the same --out to resume (docs/campaigns.md).
#   scripts/campaign.sh FILE [--out DIR] [--address ADDR] [--cpus-per-mission N] [--node-timeout S]
#                       [--retry-failed] [--list]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SETUP_QUIET=1 "$root/scripts/setup.sh" >&2   # shows set-up steps only when they run
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
cd "$root"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$root/bags/ros_log}"
exec python -m tiltrotor_ros.tools.campaign "$@"
