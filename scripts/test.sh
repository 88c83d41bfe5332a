#!/usr/bin/env bash
# The test suite, in two tiers. Performs the set-up first (scripts/setup.sh is idempotent: ~1 s when nothing
# changed), then runs pytest in the project environment (DDS on localhost, a domain ID of its own per worker).
#
#   scripts/test.sh            the default tier: every behaviour, the short way (two workers; about 10 min)
#   scripts/test.sh --full     the long checks only (tests marked full: soaks, paper-size sweeps, many starts)
#
# Extra arguments go to pytest, e.g. scripts/test.sh -k vehicle -x, or test/test_plant.py (files or node ids
# instead of the whole test/ folder); -n 0 runs in one process. A progress line comes every 30 s, the 15 slowest
# tests are listed at the end, and the whole default tier fails when it takes longer than its limit (12 min on
# the reference machine, scaled by a calibration loop timed in the same run: test/suite.py).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
cd "$root"
echo "test.sh: ROS_DOMAIN_ID=$ROS_DOMAIN_ID ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE"
workers=$(( $(nproc) < 2 ? $(nproc) : 2 ))
# one BLAS / OpenMP thread per process: the workers already fill the cores, and a pool of its own in each (the
# optimisers' linear algebra) oversubscribes them: beside two CPU hogs, two FAST-Hex OCP tests took 134 s with
# the libraries' own pools and 37 s with one thread each
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}" OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}" \
  MKL_NUM_THREADS="${MKL_NUM_THREADS:-1}"
# a path (test/..., test/file.py::name) given in place of the whole folder; the value of an option is not one
paths=0 own_workers=0 prev=""
for a in "$@"; do
  case "$prev" in -k|-m|-p|-n|-o|--deselect|--ignore) prev="$a"; continue ;; esac
  case "$a" in
    -n|-n*|--numprocesses*|-p|-pno:*) own_workers=1 ;;
    -*) ;;
    *) [ -e "${a%%::*}" ] && paths=1 ;;
  esac
  prev="$a"
done
extra=()
[ "$own_workers" -eq 0 ] && extra+=(-n "$workers")
if [ "$#" -eq 0 ]; then
  export TILTROTOR_SUITE_GUARD=1           # the whole default tier: its length is checked (test/suite.py)
fi
[ "$paths" -eq 0 ] && set -- "$@" test
set +e
python -m pytest -p no:cacheprovider --durations=15 "${extra[@]}" "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
  echo "test.sh: pytest collected no tests: that is a failure here (check the selection or test/)" >&2
  exit 1
fi
exit "$rc"
