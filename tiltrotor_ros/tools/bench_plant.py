"""Plant benchmark: physics steps per second of MuJoCo alone, of the plant core, and of the plant node
in lockstep against the echo commander (separate processes), measured in one run on this machine.

    python -m tiltrotor_ros.tools.bench_plant [--sim-seconds 10] [--out FILE.json]
"""

from __future__ import annotations

import sys
import time

import mujoco

from tiltrotor_ros.core import params as P
from tiltrotor_ros.tools.common import finish, seconds_and_out
from tiltrotor_ros.sim.plant import Plant
from tiltrotor_ros.graph.run import plant_figures, run_graph


def bench_mujoco(params, steps: int) -> float:
    """Physics steps per second of plain mujoco.mj_step on the plant's model (fixed controls), over ``steps`` steps."""
    plant = Plant.from_params(params)           # same model and state; plain mj_step with fixed controls
    m, d = plant.model, plant.data
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return steps / (time.perf_counter() - t0)


def bench_core(params, ticks: int) -> float:
    """Physics steps per second of the plant core (no ROS) over ``ticks`` control ticks of a constant command."""
    plant = Plant.from_params(params)
    w, a = plant.cmd_rotor.copy(), plant.cmd_tilt.copy()
    t0 = time.perf_counter()
    for _ in range(ticks):
        plant.set_command(w, a)
        plant.advance()
    return ticks * plant.steps_per_tick / (time.perf_counter() - t0)


def bench_node(params, sim_seconds: float) -> tuple[float, float]:
    """(physics steps per second, real-time factor) of the plant node in lockstep against the echo commander, over
    ``sim_seconds`` s of sim time."""
    msgs, wall = run_graph(sim_seconds, {"echo_commander": []}, progress=False, min_subscribers=0)
    rtf = plant_figures(msgs, wall, sim_seconds)["real_time_factor"]
    return rtf * params["sim.physics_rate"], rtf


def main(argv=None) -> int:
    """The ``bench_plant`` benchmark (usage: module docstring); returns 0."""
    args = seconds_and_out(__doc__, 10.0, "simulated time per measurement", argv, name="--sim-seconds")
    params = P.load()
    rate = params["sim.physics_rate"]
    steps = int(args.sim_seconds * rate)
    print(f"plant benchmark: {args.sim_seconds:g} s sim per case, physics {rate:g} Hz", flush=True)
    mj = bench_mujoco(params, steps)
    print(f"  MuJoCo mj_step alone     {mj:12.0f} steps/s", flush=True)
    core = bench_core(params, int(args.sim_seconds * params["sim.control_rate"]))
    print(f"  plant core (no ROS)      {core:12.0f} steps/s", flush=True)
    node, rtf = bench_node(params, args.sim_seconds)
    print(f"  plant node + echo, lockstep {node:9.0f} steps/s  (real-time factor {rtf:.2f})", flush=True)
    res = {"physics_rate_hz": rate, "sim_seconds": args.sim_seconds,
           "mujoco_steps_per_s": mj, "plant_core_steps_per_s": core, "plant_node_lockstep_steps_per_s": node,
           "plant_node_real_time_factor": rtf,
           "ratio_core_over_mujoco": core / mj, "ratio_node_over_core": node / core,
           "ratio_node_over_mujoco": node / mj}
    print(f"  ratios: core/MuJoCo {res['ratio_core_over_mujoco']:.3f}, node/core {res['ratio_node_over_core']:.3f}, "
          f"node/MuJoCo {res['ratio_node_over_mujoco']:.4f}")
    return finish(args, res)


if __name__ == "__main__":
    sys.exit(main())
