#!/usr/bin/env bash
# The whole test suite. Performs the set-up first (scripts/setup.sh is idempotent: ~1 s when nothing
# changed), then runs pytest in the project environment (DDS on localhost, a domain ID of its own).
# Extra arguments go to pytest, e.g. scripts/test.sh -k vehicle -x. The 15 slowest tests are listed at the end.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
# shellcheck disable=SC1091
source "$root/scripts/env.sh"
cd "$root"
echo "test.sh: ROS_DOMAIN_ID=$ROS_DOMAIN_ID ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE"
set +e
python -m pytest -p no:cacheprovider --durations=15 "$@" test
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
  echo "test.sh: pytest collected no tests: that is a failure here (check the selection or test/)" >&2
  exit 1
fi
exit "$rc"
