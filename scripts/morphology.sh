#!/usr/bin/env bash
# Morphology design tool (OMAV paper section 3): force/torque envelopes, efficiency index, mass and
# inertia, the optimisation of eqs. (13)/(14), the beta sweep (Fig. 3) and Tables 2-3.
#   scripts/morphology.sh evaluate|optimize|sweep|compare [options]      (each with --help)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SETUP_QUIET=1 "$root/scripts/setup.sh" >&2   # shows set-up steps only when they run
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
cd "$root"
exec python -m tiltrotor_ros.studies.morphology.cli "$@"
