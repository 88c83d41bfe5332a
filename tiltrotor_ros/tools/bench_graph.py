"""The whole graph's speed, in one run on this machine (scripts/bench.sh graph).

    python -m tiltrotor_ros.tools.bench_graph [--trajectory a_figure_eight] [--seconds 20]
        [--nuc-process one|per-node] [--out FILE.json]

1. The main job's graph (plant, the NUC nodes in one process or each in its own, recorder, visualisation;
   lockstep, LQRI) flies the trajectory: its real-time factor (sim time / wall time from the first tick,
   the plant's own figure) and every process's share of the CPU time used in the flight.
2. The messaging floor: the same nodes, topics, message types, rates, QoS, handshake and recorder with
   trivial nodes (stand_ins/trivial.py: no physics, no math; each its own process; no visualisation), same
   duration, moving their messages over the wire layer as the real nodes do: its RTF and CPU shares.
   The ratio floor / graph says how much of the graph's time is physics and math.
3. The same floor with rclpy message objects (trivial nodes --objects), the object API's floor; floor /
   floor_objects says what the wire layer saves.
4. The same mission without ROS: plant core, estimator, controller and allocator in one loop
   (sim/loop.py), its RTF; graph / no-ROS says what the messaging costs.
5. Controller and allocator step times without ROS (tools/bench_control.py, --seconds of flight each),
   against the paper's 3 ms per control iteration.
Prints a table; writes JSON with every figure. Keys kept stable for scripts: graph.real_time_factor,
floor.real_time_factor, floor_objects.real_time_factor, no_ros.real_time_factor,
step_times.<controller>.controller_median_us and .allocator_median_us.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path

from tiltrotor_ros import controllers
from tiltrotor_ros.runtime.output import write_json

TRIVIAL = ("plant", "estimator", "controller", "allocator", "trajectory")


def fly_graph(trajectory: str, trivial: bool, tmp: Path, nuc_process="one", objects=False) -> dict:
    """One flight of ``trajectory``: the real graph with its visualisation, or (``trivial``) the trivial nodes
    over the wire layer or (``objects``) with rclpy message objects, without visualisation."""
    from tiltrotor_ros.graph.run import plant_figures, run_graph
    from tiltrotor_ros.graph.mission import MissionSpec, composed, min_subscribers

    spec = MissionSpec.build(trajectory, viz=not trivial)            # the floors: the control graph only
    traj = spec.trajectory
    out = tmp / (("trivial_objects" if objects else "trivial") if trivial else "graph")
    common, nodes = spec.node_args(out)
    modules = {n: ["tiltrotor_ros.stand_ins.trivial", n, *(["--objects"] if objects else [])]
               for n in TRIVIAL} if trivial else None
    cpu: dict = {}
    compose = () if trivial else composed(nuc_process, viz=True)
    msgs, wall = run_graph(traj.duration, nodes, node_args=common, progress=True,
                           min_subscribers=min_subscribers(compose),
                           modules=modules, cpu=cpu, compose=compose)
    figs = plant_figures(msgs, wall, traj.duration)
    used = {n: cpu["end"][n] - cpu["start"].get(n, 0.0) for n in cpu.get("end", {})}
    total = sum(used.values())
    flight_wall = figs["sim_time_s"] / figs["real_time_factor"] if figs["real_time_factor"] > 0 else float("nan")
    return {"trivial_nodes": trivial, "nuc_process": "per-node" if trivial else nuc_process,
            "messages": "objects" if objects else "wire", "viz": not trivial,
            "completed": figs["completed"], "sim_time_s": figs["sim_time_s"],
            "real_time_factor": figs["real_time_factor"], "flight_wall_s": flight_wall,
            "cpu_s": used, "cpu_share": {n: v / total for n, v in used.items()},
            "cpu_cores_used": total / flight_wall if flight_wall > 0 else float("nan")}


def fly_no_ros(trajectory: str) -> dict:
    """The same mission in one loop without ROS (sim/loop.py, with the estimator): its RTF."""
    import time

    from tiltrotor_ros.core import params as P
    from tiltrotor_ros.core.trajectory import load_trajectory
    from tiltrotor_ros.nodes.trajectory import resolve
    from tiltrotor_ros.sim.loop import simulate

    traj = load_trajectory(resolve(trajectory))
    params = P.load().with_overrides({**traj.start(), "controller.type": "lqri"})
    t0 = time.perf_counter()
    ticks, _ = simulate(params, traj.duration, traj.sample, estimator=True)
    wall = time.perf_counter() - t0
    sim = ticks[-1].obs.t if ticks else 0.0
    return {"sim_time_s": sim, "wall_time_s": wall, "real_time_factor": sim / wall if wall > 0 else float("nan"),
            "ticks": len(ticks), "ms_per_tick": wall / max(len(ticks), 1) * 1e3}


def main(argv=None) -> int:
    """The ``bench_graph`` benchmark (usage: module docstring); 0 when the three graph flights completed, else 1."""
    from tiltrotor_ros.sim.loop import step_times

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trajectory", default="a_figure_eight")
    ap.add_argument("--seconds", type=float, default=20.0, help="sim seconds per controller for the step times")
    ap.add_argument("--nuc-process", choices=("one", "per-node"), default="one",
                    help="the graph's NUC nodes in one process (default, as scripts/run.sh) or each in its own")
    ap.add_argument("--out", type=Path, help="JSON file for the figures")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="bench_graph_"))
    try:
        print(f"1/5 the graph on {args.trajectory} (lockstep, LQRI, NUC nodes: {args.nuc_process}, visualisation "
              f"on, {os.cpu_count()} cores)", flush=True)
        graph = fly_graph(args.trajectory, False, tmp, args.nuc_process)
        print("2/5 the messaging floor: the control graph's topology with trivial nodes, over the wire layer",
              flush=True)
        floor = fly_graph(args.trajectory, True, tmp)
        print("3/5 the object API's floor: the same trivial nodes with rclpy message objects", flush=True)
        floor_objects = fly_graph(args.trajectory, True, tmp, objects=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)           # the bags of a benchmark are not kept
    print("4/5 the same mission without ROS (one loop)", flush=True)
    no_ros = fly_no_ros(args.trajectory)
    print("5/5 controller and allocator step times (no ROS)", flush=True)
    steps = {kind: step_times(kind, args.seconds) for kind in controllers.names()}
    for s in steps.values():
        s["controller_median_us"] = s["controller_median_s"] * 1e6
        s["allocator_median_us"] = s["allocator_median_s"] * 1e6
    ratio = floor["real_time_factor"] / graph["real_time_factor"]
    res = {"trajectory": args.trajectory, "cores": os.cpu_count(), "graph": graph, "floor": floor,
           "floor_objects": floor_objects, "no_ros": no_ros, "floor_over_graph_rtf": ratio,
           "floor_over_floor_objects_rtf": floor["real_time_factor"] / floor_objects["real_time_factor"],
           "graph_over_no_ros_rtf": graph["real_time_factor"] / no_ros["real_time_factor"],
           "step_times": steps}
    print()
    fo = floor_objects
    print(f"{'':22s} {'graph':>10s} {'floor':>10s} {'objects':>10s} {'no ROS':>10s}")
    print(f"{'real-time factor':22s} {graph['real_time_factor']:10.2f} {floor['real_time_factor']:10.2f} "
          f"{fo['real_time_factor']:10.2f} {no_ros['real_time_factor']:10.2f}")
    print(f"{'':22s} floor / graph = {ratio:.2f}, graph / no ROS = {res['graph_over_no_ros_rtf']:.2f}, "
          f"floor / floor_objects = {res['floor_over_floor_objects_rtf']:.2f}")
    print(f"{'flight wall time [s]':22s} {graph['flight_wall_s']:10.1f} {floor['flight_wall_s']:10.1f} "
          f"{fo['flight_wall_s']:10.1f}")
    print(f"{'CPU cores busy':22s} {graph['cpu_cores_used']:10.2f} {floor['cpu_cores_used']:10.2f} "
          f"{fo['cpu_cores_used']:10.2f}")
    for n in sorted(set(graph["cpu_share"]) | set(floor["cpu_share"]), key=lambda n: -graph["cpu_share"].get(n, 0)):
        print(f"  CPU share {n:12s} {graph['cpu_share'].get(n, 0) * 100:9.1f}% "
              f"{floor['cpu_share'].get(n, 0) * 100:9.1f}% {fo['cpu_share'].get(n, 0) * 100:9.1f}%   "
              f"({graph['cpu_s'].get(n, 0):.1f} s, {floor['cpu_s'].get(n, 0):.1f} s, {fo['cpu_s'].get(n, 0):.1f} s)")
    for s in steps.values():
        print(f"step times {s['controller']:5s}: controller median {s['controller_median_s'] * 1e6:.0f} us "
              f"(p99 {s['controller_p99_s'] * 1e6:.0f}), allocator median {s['allocator_median_s'] * 1e6:.0f} us "
              f"(p99 {s['allocator_p99_s'] * 1e6:.0f}); paper 3 ms / iteration median = "
              f"{s['ratio_paper_over_median']:.1f}x")
    if args.out:
        write_json(args.out, res)
    return 0 if graph["completed"] and floor["completed"] and fo["completed"] else 1


if __name__ == "__main__":
    sys.exit(main())
