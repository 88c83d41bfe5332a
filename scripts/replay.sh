#!/usr/bin/env bash
# Replay a recorded run (set-up first, like every script):
#   scripts/replay.sh BAG [--rate 1.0] [--topics T,T]           every topic on its timeline, /clock included
#   scripts/replay.sh BAG --nuc [--nodes estimator,controller,allocator] [--out DIR] [--params-file F] [--check]
#                                                                 the Pixhawk/Vicon side into live NUC nodes,
#                                                                 their outputs compared with the recording
#   scripts/replay.sh BAG --video [--out FILE.mp4] [--fps 30] [--size 640x480]
#                                                                 the run rendered to an MP4 (docs/video.md)
# BAG: a run directory of scripts/run.sh, its bag/ directory or the .mcap file. --help for more.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SETUP_QUIET=1 "$root/scripts/setup.sh" >&2   # shows set-up steps only when they run
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$root/bags/ros_log}"
exec python -m tiltrotor_ros.tools.replay "$@"
