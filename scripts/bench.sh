#!/usr/bin/env bash
# Benchmarks, each measured in one run on this machine, printing ratios and writing JSON under
# bags/bench/ (or --out FILE):
#   scripts/bench.sh plant   [--sim-seconds 10]  MuJoCo alone, plant core, plant node in lockstep vs echo
#   scripts/bench.sh control [--seconds 20]      controller and allocator step times vs the paper's 3 ms
#   scripts/bench.sh graph   [--trajectory a_figure_eight]  whole graph RTF vs the messaging floor, CPU per node
#   scripts/bench.sh jitter  [--seconds 30]      how late the machine wakes a sleeping process (real time's floor)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
what="${1:-}"
case "$what" in
  plant|control|graph|jitter) shift ;;
  -h|--help|"") sed -n '2,7p' "$0" | sed 's/^# \{0,1\}//'; [ -n "$what" ]; exit $? ;;
  *) echo "bench.sh: unknown benchmark '$what' (plant | control | graph | jitter)" >&2; exit 2 ;;
esac
SETUP_QUIET=1 "$root/scripts/setup.sh" >&2   # shows set-up steps only when they run
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
args=("$@")
case " $* " in *" --out "*|*" --out="*) ;; *) args+=(--out "$root/bags/bench/${what}_$(date +%Y%m%d-%H%M%S).json") ;; esac
exec python -m "tiltrotor_ros.tools.bench_$what" "${args[@]}"
