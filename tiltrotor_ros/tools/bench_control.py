"""Controller and allocator step times (no ROS), in closed loop with the plant core on a 1 m step.

    python -m tiltrotor_ros.tools.bench_control [--seconds 20] [--out FILE.json]

Prints median and 99th percentile of each step and of one control iteration (controller + allocator),
and their ratio to the 3 ms per control iteration the paper's onboard NUC i7 needs (section 6.5).
"""

from __future__ import annotations

import sys
import time

import numpy as np
from scipy.spatial.transform import Rotation

from tiltrotor_ros.core import params as P
from tiltrotor_ros.tools.common import finish, seconds_and_out
from tiltrotor_ros.core.allocation import DifferentialAllocator
from tiltrotor_ros.core.control import Reference, State, make_controller
from tiltrotor_ros.sim.plant import Plant

PAPER_ITERATION_S = 3e-3


def measure(kind: str, seconds: float) -> dict:
    params = P.load().with_overrides({"controller.type": kind})
    plant = Plant(params)
    ctl = make_controller(plant.vehicle, params)
    al = DifferentialAllocator.from_params(plant.vehicle, params)
    o = plant.observe()
    al.reset(o.rotor_speed, o.tilt_angle)
    ref = Reference.hold([1.0, 0.0, 1.0], np.eye(3))
    dt = 1.0 / params["sim.control_rate"]
    t_ctl, t_alloc = [], []
    for _ in range(int(seconds / dt)):
        s = State(o.position, o.velocity, o.acceleration, Rotation.from_quat(o.quat_xyzw).as_matrix(),
                  o.angular_velocity, o.angular_acceleration)
        t0 = time.perf_counter_ns()
        cmd = ctl.update(o.t, s, ref)
        t1 = time.perf_counter_ns()
        res = al.step(np.concatenate([cmd.force_rate, cmd.torque_rate]), dt)
        t2 = time.perf_counter_ns()
        t_ctl.append(t1 - t0)
        t_alloc.append(t2 - t1)
        plant.set_command(res.omega, res.alpha)
        o = plant.advance()
    c, a = np.array(t_ctl) * 1e-9, np.array(t_alloc) * 1e-9
    it = c + a
    return {"controller": kind, "iterations": len(c),
            "controller_median_s": float(np.median(c)), "controller_p99_s": float(np.percentile(c, 99)),
            "allocator_median_s": float(np.median(a)), "allocator_p99_s": float(np.percentile(a, 99)),
            "iteration_median_s": float(np.median(it)), "iteration_p99_s": float(np.percentile(it, 99)),
            "paper_iteration_s": PAPER_ITERATION_S,
            "ratio_paper_over_median": PAPER_ITERATION_S / float(np.median(it))}


def main(argv=None) -> int:
    args = seconds_and_out(__doc__, 20.0, "sim seconds per controller", argv, name="--seconds")
    rows = []
    print(f"{'controller':10s} {'ctl med':>9s} {'ctl p99':>9s} {'alloc med':>10s} {'alloc p99':>10s} "
          f"{'iter med':>9s} {'iter p99':>9s} {'3 ms / iter med':>16s}")
    for kind in ("lqri", "pid"):
        r = measure(kind, args.seconds)
        rows.append(r)
        us = lambda x: f"{x * 1e6:7.1f}us"  # noqa: E731
        print(f"{kind:10s} {us(r['controller_median_s'])} {us(r['controller_p99_s'])} "
              f"{us(r['allocator_median_s']):>10s} "
              f"{us(r['allocator_p99_s']):>10s} {us(r['iteration_median_s'])} {us(r['iteration_p99_s'])} "
              f"{r['ratio_paper_over_median']:15.1f}x", flush=True)
    return finish(args, rows)


if __name__ == "__main__":
    sys.exit(main())
