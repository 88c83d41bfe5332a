#!/usr/bin/env bash
# Plant benchmark (issue: MuJoCo plant node): physics steps/s of MuJoCo alone, of the plant core, and
# of the plant node in lockstep against a trivial echo commander, in one run. Writes JSON.
#   scripts/bench_plant.sh [--sim-seconds 10] [--out bags/bench/plant.json]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh" >/dev/null
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
args=("$@")
case " $* " in *" --out "*) ;; *) args+=(--out "$root/bags/bench/plant_$(date +%Y%m%d-%H%M%S).json") ;; esac
exec python -m tiltrotor_ros.tools.bench_plant "${args[@]}"
