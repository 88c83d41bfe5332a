#!/usr/bin/env bash
# The main job. Sets everything up on a fresh machine (scripts/setup.sh), then runs what exists of the
# OMAV stack and writes its output into a run directory.
#
# Today (foundation): the vehicle model only. Loads and validates params/*.yaml (plus any
# --params-file), builds the OMAV allocation model and writes vehicle.json and summary.json.
# Flying the default mission (plant, estimator, controller, allocator, trajectory, MCAP bag) arrives
# with the plant, estimator, controller and trajectory issues; this script will then start them.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

usage() {
  cat <<'USAGE'
usage: scripts/run.sh [--out DIR] [--params-file FILE ...]
  --out DIR           run directory (default bags/<date-time>_vehicle/)
  --params-file FILE  ROS 2 parameter file overriding params/*.yaml (repeatable)
USAGE
}
out=""
extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out="${2:?--out needs a directory}"; shift 2 ;;
    --params-file) extra+=(--params-file "${2:?--params-file needs a file}"); shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) echo "run.sh: unknown option '$1'" >&2; usage >&2; exit 2 ;;
  esac
done

"$root/scripts/setup.sh" >/dev/null
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
out="${out:-$root/bags/$(date +%Y%m%d-%H%M%S)_vehicle}"
mkdir -p "$out"
t0=$(date +%s.%N)
python -m tiltrotor_ros.tools.vehicle_report --out "$out" ${extra[@]+"${extra[@]}"}
python - "$out" "$t0" <<'PY'
import json, sys, time
out, t0 = sys.argv[1], float(sys.argv[2])
summary = {"job": "vehicle_report", "completed": True, "wall_time_s": round(time.time() - t0, 3),
           "outputs": ["vehicle.json"]}
open(f"{out}/summary.json", "w").write(json.dumps(summary, indent=2))
print(f"wrote {out}/summary.json")
PY
