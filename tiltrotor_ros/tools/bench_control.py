"""Controller and allocator step times (no ROS), in closed loop with the plant core on a 1 m step.

    python -m tiltrotor_ros.tools.bench_control [--seconds 20] [--out FILE.json]

Prints median and 99th percentile of each step and of one control iteration (controller + allocator),
and their ratio to the 3 ms per control iteration the paper's onboard NUC i7 needs (section 6.5).
"""

from __future__ import annotations

import sys

from tiltrotor_ros import controllers
from tiltrotor_ros.sim.loop import step_times
from tiltrotor_ros.tools.common import finish, seconds_and_out

def main(argv=None) -> int:
    """The ``bench_control`` benchmark (usage: module docstring); returns 0."""
    args = seconds_and_out(__doc__, 20.0, "sim seconds per controller", argv, name="--seconds")
    rows = []
    print(f"{'controller':10s} {'ctl med':>9s} {'ctl p99':>9s} {'alloc med':>10s} {'alloc p99':>10s} "
          f"{'iter med':>9s} {'iter p99':>9s} {'3 ms / iter med':>16s}")
    for kind in controllers.names():
        r = step_times(kind, args.seconds)
        rows.append(r)
        us = lambda x: f"{x * 1e6:7.1f}us"  # noqa: E731
        print(f"{kind:10s} {us(r['controller_median_s'])} {us(r['controller_p99_s'])} "
              f"{us(r['allocator_median_s']):>10s} "
              f"{us(r['allocator_p99_s']):>10s} {us(r['iteration_median_s'])} {us(r['iteration_p99_s'])} "
              f"{r['ratio_paper_over_median']:15.1f}x", flush=True)
    return finish(args, rows)


if __name__ == "__main__":
    sys.exit(main())
