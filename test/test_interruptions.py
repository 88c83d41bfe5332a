"""Interrupted runs of the main job lose nothing: Ctrl-C (SIGINT to the whole process group, as a terminal
sends it) once or twice at random moments, SIGTERM to the job alone (as `timeout` sends it), a node that
dies, a recorder that is killed. Each ends with a documented exit code, no traceback, a summary.json that
says completed: false and why (naming the node that failed, and no other), and a finished bag that an
independent reader (rosbags) opens; the killed recorder's bag is repaired by scripts/bag.sh repair.

The moments are drawn from a seeded generator (TILTROTOR_TEST_SEED, default 0) within each phase: the
start-up (before the first tick) and the flight (after the first progress line); the draw is in the
assertion messages."""

import json
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml
from rosbags.highlevel import AnyReader

from tiltrotor_ros.bagio.bag import has_footer

ROOT = Path(__file__).resolve().parents[1]
HOP = {"name": "hop", "description": "test: a 0.4 m hop with a 30 deg yaw",
       "waypoints": [{"t": 0.0, "position": [0.0, 0.0, 1.0], "rpy_deg": [0, 0, 0]},
                     {"t": 3.0, "position": [0.4, 0.0, 1.2], "rpy_deg": [0, 0, 30], "stop": True},
                     # long enough to be still in flight 2.5 s after the first progress line (which comes 2 s
                     # after the start) at any speed: the graph runs 9 times faster than real time and more
                     {"t": 120.0, "position": [0.4, 0.0, 1.2]}]}
RNG = random.Random(int(os.environ.get("TILTROTOR_TEST_SEED", "0")))


class Job:
    """The main job in a process group of its own (like a terminal's foreground job); stdout is read
    line by line so a test can wait for the flight to be under way."""

    def __init__(self, tmp_path, *args):
        wp = tmp_path / "hop.yaml"
        wp.write_text(yaml.safe_dump(HOP))
        self.out = tmp_path / "run"
        self.p = subprocess.Popen([sys.executable, "-m", "tiltrotor_ros.tools.mission", "--trajectory", str(wp),
                                   "--out", str(self.out), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True, start_new_session=True)
        self.lines: list[str] = []
        self.flying = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.p.stdout:
            self.lines.append(line)
            if line.startswith("  sim "):
                self.flying.set()

    def in_flight(self, low=0.0, high=2.5) -> float:
        """Wait for the flight to be under way, then a random moment more (returned, for the messages)."""
        delay = RNG.uniform(low, high)
        assert self.flying.wait(120), "the flight never started"
        time.sleep(delay)
        return delay

    def group_signal(self, sig):
        os.killpg(self.p.pid, sig)

    def node_pid(self, name) -> int:
        """The pid of the job's node ``name`` (a child process of the job)."""
        for d in Path("/proc").iterdir():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
                cmd = (d / "cmdline").read_bytes().split(b"\0")
            except (OSError, ValueError, IndexError):
                continue
            module = "tiltrotor_ros.graph.compose" if name == "nuc" else f"tiltrotor_ros.nodes.{name}"
            if ppid == self.p.pid and module.encode() in cmd:
                return int(d.name)
        raise AssertionError(f"no {name} process of this job")

    def finish(self, timeout=180):
        try:
            self.p.wait(timeout=timeout)
        finally:
            if self.p.poll() is None:
                self.group_signal(signal.SIGKILL)
        self._reader.join(timeout=10)
        self.stderr = self.p.stderr.read()
        self.stdout = "".join(self.lines)
        summary = self.out / "summary.json"
        self.summary = json.loads(summary.read_text()) if summary.exists() else None
        return self.p.returncode


def _check(job, code, what, *, node=None, bag_finished=True):
    rc = job.finish()
    ctx = f"{what}\nexit {rc}\nstdout:\n{job.stdout[-2000:]}\nstderr:\n{job.stderr[-4000:]}"
    assert rc == code, ctx
    assert "Traceback" not in job.stderr and "Traceback" not in job.stdout, ctx
    s = job.summary
    assert s is not None and s["completed"] is False and s["stopped"], ctx
    assert job.stdout.strip().splitlines()[-1].startswith("STOPPED: "), ctx
    assert s["stopped"]["node"] == node, ctx
    if node is not None:
        # only the node that failed is blamed: every other one was stopped by the job and ended cleanly
        others = {n: c for n, c in s["stopped"]["node_exit_codes"].items() if n != node}
        assert all(c == 0 for c in others.values()) and not s["stopped"]["nodes_killed"], ctx
    bag = job.out / "bag"
    if bag_finished and (bag / "bag.mcap").exists():
        assert s["bag_complete"] and has_footer(bag / "bag.mcap") and (bag / "metadata.yaml").exists(), ctx
        with AnyReader([bag]) as r:
            n = sum(1 for _ in r.messages())
        assert n == yaml.safe_load((bag / "metadata.yaml").read_text())[
            "rosbag2_bagfile_information"]["message_count"], ctx
    return s


def test_ctrl_c_during_start_up(tmp_path):
    delay = RNG.uniform(0.5, 4.0)
    job = Job(tmp_path)
    time.sleep(delay)
    job.group_signal(signal.SIGINT)
    s = _check(job, 130, f"SIGINT to the group {delay:.2f} s after the start")
    assert s["stopped"]["kind"] == "interrupted" and s["stopped"]["signal"] == "SIGINT"


@pytest.mark.parametrize("twice", [False, True], ids=["once", "twice"])
def test_ctrl_c_during_the_flight(tmp_path, twice):
    """Once, or a second time while the job stops its nodes and the recorder finishes the bag."""
    job = Job(tmp_path)
    delay, again = job.in_flight(0.3), RNG.uniform(0.01, 0.6)
    job.group_signal(signal.SIGINT)
    if twice:
        time.sleep(again)
        job.group_signal(signal.SIGINT)
    what = f"SIGINT {delay:.2f} s into the flight" + (f", again {again:.2f} s later" if twice else "")
    s = _check(job, 130, what)
    assert s["stopped"]["signal"] == "SIGINT"
    if s["verdict"] is not None:                 # judged on what was flown, and says the run was cut short
        assert s["verdict"] in ("tracked", "degraded", "lost") and "did not reach its end" in s["verdict_reasons"][-1]
    else:                                        # stopped before the plant's first status (10 ticks)
        assert s["ticks_compared"] <= 10 and s["verdict_reasons"] == ["nothing was flown to judge"]


def test_sigterm_to_the_job_as_timeout_sends_it(tmp_path):
    job = Job(tmp_path)
    delay = job.in_flight()
    job.p.send_signal(signal.SIGTERM)
    s = _check(job, 143, f"SIGTERM to the job {delay:.2f} s into the flight")
    assert s["stopped"]["signal"] == "SIGTERM"


def test_a_node_that_dies_is_named_and_the_rest_is_kept(tmp_path):
    """A node process killed (the controller, in the per-node layout): it is named, the others stop cleanly,
    the bag is finished."""
    job = Job(tmp_path, "--nuc-process", "per-node")
    delay = job.in_flight()
    os.kill(job.node_pid("controller"), signal.SIGKILL)
    s = _check(job, 1, f"controller SIGKILLed {delay:.2f} s into the flight", node="controller")
    assert s["stopped"]["kind"] == "node_died" and "node controller was killed by SIGKILL" in s["stopped"]["reason"]


@pytest.mark.parametrize("layout, victim", [("per-node", "recorder"), ("one", "nuc")])
def test_a_killed_recorder_is_reported_with_the_repair(tmp_path, layout, victim):
    """The recorder's process killed: the recorder alone (per-node layout), or the NUC process it runs in (the
    default layout); the bag is repaired up to the recorder's last flush."""
    job = Job(tmp_path, "--nuc-process", layout)
    delay = job.in_flight()
    os.kill(job.node_pid(victim), signal.SIGKILL)
    s = _check(job, 1, f"{victim} SIGKILLed {delay:.2f} s into the flight", node=victim, bag_finished=False)
    who = "nuc (estimator, controller, allocator, trajectory, recorder, viz)" if victim == "nuc" else victim
    assert s["stopped"]["kind"] == "node_died" and f"node {who} was killed by SIGKILL" in s["stopped"]["reason"]
    bag = job.out / "bag"
    assert not s["bag_complete"] and f"scripts/bag.sh repair {bag}" in job.stdout
    r = subprocess.run(["bash", str(ROOT / "scripts" / "bag.sh"), "repair", str(bag)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    # every tick up to the recorder's last flush (recorder.flush_period of wall time, at most 2 s of sim at
    # this graph's speed) is in the repaired bag, without a gap
    with AnyReader([bag]) as reader:
        clock = [c for c in reader.connections if c.topic == "/clock"]
        stamps = [reader.deserialize(raw, c.msgtype).clock for c, _, raw in reader.messages(connections=clock)] \
            if clock else []                     # (an empty selection would mean every connection)
    t = [x.sec * 1_000_000_000 + x.nanosec for x in stamps]
    assert all(b - a == 10_000_000 for a, b in zip(t, t[1:])), t[:5]
    last = t[-1] * 1e-9 if t else 0.0
    assert last >= s["sim_time_s"] - 2 * 0.5 - 0.5, (last, s["sim_time_s"])


#: a node whose timer callback is half-way through when the signal comes: it publishes after its sleep
SLOW_NODE = """
import sys, time
from rclpy.node import Node
from std_msgs.msg import String
from tiltrotor_ros.nodes.base import run_nodes

class Slow(Node):
    def __init__(self, argv):
        super().__init__("slow")
        self.pub = self.create_publisher(String, "slow", 10)
        self.create_timer(0.05, self.tick)

    def tick(self):
        print("in callback", flush=True)
        time.sleep(1.0)
        self.pub.publish(String(data="x"))
        print("published", flush=True)

sys.exit(run_nodes("slow", [Slow]))
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_under_a_running_callback_lets_it_finish(sig):
    """A node process stops between callbacks: the context stays valid until the callback under way has
    published (rclpy's own handlers shut it down at once, and that publish failed, logged FATAL)."""
    p = subprocess.Popen([sys.executable, "-c", SLOW_NODE], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    try:
        assert p.stdout.readline().strip() == "in callback", p.stderr.read()
        p.send_signal(sig)
        out, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 0 and out.splitlines()[:1] == ["published"], out + err
    assert "FATAL" not in err and "context is invalid" not in err and "Traceback" not in err, err
