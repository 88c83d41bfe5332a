"""Run a lockstep or real-time graph to its end: start the nodes and the plant as processes (graph/processes.py),
show progress from the plant's status, listen to the topics a tool asks for, and stop everything in order, also
when interrupted, when a node dies or when the graph stalls. What a run's verdict says comes from its bag
(graph/judge.py), not from this listener. The main job (graph/mission.py), the hover check (tools/hover.py)
and the benchmarks (tools/bench_graph.py) all run their graphs through :func:`run_graph`.
"""

from __future__ import annotations

import signal
import sys
import time

from tiltrotor_ros.graph.compose import LAST
from tiltrotor_ros.graph.processes import GraphStopped, Interrupted, Interruptions, Processes, listener

#: the node name of run_graph's own listener, and the topics it always takes (the plant's status: every 10
#: ticks, and at the end of a run)
LISTENER = "run_listener"
ALWAYS = ("/sim/plant_status",)
#: the parameter that runs the visualisation in the recorder's process: its consumption is the recorder's
RECORDER_FEEDS_VIZ = "graph.recorder_feeds:=viz"


def listener_readers(topics=(), also=None) -> str:
    """graph.await_topic_readers for the publishers of a graph whose run_graph listens to ``topics`` (names),
    with the readers ``also`` ({topic: [node, ...]}, e.g. a listener on another host): each publisher of one
    of these topics waits, before it announces itself ready, until that listener's subscription exists and
    is matched by it. (A reliable, volatile writer sends nothing to a reader it has not matched yet.) The
    entries are "node@/topic", as nodes/handshake.py parse_topic_readers reads them."""
    readers = {t: [LISTENER] for t in dict.fromkeys([*ALWAYS, *topics])}
    for t, ns in (also or {}).items():
        readers[t] = [*readers.get(t, []), *ns]
    return ",".join(f"{n}@{t}" for t, ns in readers.items() for n in ns)


def run_graph(duration: float, nodes: dict, *, node_args=(), plant_args=(), topics=None, progress=True,
              min_subscribers=2, label="", stall_timeout=60.0, modules=None, cpu=None, interruptions=None,
              compose=(), remote=(), peer_timeout=60.0, peers="", remote_readers=None):
    """Start ``nodes`` ({name: extra ROS args}) and the plant (``duration`` s sim, lockstep) as processes,
    listen to ``topics`` ({topic: type}) until the plant ends; return (messages by topic, wall time).
    ``node_args`` go to every node. ``compose`` names nodes that run together in one process "nuc"
    (graph/compose.py; each gets the arguments of all of them), the others each in a process of its own, but
    for the visualisation, which runs in the recorder's (nodes/recorder.py ``--viz``) when ``node_args`` say
    so (RECORDER_FEEDS_VIZ, as graph/mission.py graph_args sets it on both hosts of a graph).
    ``modules`` ({name: [module, leading args]}) replaces a node's
    program (default tiltrotor_ros.nodes.<name>). ``remote`` names nodes that run on another host (``peers``,
    graph/hosts.py): they are not started here, but the plant starts only once each of them has announced
    itself (GraphStopped "peer_missing" naming them after ``peer_timeout`` s); ``remote_readers`` ({topic:
    [node, ...]}) are listeners there that the local publishers of those topics wait for. Every publisher of
    a topic this function listens to waits for its listener too (:func:`listener_readers`), so no tick's
    message is missing from what it returns. ``cpu``, a dict, receives each
    process's CPU seconds
    at the first tick ("start") and at its last sample ("end"; every 0.2 s while it runs, so a process
    that ended loses at most 0.2 s); "run_listener" is this process.

    A SIGINT or SIGTERM to this process (``interruptions``, an :class:`Interruptions` this function arms
    while the graph runs; one of its own if None), a node that dies or a graph that stalls raise
    :class:`GraphStopped` after every node was stopped in order (plant, the others, the recorder last: its
    bag is finished); a later signal cannot cut that short."""
    own = interruptions is None
    intr = Interruptions() if own else interruptions
    if own:
        intr.__enter__()
    try:
        node_args = [*node_args, "-p", "graph.await_topic_readers:=" + listener_readers(topics or (), remote_readers)]
        return _run(duration, nodes, intr, node_args, plant_args, topics, progress, min_subscribers, label,
                    stall_timeout, modules, cpu, compose, remote, peer_timeout, peers)
    finally:
        if own:
            intr.__exit__(None, None, None)


def _run(duration, nodes, intr, node_args, plant_args, topics, progress, min_subscribers, label, stall_timeout,
         modules, cpu, compose, remote, peer_timeout, peers):
    from tiltrotor_ros.rosenv import ensure_local_ros_env

    ensure_local_ros_env()                  # before rclpy is imported; the node processes inherit it
    from std_msgs.msg import String

    from tiltrotor_msgs.msg import PlantStatus
    from tiltrotor_ros.nodes.base import stamp_to_ns
    from tiltrotor_ros.nodes.handshake import ReadyGate
    from tiltrotor_ros.nodes.topics import READY_QOS, READY_TOPIC, RELIABLE

    topics = {"/sim/plant_status": PlantStatus, **(topics or {})}
    together = [n for n in compose if n in nodes]           # in the order the composed process builds them
    programs = {n: (a, (modules or {}).get(n, [f"tiltrotor_ros.nodes.{n}"])) for n, a in nodes.items()
                if n not in compose}
    recorder = "nuc" if "recorder" in together else "recorder"       # the process stopped last
    if together:
        programs["nuc"] = ([x for n in together for x in nodes[n]], ["tiltrotor_ros.graph.compose", ",".join(together)])
    if recorder == "nuc":
        # the recorder records what its process mates take: their subscriptions stand for its own in the handshake
        mates = [n for n in together if n not in LAST]
        node_args = [*node_args, "-p", "graph.recorder_mates:=" + ",".join(mates)]
    if "viz" in programs and "recorder" in programs and RECORDER_FEEDS_VIZ in node_args:
        # the visualisation runs in the recorder's process, fed by its takes (nodes/recorder.py RecorderWithViz)
        programs["recorder"] = ([*nodes["recorder"], *nodes["viz"]], ["tiltrotor_ros.nodes.recorder", "--viz"])
        del programs["viz"]
    msgs = {t: [] for t in topics}
    status = msgs["/sim/plant_status"]
    procs = Processes()
    stop: GraphStopped | None = None
    wall0 = time.monotonic()

    def sim_t():
        return stamp_to_ns(status[-1].header.stamp) * 1e-9 if status else 0.0

    with listener(LISTENER) as (node, ex):
        subs = [node.create_subscription(typ, t, msgs[t].append, RELIABLE) for t, typ in topics.items()]
        # and this listener is a peer of the start-up handshake, from both sides (discovery is asymmetric): the
        # plant's first tick waits until every one of these subscriptions has matched its publishers (this
        # gate), and each of those publishers waits until it has matched the subscription (node_args:
        # graph.await_topic_readers). Without the second, a NUC process whose writers had not yet matched this
        # listener lost it the first ticks' messages: summary.json compared 297 of 301 ticks (CI, loaded)
        _ready_gate = ReadyGate(node, "", subscriptions=subs, peers="")
        announced: set[str] = set()
        if remote:
            node.create_subscription(String, READY_TOPIC, lambda m: announced.add(m.data), READY_QOS)
        try:
            intr.armed = True
            intr.check()                                       # one that came before the graph started
            for n, (a, program) in programs.items():
                procs.start(n, program, ["--ros-args", *node_args, *a])
                intr.check()
            # the plant's first tick waits until every node announced itself ready (the start-up handshake)
            plant = procs.start("plant", (modules or {}).get("plant", ["tiltrotor_ros.nodes.plant"]), [
                "--ros-args", *node_args, "-p", f"sim.duration:={duration}",
                "-p", f"sim.lockstep_min_subscribers:={min_subscribers}",
                "-p", "graph.await_ready:=" + ",".join([*nodes, *remote, node.get_name()]), *plant_args])
            if remote:      # (the remote nodes announce themselves only once the plant's subscriptions exist)
                stop = _await_remote(node, ex, intr, procs, remote, announced, peer_timeout, peers, progress)
                if stop is not None:
                    raise _Stop()
            next_report = wall0 + 2.0
            last_count, last_progress = 0, time.monotonic()
            cpu0, next_cpu = time.process_time(), 0.0

            def sample_cpu(into):
                into.update(procs.cpu_seconds())
                into["run_listener"] = time.process_time() - cpu0

            while plant.poll() is None:
                intr.check()
                if cpu is not None and status and "start" not in cpu:
                    cpu["start"] = {}
                    sample_cpu(cpu["start"])                   # the first tick: start-up is behind every node
                if cpu is not None and time.monotonic() > next_cpu:
                    sample_cpu(cpu.setdefault("end", {}))
                    next_cpu = time.monotonic() + 0.2
                if len(status) != last_count:
                    last_count, last_progress = len(status), time.monotonic()
                elif time.monotonic() - last_progress > stall_timeout:
                    stop = GraphStopped(f"the graph stalled at t = {sim_t():.2f} s: no tick for {stall_timeout:g} s "
                                        "of wall time (the plant's log above says which topic it waits for)",
                                        "stalled")
                    break
                dead = procs.dead(exclude=("plant",))
                if dead:
                    name, code = dead
                    how = f"was killed by {signal.Signals(-code).name}" if code < 0 else f"exited with {code}"
                    who = f"{name} ({', '.join(together)})" if name == "nuc" else name
                    stop = GraphStopped(f"node {who} {how} at t = {sim_t():.2f} s of the run; its messages are "
                                        "above", "node_died", node=name, exit_code=code)
                    break
                ex.spin_once(timeout_sec=0.05)
                if progress and time.monotonic() > next_report and status:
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
        except _Stop:
            pass                                               # ``stop`` says why
        except Interrupted as exc:
            where = f"at t = {sim_t():.2f} s of the run" if status else "before the first tick"
            stop = GraphStopped(f"interrupted by {signal.Signals(exc.signum).name} {where}", "interrupted",
                                signum=exc.signum)
        finally:
            intr.armed = False
            intr.stage = "stopping"
            if stop is not None and progress:
                print("  stopping every node (the recorder last: its bag is finished) ...", file=sys.stderr,
                      flush=True)
            killed = procs.stop(recorder=recorder)
            # what the nodes said while stopping
            end = time.monotonic() + 0.2
            while time.monotonic() < end:
                ex.spin_once(timeout_sec=0.05)
    intr.stage = "after"
    wall = time.monotonic() - wall0
    msgs["plant_exit_code"] = procs.procs["plant"].returncode if "plant" in procs.procs else None
    if stop is None and not status:
        stop = GraphStopped(f"the plant run failed (exit {msgs['plant_exit_code']}) before it published anything",
                            "node_died", node="plant", exit_code=msgs["plant_exit_code"])
    if stop is not None:
        stop.msgs, stop.wall, stop.killed = msgs, wall, killed
        stop.exit_codes = procs.exit_codes()
        raise stop
    return msgs, wall


class _Stop(Exception):
    """The run ends before the plant started (``stop`` in _run says why)."""


def _await_remote(node, ex, intr, procs, remote, announced, timeout, peers, progress):
    """Spin until every node of ``remote`` (on the other host) announced itself ready; a GraphStopped
    ("peer_missing", naming the nodes and ``peers``) after ``timeout`` s, or ("node_died") if a local node
    ends meanwhile; None once all are there."""
    end = time.monotonic() + timeout
    said = False
    while not set(remote) <= announced:
        intr.check()
        dead = procs.dead()
        if dead:
            return GraphStopped(f"node {dead[0]} exited with {dead[1]} while waiting for the other host", "node_died",
                                node=dead[0], exit_code=dead[1])
        if time.monotonic() > end:
            missing = sorted(set(remote) - announced)
            return GraphStopped(f"the other host never appeared: no announcement from {', '.join(missing)} within "
                                f"{timeout:g} s (peers {peers or '?'}); start its side there (scripts/run.sh "
                                "--host-role nuc --peers <this host's address> with the same --domain and mission "
                                "options: trajectory, seed, --viz), check that each host can reach the other's "
                                "address", "peer_missing")
        if progress and not said and time.monotonic() > end - timeout + 2.0:
            print(f"  waiting for {', '.join(sorted(set(remote) - announced))} on the other host ({peers}) ...",
                  flush=True)
            said = True
        ex.spin_once(timeout_sec=0.05)
    return None


def plant_figures(msgs, wall, duration) -> dict:
    """The run's figures from the plant's last /sim/plant_status (``msgs`` of :func:`run_graph`)."""
    from tiltrotor_ros.graph.judge import status_figures
    from tiltrotor_ros.wire import view_of

    s = msgs["/sim/plant_status"][-1]
    v = view_of(s)
    status = {k: getattr(v, k) for k in v._fields if k != "header"}
    status |= {"stamp": v.header.stamp, "lockstep": s.mode == s.MODE_LOCKSTEP}
    return status_figures(status, wall, duration, msgs.get("plant_exit_code", 0))
