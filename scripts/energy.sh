#!/usr/bin/env bash
# Planned against flown energy (docs/energy.md), a report under bags/energy/<subcommand>_<date-time>/ (or --out DIR):
#   scripts/energy.sh omav   the OMAV's minimum-energy flight between two waypoints of trajectory (a), planned with
#                            the FAST-Hex paper's method, against the minimum-snap one of the same duration, both
#                            flown by the graph (~1 min)
#   scripts/energy.sh fasthex the FAST-Hex's regulator on the paper's boundary problem against the minimum-energy
#                            optimum, and the optima flown closed loop (--ocp DIR: reuse scripts/fasthex.sh energy's
#                            optima; else they are solved, ~15 min)
#   scripts/energy.sh flown  both of the above, one report (docs/fasthex_flown.md)
# `scripts/energy.sh SUBCOMMAND --help` lists the options.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
what="${1:-}"
case "$what" in
  omav|fasthex|flown) ;;
  -h|--help|"") sed -n '2,11p' "$0" | sed 's/^# \{0,1\}//'; [ -n "$what" ]; exit $? ;;
  *) echo "energy.sh: unknown subcommand '$what' (omav | fasthex | flown)" >&2; exit 2 ;;
esac
SETUP_QUIET=1 "$root/scripts/setup.sh" >&2   # shows set-up steps only when they run
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
cd "$root"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$root/bags/ros_log}"
exec python -m tiltrotor_ros.tools.energy_flights "$@"
