"""Hover without a trajectory: the plant node in lockstep with either the estimator, controller and
allocator (closed loop, holding the initial pose) or the echo commander (open loop, the hover command).

    python -m tiltrotor_ros.tools.hover [--duration 5] [--open-loop] [--out DIR] [-- ROS args for every node]

Every node is its own process. Shows progress, writes DIR/summary.json (tracking and estimation errors
against the plant's ground truth). A check of the graph without the trajectory publisher and the
recorder; the main job is tools/mission.py (scripts/run.sh).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from tiltrotor_ros.graph.processes import GraphStopped, exit_code
from tiltrotor_ros.graph.run import plant_figures, run_graph
from tiltrotor_ros.sim.metrics import attitude_errors, rmse, tracking_figures
from tiltrotor_ros.runtime.output import write_json

#: the nodes that close the loop here (no trajectory publisher: the controller holds its start pose)
LOOP_NODES = ("estimator", "controller", "allocator")


def _pose(m):
    p, q = m.pose.pose.position, m.pose.pose.orientation
    return np.array([p.x, p.y, p.z]), Rotation.from_quat([q.x, q.y, q.z, q.w])


def hover(duration: float, node_args=(), *, closed_loop=True, progress=True) -> dict:
    """Hold the initial pose for ``duration`` s sim (closed loop) or hover open loop; the summary figures."""
    from nav_msgs.msg import Odometry

    from tiltrotor_ros.nodes.base import stamp_to_ns

    nodes = {n: [] for n in LOOP_NODES} if closed_loop else {"echo_commander": []}
    # the listener waits for a publisher of each of its topics: open loop, nothing publishes an odometry
    topics = {"/sim/ground_truth": Odometry, **({"/nuc/odometry": Odometry} if closed_loop else {})}
    msgs, wall = run_graph(duration, nodes, node_args=node_args, topics=topics, progress=progress,
                           min_subscribers=1 if closed_loop else 0)
    truth, odom = msgs["/sim/ground_truth"], msgs.get("/nuc/odometry", [])
    p0, R0 = _pose(truth[0])
    poses = [_pose(m) for m in truth]
    errs = np.array([p for p, _ in poses]) - p0
    att = attitude_errors(Rotation.concatenate([R0] * len(poses)), Rotation.concatenate([R for _, R in poses]))
    res = {"mode": "closed_loop_hold" if closed_loop else "open_loop_hover", **plant_figures(msgs, wall, duration),
           **tracking_figures(errs, att)}
    if odom:
        tmap = {stamp_to_ns(m.header.stamp): p for m, (p, _) in zip(truth, poses)}
        e = np.array([_pose(m)[0] - tmap[stamp_to_ns(m.header.stamp)] for m in odom
                      if stamp_to_ns(m.header.stamp) in tmap])
        res["estimator_position_rmse_m"] = rmse(e)
    return res


def main(argv=None) -> int:
    """The ``hover`` tool (usage: module docstring); 0 when the flight completed, 1 otherwise, 130 / 143 interrupted."""
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = []
    if "--" in argv:
        i = argv.index("--")
        argv, extra = argv[:i], argv[i + 1:]
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=5.0, help="sim seconds")
    ap.add_argument("--open-loop", action="store_true", help="echo commander instead of the NUC nodes")
    ap.add_argument("--out", type=Path, help="directory for summary.json")
    args = ap.parse_args(argv)
    mode = "open loop (echo commander)" if args.open_loop else "closed loop (estimator, controller, allocator)"
    print(f"flying {args.duration:g} s, {mode}, lockstep", flush=True)
    try:
        res = hover(args.duration, extra, closed_loop=not args.open_loop)
    except GraphStopped as stop:
        print(f"hover: {stop}", file=sys.stderr)
        return exit_code(stop)
    print(f"done: {res['sim_time_s']:.2f} s sim in {res['wall_time_s']:.2f} s wall "
          f"(RTF {res['real_time_factor']:.2f}), "
          f"max position error {res['position_max_error_m'] * 1e3:.2f} mm")
    if args.out:
        write_json(args.out / "summary.json", res)
    return 0 if res["completed"] else 1


if __name__ == "__main__":
    sys.exit(main())
