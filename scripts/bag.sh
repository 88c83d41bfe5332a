#!/usr/bin/env bash
# Bag maintenance (set-up first, like every script):
#   scripts/bag.sh repair BAG [--dry-run]    rewrite a truncated bag (a killed recorder: no footer, summary or
#                                             metadata.yaml) into a complete one; the original is kept as
#                                             <name>.mcap.truncated. Exit 0 repaired / nothing to do,
#                                             1 writing failed, 2 bad input.
#   scripts/bag.sh snapshot BAG [--t S] [--out PNG]   the vehicle at one instant, drawn from the bag's /tf and
#                                             markers (PNG; default mid-run, into the run directory).
#   scripts/bag.sh judge RUN [--no-plots]     summary.json, the verdict and the plots of a run made anew from
#                                             its bag (also one recorded by an earlier version). Exit 0, 2 bad input.
# BAG: a run directory of scripts/run.sh, its bag/ directory or the .mcap file. docs/bags.md; --help for more.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SETUP_QUIET=1 "$root/scripts/setup.sh" >&2   # shows set-up steps only when they run
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
exec python -m tiltrotor_ros.tools.bag_tool "$@"
