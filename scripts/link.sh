#!/usr/bin/env bash
# The link between the two hosts of a split graph (set-up first, like every script; docs/hosts.md):
#   scripts/link.sh profiles                                  the shipped link profiles (params/links/)
#   scripts/link.sh netem apply --profile wifi --dev eth1     put one on an interface with tc netem (root)
#   scripts/link.sh netem clear --dev eth1
#   scripts/link.sh relay --profile wifi --between vA,vB      the same in user space, between two interfaces
#   scripts/link.sh study [--profiles one-host,direct,wired,wifi,bad-wifi] [--modes lockstep,realtime] [--out DIR]
#                                                             the mission on two hosts of this machine (network
#                                                             namespaces, root) over each profile: report.md
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SETUP_QUIET=1 "$root/scripts/setup.sh" >&2   # shows set-up steps only when they run
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
cd "$root"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$root/bags/ros_log}"
exec python -m tiltrotor_ros.tools.link "$@"
