"""Fly the graph that exists: the plant node in lockstep with either the full NUC side (estimator,
controller, allocator: closed loop, holding the initial pose) or the echo commander (open loop).

    python -m tiltrotor_ros.tools.fly [--duration 5] [--open-loop] [--out DIR] [-- ROS args for every node]

Every node is its own process. Shows progress, writes DIR/summary.json (tracking and estimation errors
against the plant's ground truth). This is what scripts/run.sh flies until the trajectory publisher and
the recorder exist.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from tiltrotor_ros.tools.common import write_json

NUC_NODES = ("estimator", "controller", "allocator")


def _pose(m):
    p, q = m.pose.pose.position, m.pose.pose.orientation
    return np.array([p.x, p.y, p.z]), Rotation.from_quat([q.x, q.y, q.z, q.w])


def _cpu_seconds(pid: int) -> float | None:
    """User + system CPU time of a live process (/proc/<pid>/stat), s."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class GraphStopped(RuntimeError):
    """The graph did not run to its end: ``kind`` is "interrupted" (SIGINT/SIGTERM to this process),
    "node_died" (``node`` exited with ``exit_code`` during the run) or "stalled". Raised after every node
    was stopped in order (the recorder last, so its bag is finished); ``msgs`` and ``wall`` hold what was
    heard until then, ``exit_codes`` every node's exit code, ``killed`` the nodes that had to be killed."""

    def __init__(self, message, kind, *, node=None, exit_code=None, signum=None):
        super().__init__(message)
        self.kind, self.node, self.exit_code, self.signum = kind, node, exit_code, signum
        self.msgs: dict = {}
        self.wall = 0.0
        self.exit_codes: dict = {}
        self.killed: list = []


def exit_code(stop: "GraphStopped") -> int:
    """The documented exit code of a run that did not reach its end: 130 after SIGINT, 143 after SIGTERM
    (128 + the signal, as a shell reports it), 1 otherwise (a node died, the graph stalled)."""
    return 128 + stop.signum if stop.kind == "interrupted" else 1


class _Interrupted(BaseException):
    def __init__(self, signum):
        super().__init__(signum)
        self.signum = signum


class Interruptions:
    """SIGINT and SIGTERM for a supervisor. The handler only notes the signal (``signals``): raising from it
    could land inside rclpy's C++ calls, which turn it into an unrelated error. While ``armed`` the run
    polls :meth:`check`, which raises for the first one, and then stops every node in order; any later one
    (a second Ctrl-C while the bag is being finished, or one while the summary is written) is said and
    ignored, so nothing is cut short."""

    def __init__(self, name="run"):
        self.name = name
        self.signals: list[int] = []
        self.armed = False
        self.stage = "before"          # before the graph, "stopping" it, "after" it (summary, plots)
        self._old = {}

    def __enter__(self):
        for s in (signal.SIGINT, signal.SIGTERM):
            self._old[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)
        return False

    def check(self) -> None:
        """Raise for the first signal if the run is armed (called from the run's own loop)."""
        if self.armed and self.signals:
            self.armed = False
            raise _Interrupted(self.signals[0])

    def _handle(self, signum, frame):
        self.signals.append(signum)
        if self.armed and len(self.signals) == 1:
            return                     # the run's loop sees it within one spin
        what = {"before": "the run stops as soon as its graph is set up",
                "stopping": "already stopping every node; the bag and the summary are finished first",
                "after": "the flight has ended; the summary and plots are finished first"}[self.stage]
        # os.write, not print: a handler may run while the main thread is inside print()
        os.write(2, f"{self.name}: {signal.Signals(signum).name}: {what} (kill -9 {os.getpid()} abandons "
                    "them)\n".encode())


def _orphan_guard():
    """In each node (before exec): its own session, so a terminal's Ctrl-C reaches only the supervisor,
    which stops the nodes in order; and SIGTERM if the supervisor dies (Linux PR_SET_PDEATHSIG)."""
    os.setsid()
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)       # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _signal_session(p, sig) -> None:
    """``sig`` to a node and to whatever it started (its own session: _orphan_guard), e.g. the library probe
    a Python import runs in a child; a probe left behind prints a BrokenPipeError traceback."""
    try:
        os.killpg(p.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _stop_in_order(procs: dict, recorder: str | None = "recorder", patience=(10.0, 10.0, 30.0)) -> list[str]:
    """SIGTERM to the plant, then to every other node but the recorder, then to the recorder (so it records
    what the others sent while stopping, and finishes its bag); each group gets ``patience`` s, then
    SIGKILL. SIGTERM, not SIGINT: a node still importing (before rclpy installs its handlers) then ends
    quietly instead of printing a KeyboardInterrupt traceback; once running, rclpy shuts it down cleanly
    on either. Returns the nodes that had to be killed."""
    groups = [["plant"], [n for n in procs if n not in ("plant", recorder)], [recorder]]
    killed = []
    for group, wait in zip(groups, patience):
        live = [procs[n] for n in group if n in procs and procs[n].poll() is None]
        for p in live:
            _signal_session(p, signal.SIGTERM)
        for sig, t in ((signal.SIGKILL, wait), (None, 10.0)):
            end = time.monotonic() + t
            for p in live:
                try:
                    p.wait(timeout=max(0.0, end - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
            live = [p for p in live if p.poll() is None]
            if not live or sig is None:
                break
            names = [n for n in group if procs.get(n) in live]
            print(f"  {', '.join(names)} did not stop within {t:g} s of SIGTERM: its Python stacks follow, then "
                  "SIGKILL", file=sys.stderr, flush=True)
            for p in live:
                p.send_signal(signal.SIGUSR1)              # faulthandler (nodes/common.py run_node)
            time.sleep(0.5)
            for p in live:
                _signal_session(p, sig)
            killed += names
    return killed


def run_graph(duration: float, nodes: dict, *, node_args=(), plant_args=(), topics=None, progress=True,
              min_subscribers=2, label="", stall_timeout=60.0, modules=None, cpu=None, interruptions=None,
              compose=()):
    """Start ``nodes`` ({name: extra ROS args}) and the plant (``duration`` s sim, lockstep) as processes,
    listen to ``topics`` ({topic: type}) until the plant ends; return (messages by topic, wall time).
    ``node_args`` go to every node. ``compose`` names nodes that run together in one process "nuc"
    (graph/compose.py; each gets the arguments of all of them), the others each in a process of its own.
    ``modules`` ({name: [module, leading args]}) replaces a node's
    program (default tiltrotor_ros.nodes.<name>). ``cpu``, a dict, receives each process's CPU seconds
    at the first tick ("start") and at its last sample ("end"; every 0.2 s while it runs, so a process
    that ended loses at most 0.2 s); "run_listener" is this process.

    Each node runs in its own session (a terminal's Ctrl-C reaches only this process) and gets SIGTERM if
    this process dies. A SIGINT or SIGTERM to this process (``interruptions``, an :class:`Interruptions`
    this function arms while the graph runs; one of its own if None), a node that dies or a graph that
    stalls raise :class:`GraphStopped` after every node was stopped in order (plant, the others, the
    recorder last: its bag is finished); a later signal cannot cut that short."""
    from tiltrotor_ros.rosenv import ensure_local_ros_env

    ensure_local_ros_env()
    import rclpy
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu

    from tiltrotor_msgs.msg import PlantStatus
    from tiltrotor_ros.nodes.common import RELIABLE, make_executor, stamp_to_ns

    topics = {"/sim/plant_status": PlantStatus, "/sim/ground_truth": Odometry, **(topics or {})}
    from rclpy.signals import SignalHandlerOptions

    own = interruptions is None
    intr = Interruptions() if own else interruptions
    if own:
        intr.__enter__()
    ctx = rclpy.Context()
    # no rclpy signal handlers here: SIGINT / SIGTERM are Interruptions', which stop every node in order
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("run_listener", context=ctx)
    msgs = {t: [] for t in topics}
    for t, typ in topics.items():
        node.create_subscription(typ, t, msgs[t].append, RELIABLE)
    # an IMU subscriber: the plant starts (sim.lockstep_min_subscribers) once this listener is matched
    node.create_subscription(Imu, "/pixhawk/imu", lambda m: None, RELIABLE)
    ex = make_executor(ctx)
    ex.add_node(node)
    # the domain lock of the run (scripts/env.sh) stays held by the children too
    lock_fd = os.environ.get("TILTROTOR_DOMAIN_LOCK_FD")
    keep = ()
    if lock_fd and lock_fd.isdigit():
        try:
            os.fstat(int(lock_fd))
            keep = (int(lock_fd),)
        except OSError:
            pass                                          # not started from a shell that holds it

    def start(name, ros_args, program=None):
        program = program or (modules or {}).get(name, [f"tiltrotor_ros.nodes.{name}"])
        return subprocess.Popen([sys.executable, "-m", *program, "--ros-args", *node_args, *ros_args], pass_fds=keep,
                                preexec_fn=_orphan_guard)

    together = [n for n in nodes if n in compose]
    processes = {n: (a, None) for n, a in nodes.items() if n not in compose}
    if together:
        processes["nuc"] = ([x for n in together for x in nodes[n]],
                            ["tiltrotor_ros.graph.compose", ",".join(together)])

    procs_by_name: dict = {}
    stop: GraphStopped | None = None
    wall0 = time.monotonic()
    truth = msgs["/sim/ground_truth"]
    try:
        intr.armed = True
        intr.check()                                       # one that came before the graph started
        for n, (a, program) in processes.items():
            procs_by_name[n] = start(n, a, program)
            intr.check()
        # the plant's first tick waits until every node announced itself ready (the start-up handshake)
        procs_by_name["plant"] = start(
            "plant", ["-p", f"sim.duration:={duration}", "-p", f"sim.lockstep_min_subscribers:={min_subscribers}",
                      "-p", "graph.await_ready:=" + ",".join(nodes), *plant_args])
        plant = procs_by_name["plant"]
        others = {n: p for n, p in procs_by_name.items() if n != "plant"}
        next_report = wall0 + 2.0
        last_count, last_progress = 0, time.monotonic()
        cpu0, next_cpu = time.process_time(), 0.0

        def sample_cpu(into):
            for n, p in procs_by_name.items():
                c = _cpu_seconds(p.pid) if p.poll() is None else None
                if c is not None:
                    into[n] = c
            into["run_listener"] = time.process_time() - cpu0

        def sim_t():
            return stamp_to_ns(truth[-1].header.stamp) * 1e-9 if truth else 0.0

        while plant.poll() is None:
            intr.check()
            if cpu is not None and truth and "start" not in cpu:
                cpu["start"] = {}
                sample_cpu(cpu["start"])                   # the first tick: start-up is behind every node
            if cpu is not None and time.monotonic() > next_cpu:
                sample_cpu(cpu.setdefault("end", {}))
                next_cpu = time.monotonic() + 0.2
            if len(truth) != last_count:
                last_count, last_progress = len(truth), time.monotonic()
            elif time.monotonic() - last_progress > stall_timeout:
                stop = GraphStopped(f"the graph stalled at t = {sim_t():.2f} s: no tick for {stall_timeout:g} s of "
                                    "wall time (the plant's log above says which topic it waits for)", "stalled")
                break
            dead = [n for n, p in others.items() if p.poll() is not None]
            if dead:
                code = others[dead[0]].returncode
                how = f"was killed by {signal.Signals(-code).name}" if code < 0 else f"exited with {code}"
                who = f"{dead[0]} ({', '.join(together)})" if dead[0] == "nuc" else dead[0]
                stop = GraphStopped(f"node {who} {how} at t = {sim_t():.2f} s of the run; its messages are above",
                                    "node_died", node=dead[0], exit_code=code)
                break
            ex.spin_once(timeout_sec=0.05)
            if progress and time.monotonic() > next_report and truth:
                extra = label(msgs) if callable(label) else ""
                print(f"  sim {sim_t():6.2f} / {duration:g} s{extra}", flush=True)
                next_report += 2.0
        if stop is None:
            end = time.monotonic() + 0.5
            while time.monotonic() < end:
                intr.check()
                ex.spin_once(timeout_sec=0.05)
            if cpu is not None:
                sample_cpu(cpu.setdefault("end", {}))    # the plant has ended: its last sample stays
        intr.armed = False
    except _Interrupted as exc:
        name = signal.Signals(exc.signum).name
        t = stamp_to_ns(truth[-1].header.stamp) * 1e-9 if truth else None
        where = f"at t = {t:.2f} s of the run" if t is not None else "before the first tick"
        stop = GraphStopped(f"interrupted by {name} {where}", "interrupted", signum=exc.signum)
    finally:
        intr.armed = False
        intr.stage = "stopping"
        print_stop = stop is not None and progress
        if print_stop:
            print("  stopping every node (the recorder last: its bag is finished) ...", file=sys.stderr, flush=True)
        killed = _stop_in_order(procs_by_name)
        # what the nodes said while stopping
        end = time.monotonic() + 0.2
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        intr.stage = "after"
        if own:
            intr.__exit__(None, None, None)
    wall = time.monotonic() - wall0
    msgs["plant_exit_code"] = procs_by_name["plant"].returncode if "plant" in procs_by_name else None
    if stop is not None:
        stop.msgs, stop.wall, stop.killed = msgs, wall, killed
        stop.exit_codes = {n: p.returncode for n, p in procs_by_name.items()}
        raise stop
    if not msgs["/sim/plant_status"] or not truth:
        stop = GraphStopped(f"the plant run failed (exit {msgs['plant_exit_code']}) before it published anything",
                            "node_died", node="plant", exit_code=msgs["plant_exit_code"])
        stop.msgs, stop.wall, stop.killed = msgs, wall, killed
        stop.exit_codes = {n: p.returncode for n, p in procs_by_name.items()}
        raise stop
    # 3: the simulation diverged (the plant's log says why)
    return msgs, wall


def plant_figures(msgs, wall, duration) -> dict:
    s = msgs["/sim/plant_status"][-1]
    t_end = s.header.stamp.sec + s.header.stamp.nanosec * 1e-9
    return {"completed": t_end >= duration - 1e-9 and msgs.get("plant_exit_code", 0) == 0,
            "plant_exit_code": msgs.get("plant_exit_code", 0), "sim_time_s": t_end, "wall_time_s": wall,
            "real_time_factor": s.real_time_factor, "commands_accepted": s.commands_accepted,
            "commands_rejected": s.commands_rejected, "commands_late": s.commands_late,
            "commands_missing": s.commands_missing,
            "ticks_resent": s.ticks_resent, "failsafe": s.failsafe,
            # real time only (wall-clock figures): how late the ticks went out against their schedule
            "tick_lag_s": None if s.mode == s.MODE_LOCKSTEP else {
                "p50": s.tick_lag_p50, "p99": s.tick_lag_p99, "max": s.tick_lag_max}}


def fly(duration: float, node_args=(), *, closed_loop=True, progress=True) -> dict:
    """Hold the initial pose for ``duration`` s sim (closed loop) or hover open loop; the summary figures."""
    from nav_msgs.msg import Odometry

    from tiltrotor_ros.nodes.common import stamp_to_ns

    nodes = {n: [] for n in NUC_NODES} if closed_loop else {"echo_commander": []}
    msgs, wall = run_graph(duration, nodes, node_args=node_args, topics={"/nuc/odometry": Odometry},
                           progress=progress, min_subscribers=2 if closed_loop else 1)
    truth, odom = msgs["/sim/ground_truth"], msgs["/nuc/odometry"]
    p0, R0 = _pose(truth[0])
    errs = np.array([_pose(m)[0] - p0 for m in truth])
    att = np.array([(R0.inv() * _pose(m)[1]).as_rotvec() for m in truth])
    res = {"mode": "closed_loop_hold" if closed_loop else "open_loop_hover", **plant_figures(msgs, wall, duration),
           "position_rmse_m": dict(zip("xyz", np.sqrt((errs ** 2).mean(0)).tolist())),
           "attitude_rmse_rad": dict(zip("xyz", np.sqrt((att ** 2).mean(0)).tolist())),
           "position_max_error_m": float(np.linalg.norm(errs, axis=1).max())}
    if odom:
        tmap = {stamp_to_ns(m.header.stamp): _pose(m)[0] for m in truth}
        e = np.array([_pose(m)[0] - tmap[stamp_to_ns(m.header.stamp)] for m in odom
                      if stamp_to_ns(m.header.stamp) in tmap])
        res["estimator_position_rmse_m"] = float(np.sqrt((e ** 2).sum(1).mean()))
    return res


def main(argv=None) -> int:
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
        res = fly(args.duration, extra, closed_loop=not args.open_loop)
    except GraphStopped as stop:
        print(f"fly: {stop}", file=sys.stderr)
        return exit_code(stop)
    print(f"done: {res['sim_time_s']:.2f} s sim in {res['wall_time_s']:.2f} s wall "
          f"(RTF {res['real_time_factor']:.2f}), "
          f"max position error {res['position_max_error_m'] * 1e3:.2f} mm")
    if args.out:
        write_json(args.out / "summary.json", res)
    return 0 if res["completed"] else 1


if __name__ == "__main__":
    sys.exit(main())
