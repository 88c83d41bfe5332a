#!/usr/bin/env bash
# The main job. Sets everything up on a fresh machine (scripts/setup.sh), then runs what exists of the
# OMAV stack and writes its output into a run directory.
#
# Today: everything but the trajectory publisher and the recorder. Validates params/*.yaml (plus any
# --params-file), writes the vehicle model's key figures (vehicle.json), then flies the closed loop
# (MuJoCo plant, estimator, controller, allocator: one process each, lockstep) holding the initial
# pose, and writes summary.json (tracking and estimation errors against the plant's ground truth).
# Flying the paper's trajectories and recording the MCAP bag arrive with the trajectory/main-job issue.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

usage() {
  cat <<'USAGE'
usage: scripts/run.sh [--out DIR] [--duration S] [--params-file FILE ...]
  --out DIR           run directory (default bags/<date-time>_hold/)
  --duration S        sim seconds of the flight (default 10)
  --open-loop         fly the plant against the echo commander instead (no feedback)
  --params-file FILE  ROS 2 parameter file overriding params/*.yaml (repeatable)
USAGE
}
out=""
duration=10
mode=()
extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out="${2:?--out needs a directory}"; shift 2 ;;
    --duration) duration="${2:?--duration needs seconds}"; shift 2 ;;
    --open-loop) mode=(--open-loop); shift ;;
    --params-file) extra+=(--params-file "${2:?--params-file needs a file}"); shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "run.sh: unknown option '$1'" >&2; usage >&2; exit 2 ;;
  esac
done

"$root/scripts/setup.sh" >/dev/null
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
out="${out:-$root/bags/$(date +%Y%m%d-%H%M%S)_hold}"
mkdir -p "$out"
python -m tiltrotor_ros.tools.vehicle_report --out "$out" ${extra[@]+"${extra[@]}"}
node_args=()   # every node gets the user's parameter files
for ((i = 1; i < ${#extra[@]}; i += 2)); do node_args+=(--params-file "${extra[$i]}"); done
export ROS_LOG_DIR="$out/ros_log"
python -m tiltrotor_ros.tools.fly --duration "$duration" ${mode[@]+"${mode[@]}"} --out "$out" \
  -- ${node_args[@]+"${node_args[@]}"}
