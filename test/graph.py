"""Helpers for tests that start node processes and listen to their topics (no sleeps as synchronisation:
every wait has a deadline and fails loudly when it passes)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor

from tiltrotor_ros.nodes.recorder import RECORD_QOS


class Procs:
    """Node processes of one test; their output goes to files in ``tmp``; stopped at the end."""

    def __init__(self, tmp: Path):
        self.tmp = tmp
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, module: str, *ros_args: str) -> subprocess.Popen:
        out = open(self.tmp / f"{name}.log", "w")
        args = [sys.executable, "-m", module]
        if ros_args:
            args += ["--ros-args", *ros_args]
        p = subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT)
        self.procs[name] = p
        return p

    def log(self, name: str) -> str:
        return (self.tmp / f"{name}.log").read_text()

    def stop(self, name: str, timeout=20.0) -> int:
        p = self.procs[name]
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            try:
                p.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)
                raise AssertionError(f"{name} did not stop within {timeout} s of SIGINT:\n{self.log(name)}") from None
        return p.returncode

    def stop_all(self):
        for p in self.procs.values():
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)


class Listener:
    """A node in a private context that records every message of some topics. Its subscriptions keep 1000
    messages, as the recorder's do (nodes/recorder.py RECORD_QOS): a lockstep graph runs ahead of a listener
    that a loaded machine starves, and with the graph's depth of 100 its queue overflowed (seen: 39 ticks of
    /clock lost in a loaded suite)."""

    def __init__(self, topics: dict[str, type], name="test_listener"):
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node(name, context=self.ctx)
        self.msgs: dict[str, list] = {t: [] for t in topics}
        self.subs = {topic: self.node.create_subscription(typ, topic, self.msgs[topic].append, RECORD_QOS)
                     for topic, typ in topics.items()}
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)

    def spin_until(self, predicate, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}")
            self.ex.spin_once(timeout_sec=0.02)

    def wait_matched(self, topic: str, publishers=1, timeout=60.0):
        """Until ``topic`` has ``publishers`` matched publishers (so no early message is missed)."""
        self.spin_until(lambda: self.subs[topic].get_publisher_count() >= publishers, timeout,
                        f"{publishers} publisher(s) on {topic}")

    def announce_when_matched(self):
        """Join the start-up handshake: announce this listener on /graph/ready once each of its subscriptions
        has matched every publisher the graph lists (a replay or plant awaiting it starts only then)."""
        from tiltrotor_ros.nodes.handshake import ReadyGate

        self.gate = ReadyGate(self.node, "", subscriptions=list(self.subs.values()))

    def follow(self, proc, timeout: float, what: str) -> int:
        """Record until ``proc`` exits (deadline ``timeout``), then take what is still in flight; its exit code."""
        self.spin_until(lambda: proc.poll() is not None, timeout, what)
        self.drain()
        return proc.returncode

    def drain(self, seconds=0.3):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.02)

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)
