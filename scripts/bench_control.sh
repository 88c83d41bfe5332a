#!/usr/bin/env bash
# Controller and allocator step times (median, p99) and their ratio to the paper's 3 ms per control
# iteration. Writes JSON.   scripts/bench_control.sh [--seconds 20] [--out FILE.json]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh" >/dev/null
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
args=("$@")
case " $* " in *" --out "*) ;; *) args+=(--out "$root/bags/bench/control_$(date +%Y%m%d-%H%M%S).json") ;; esac
exec python -m tiltrotor_ros.tools.bench_control "${args[@]}"
