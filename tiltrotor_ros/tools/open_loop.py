"""Open-loop hover: the plant node in lockstep against the echo commander (separate processes).

    python -m tiltrotor_ros.tools.open_loop [--duration 5] [--out DIR] [-- extra --ros-args for the plant]

The echo commander answers every tick with the hover allocation of the initial attitude, without
feedback: the vehicle holds still as long as nothing disturbs it. This is what scripts/run.sh flies
until the estimator, controller and allocator exist. Writes DIR/summary.json.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def fly(duration: float, plant_args=(), progress=True) -> dict:
    """Run plant + echo commander for ``duration`` s sim; return the plant's final status and truth."""
    from tiltrotor_ros.rosenv import ensure_local_ros_env

    ensure_local_ros_env()
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import Imu

    from tiltrotor_msgs.msg import PlantStatus
    from tiltrotor_ros.nodes.common import RELIABLE, stamp_to_ns

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("open_loop_listener", context=ctx)
    status, truth = [], []
    node.create_subscription(PlantStatus, "/sim/plant_status", status.append, RELIABLE)
    node.create_subscription(Odometry, "/sim/ground_truth", truth.append, RELIABLE)
    # an IMU subscriber: the plant starts (sim.lockstep_min_subscribers = 1) once this listener is matched
    imu = []
    node.create_subscription(Imu, "/pixhawk/imu", lambda m: imu.append(None), RELIABLE)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    echo = subprocess.Popen([sys.executable, "-m", "tiltrotor_ros.nodes.echo_commander"])
    wall0 = time.monotonic()
    plant = subprocess.Popen([sys.executable, "-m", "tiltrotor_ros.nodes.plant", "--ros-args",
                              "-p", f"sim.duration:={duration}", "-p", "sim.lockstep_min_subscribers:=1",
                              *plant_args])
    next_report = wall0 + 2.0
    try:
        while plant.poll() is None:
            ex.spin_once(timeout_sec=0.05)
            if progress and time.monotonic() > next_report and truth:
                t = stamp_to_ns(truth[-1].header.stamp) * 1e-9
                print(f"  sim {t:6.2f} / {duration:g} s", flush=True)
                next_report += 2.0
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
    finally:
        echo.terminate()
        echo.wait(timeout=20)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    wall = time.monotonic() - wall0
    if plant.returncode != 0 or not status or not truth:
        raise RuntimeError(f"the plant run failed (exit {plant.returncode}, {len(status)} status messages)")
    s = status[-1]
    pos = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] for m in truth])
    return {
        "completed": s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 >= duration - 1e-9,
        "sim_time_s": s.header.stamp.sec + s.header.stamp.nanosec * 1e-9,
        "wall_time_s": wall,
        "real_time_factor": s.real_time_factor,
        "commands_accepted": s.commands_accepted, "commands_rejected": s.commands_rejected,
        "commands_late": s.commands_late, "ticks_resent": s.ticks_resent, "failsafe": s.failsafe,
        "position_drift_max_m": float(np.abs(pos - pos[0]).max()),
    }


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = []
    if "--" in argv:
        i = argv.index("--")
        argv, extra = argv[:i], argv[i + 1:]
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=5.0, help="sim seconds")
    ap.add_argument("--out", type=Path, help="directory for summary.json")
    args = ap.parse_args(argv)
    print(f"open-loop hover: plant + echo commander, lockstep, {args.duration:g} s", flush=True)
    res = fly(args.duration, extra)
    res = {"job": "open_loop_hover", **res}
    print(f"done: {res['sim_time_s']:.2f} s sim in {res['wall_time_s']:.2f} s wall (RTF {res['real_time_factor']:.2f}),"
          f" {res['commands_accepted']} commands, max drift {res['position_drift_max_m']:.2e} m")
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "summary.json").write_text(json.dumps(res, indent=2))
        print(f"wrote {args.out / 'summary.json'}")
    return 0 if res["completed"] else 1


if __name__ == "__main__":
    sys.exit(main())
