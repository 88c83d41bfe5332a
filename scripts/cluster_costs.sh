#!/usr/bin/env bash
# What a campaign costs on a Ray cluster against one node, measured on this machine (root: the cluster is made of
# network namespaces; docs/campaigns.md):
#   scripts/cluster_costs.sh [--campaign smoke] [--workers 2] [--profiles direct,wired,wifi,bad-wifi] [--out DIR]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SETUP_QUIET=1 "$root/scripts/setup.sh" >&2   # shows set-up steps only when they run
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
cd "$root"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$root/bags/ros_log}"
exec python -m tiltrotor_ros.tools.cluster_costs "$@"
