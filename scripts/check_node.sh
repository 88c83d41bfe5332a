#!/usr/bin/env bash
# Check a node of yours against the node contract (docs/contract.md), set-up first like every script:
#   scripts/check_node.sh ROLE 'COMMAND ...' [--bag BAG] [--out DIR] [--params-file F]
# ROLE: estimator | controller | allocator | trajectory. Exit 0 conforms, 1 does not (why), 2 bad input.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SETUP_QUIET=1 "$root/scripts/setup.sh" >&2   # shows set-up steps only when they run
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$root/bags/ros_log}"
exec python -m tiltrotor_ros.tools.check_node "$@"
