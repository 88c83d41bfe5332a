"""Every node program stops when the supervisor tells it to. Each is started 3 times in the default tier, 30 in the
full one (TILTROTOR_TEST_STOPS=N for another count; 50 take about 6 min) and sent SIGTERM at a random moment of its
first second (loading its parameters, in the start-up handshake, or running), three programs at a time,
beside a CPU hog, with /clock ticking at 500 Hz (the trajectory node answers each one, the recorder records
it). Each start must end within the supervisor's patience (graph/processes.py, 10 s) with exit 0 and no
traceback.

The starts are forks of one process per program that imported it once (test/stop_loop.py); the moments are
drawn from TILTROTOR_TEST_SEED (default 0)."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock

from tiltrotor_ros.graph.compose import COMPOSABLE
from tiltrotor_ros.nodes.topics import RELIABLE, TOPICS

LOOP = Path(__file__).resolve().parent / "stop_loop.py"
STARTS = os.environ.get("TILTROTOR_TEST_STOPS")
SEED = int(os.environ.get("TILTROTOR_TEST_SEED", "0"))
PRELOAD = ",".join(m for m, _ in COMPOSABLE.values())       # what a composed process imports when it starts
# the plant waits for more subscribers than ever come: it stays in its start-up wait (its stop in flight ends
# every flown test); the others get the graph's parameters as a run gives them
PROGRAMS = {
    "plant": ["tiltrotor_ros.nodes.plant", "--ros-args", "-p", "sim.lockstep_min_subscribers:=99"],
    "estimator": ["tiltrotor_ros.nodes.estimator", "--ros-args"],
    "controller": ["tiltrotor_ros.nodes.controller", "--ros-args"],
    "allocator": ["tiltrotor_ros.nodes.allocator", "--ros-args"],
    "trajectory": ["tiltrotor_ros.nodes.trajectory", "--ros-args"],
    "recorder": ["tiltrotor_ros.nodes.recorder", "--ros-args", "-p", "recorder.output:={dir}"],
    "viz": ["tiltrotor_ros.nodes.viz", "--ros-args"],
    "recorder --viz": ["tiltrotor_ros.nodes.recorder", "--viz", "--ros-args", "-p", "recorder.output:={dir}"],
    "nuc": ["tiltrotor_ros.graph.compose", "--preload", PRELOAD, "estimator,controller,allocator,trajectory",
            "--ros-args"],
    "nuc with recorder and viz": ["tiltrotor_ros.graph.compose", "--preload", PRELOAD,
                                  "estimator,controller,allocator,trajectory,recorder,viz", "--ros-args",
                                  "-p", "recorder.output:={dir}", "-p", "graph.recorder_feeds:=viz"],
}


class ClockTicks:
    """/clock at 500 Hz from a context of this test's own, in a thread."""

    def __init__(self):
        import threading

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("stops_clock", context=self.ctx)
        self.pub = self.node.create_publisher(Clock, TOPICS["clock"], RELIABLE)
        self.ns = 0
        self.node.create_timer(0.002, self._tick)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.thread = threading.Thread(target=self.ex.spin, daemon=True)
        self.thread.start()

    def _tick(self):
        self.ns += 2_000_000
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(self.ns, 1_000_000_000)
        self.pub.publish(msg)

    def close(self):
        self.ex.shutdown()
        self.thread.join(timeout=10)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def hog():
    p = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    yield p
    p.kill()
    p.wait(timeout=10)


def _loop(tmp_path, i, name, args, starts):
    err = open(tmp_path / f"{name}.stderr", "w")
    return subprocess.Popen([sys.executable, str(LOOP), args[0], str(starts), str(SEED * 100 + i), *args[1:]],
                            stdout=subprocess.PIPE, stderr=err, text=True)


@pytest.mark.parametrize("starts", [int(STARTS or 2), pytest.param(int(STARTS or 30), marks=pytest.mark.full)])
def test_every_node_program_stops_on_sigterm_at_any_moment(tmp_path, hog, starts):
    clock = ClockTicks()
    outs, loops = {}, {}
    names = list(PROGRAMS)
    try:
        t0 = time.monotonic()
        # three programs at a time: about the processes of one run, beside the hog
        for wave in range(0, len(names), 3):
            loops = {n: _loop(tmp_path, names.index(n), n, PROGRAMS[n], starts) for n in names[wave:wave + 3]}
            outs.update({n: p.communicate(timeout=60 + 30 * starts)[0] for n, p in loops.items()})
        wall = time.monotonic() - t0
    finally:
        for p in loops.values():
            if p.poll() is None:
                p.kill()
        clock.close()
    report, failed = [], []
    for name, out in outs.items():
        lines = [json.loads(x) for x in out.splitlines()]
        err = (tmp_path / f"{name}.stderr").read_text()
        stops = sorted(x["stop_s"] for x in lines if x["stop_s"] is not None)
        report.append(f"{name}: {len(lines)} starts, stop median {stops[len(stops) // 2] if stops else 0:.2f} s, "
                      f"max {max(stops, default=0):.2f} s")
        bad = [x for x in lines if x["stop_s"] is None or x["exit"] != 0]
        if len(lines) != starts or bad or "Traceback" in err:
            failed.append(f"{name}: {len(lines)} of {starts} starts; failed {bad}\n{err[-3000:]}")
    print(f"{len(PROGRAMS)} programs x {starts} starts in {wall:.0f} s\n" + "\n".join(report))
    assert not failed, "\n".join(failed)
