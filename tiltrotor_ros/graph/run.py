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

from tiltrotor_ros.graph.compose import LAST, module_of
from tiltrotor_ros.runtime.errors import EXIT_LATE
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


def outside_readers(role: str, nodes, compose=(), feeds_viz=False, listened=()) -> str:
    """graph.await_topic_readers of an outside node in ``role`` (docs/contract.md "Ready"): for each topic of
    the graph the role publishes, the nodes of this graph (``nodes``, names; ``compose``, those in the NUC
    process) that will have a subscription of their own on it: its consumers (the visualisation takes its
    inputs from the recorder when ``feeds_viz``), the recorder unless one of its process mates already takes
    the topic (it records what they take), and this function's listener for the ``listened`` topics."""
    from tiltrotor_ros.nodes.topics import produced_by

    started = set(nodes) | {"plant"}
    mates = {n for n in compose if n not in LAST} if "recorder" in compose else set()
    entries = []
    for t in produced_by(role):
        readers = [c for c in t.consumers if c in started and not (feeds_viz and c == "viz")]
        if "recorder" in started and not (mates & set(readers)):
            readers.append("recorder")
        if t.name in listened or t.name in ALWAYS:
            readers.append(LISTENER)
        entries += [f"{n}@{t.name}" for n in readers]
    return ",".join(entries)


def run_graph(duration: float, nodes: dict, *, node_args=(), plant_args=(), topics=None, progress=True,
              min_subscribers=2, label="", stall_timeout=60.0, modules=None, cpu=None, interruptions=None,
              compose=(), remote=(), peer_timeout=60.0, peers="", remote_readers=None, outside=None, logs=None,
              announce_timeout=30.0):
    """Start ``nodes`` ({name: extra ROS args}) and the plant (``duration`` s sim, lockstep) as processes,
    listen to ``topics`` ({topic: type}) until the plant ends; return (messages by topic, wall time).
    ``node_args`` go to every node. ``compose`` names nodes that run together in one process "nuc"
    (graph/compose.py; each gets the arguments of all of them), the others each in a process of its own, but
    for the visualisation, which runs in the recorder's (nodes/recorder.py ``--viz``) when ``node_args`` say
    so (RECORDER_FEEDS_VIZ, as graph/mission.py MissionSpec.node_args sets it on both hosts of a graph).
    ``modules`` ({name: [module, leading args]}) replaces a node's
    program (default tiltrotor_ros.nodes.<name>). ``remote`` names nodes that run on another host (``peers``,
    graph/hosts.py): they are not started here, but the plant starts only once each of them has announced
    itself (GraphStopped "peer_missing" naming them after ``peer_timeout`` s); ``remote_readers`` ({topic:
    [node, ...]}) are listeners there that the local publishers of those topics wait for. Every publisher of
    a topic this function listens to waits for its listener too (:func:`listener_readers`), so no tick's
    message is missing from what it returns. ``outside`` ({name: argv}) names nodes of ``nodes`` whose process is
    a command of the user's (docs/contract.md): it gets the node's arguments after ``--ros-args -r __node:=NAME``,
    its output goes to ``logs``/NAME.log, and it must announce itself within ``announce_timeout`` s and publish
    the graph's topics of its role with their types (GraphStopped "contract" naming it otherwise). ``cpu``, a
    dict, receives each process's CPU seconds at the first tick ("start") and at its last sample ("end"; every
    0.2 s while it runs, so a process that ended loses at most 0.2 s); "run_listener" is this process.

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
                    stall_timeout, modules, cpu, compose, remote, peer_timeout, peers, outside or {}, logs,
                    announce_timeout)
    finally:
        if own:
            intr.__exit__(None, None, None)


def _run(duration, nodes, intr, node_args, plant_args, topics, progress, min_subscribers, label, stall_timeout,
         modules, cpu, compose, remote, peer_timeout, peers, outside, logs, announce_timeout):
    from tiltrotor_ros.runtime.rosenv import ensure_local_ros_env

    ensure_local_ros_env()                  # before rclpy is imported; the node processes inherit it
    from std_msgs.msg import String

    from tiltrotor_msgs.msg import PlantStatus
    from tiltrotor_ros.nodes.base import stamp_to_ns
    from tiltrotor_ros.nodes.handshake import ReadyGate
    from tiltrotor_ros.nodes.topics import READY_QOS, READY_TOPIC, RELIABLE

    topics = {"/sim/plant_status": PlantStatus, **(topics or {})}
    together = [n for n in compose if n in nodes]           # in the order the composed process builds them
    programs = {n: (a, (modules or {}).get(n, [module_of(n)])) for n, a in nodes.items()
                if n not in compose and n not in outside}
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
        if remote or outside:
            node.create_subscription(String, READY_TOPIC, lambda m: announced.add(m.data), READY_QOS)
        watch = OutsideWatch(node, outside, logs, announce_timeout, announced)
        try:
            intr.armed = True
            intr.check()                                       # one that came before the graph started
            for n, (a, program) in programs.items():
                procs.start(n, program, ["--ros-args", *node_args, *a])
                intr.check()
            # an outside node gets the default parameter files too (a built-in node loads them itself), before the
            # run's own files and overrides, so that a node in any language can declare what it needs of them
            from tiltrotor_ros.core.params import default_files

            own = [a for f in default_files() for a in ("--params-file", str(f))]
            own += [a for i, a in enumerate(node_args) if not _is_topic_readers(node_args, i)]
            for n, argv in outside.items():
                readers = outside_readers(n, nodes, together, RECORDER_FEEDS_VIZ in node_args, topics)
                try:
                    procs.start_command(n, [*argv, "--ros-args", "-r", f"__node:={n}", *own, *nodes[n], "-p",
                                            f"graph.await_topic_readers:={readers or repr('')}"],
                                        log=None if logs is None else watch.log(n))
                except OSError as exc:
                    stop = GraphStopped(f"the outside {n} ({watch.command(n)}) did not start: {exc.strerror}",
                                        "contract", node=n)
                    raise _Stop() from None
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
                    stop = _died(*dead, f"at t = {sim_t():.2f} s of the run", outside, watch, together)
                    break
                if outside:
                    stop = watch.check(started=bool(status))
                    if stop is not None:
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
    if stop is None and msgs["plant_exit_code"] == EXIT_LATE:
        who = (f"the outside {', '.join(f'{n} ({watch.command(n)})' for n in outside)}" if outside else
               "the NUC nodes")
        stop = GraphStopped(f"the answers came too late: the plant stopped at t = {sim_t():.2f} s, its last "
                            "sim.lockstep_deadline_ticks ticks each answered later than sim.lockstep_deadline (its "
                            f"log above says how late); the answers come through {who}"
                            f"{''.join(watch.tail(n) for n in outside)}", "late", node=next(iter(outside), None))
    if stop is None:
        # a node that died after the plant's last tick (or exited with an error when stopped): the flight is whole,
        # but the run is not, e.g. the recorder's bag is not finished
        stop = next((_died(n, c, f"after the flight's end (t = {sim_t():.2f} s)", outside, watch, together)
                     for n, c in procs.exit_codes().items()
                     if n != "plant" and n not in killed and c is not None and c not in STOPPED_CODES), None)
    if stop is not None:
        stop.msgs, stop.wall, stop.killed = msgs, wall, killed
        stop.exit_codes = procs.exit_codes()
        raise stop
    return msgs, wall


#: the exit codes of a node that stopped when asked: 0, or the SIGTERM that asked it (the default action of a
#: program that does not handle it, as a process or as a shell reports it)
STOPPED_CODES = (0, -signal.SIGTERM, 128 + signal.SIGTERM)


def _died(name, code, when, outside, watch, together) -> GraphStopped:
    """The stop of a node process ``name`` that ended with ``code`` (negative: the signal that killed it) ``when``."""
    how = f"was killed by {signal.Signals(-code).name}" if code < 0 else f"exited with {code}"
    if name in outside:
        return GraphStopped(f"the outside {name} ({watch.command(name)}) {how} {when}{watch.tail(name)}",
                            "node_died", node=name, exit_code=code)
    who = f"{name} ({', '.join(together)})" if name == "nuc" else name
    return GraphStopped(f"node {who} {how} {when}; its messages are above", "node_died", node=name, exit_code=code)


def _is_topic_readers(args, i) -> bool:
    """Whether ``args[i]`` is a graph.await_topic_readers override or the -p before one."""
    a = args[i]
    return a.startswith("graph.await_topic_readers:=") or (a == "-p" and i + 1 < len(args)
                                                           and args[i + 1].startswith("graph.await_topic_readers:="))


class OutsideWatch:
    """What a run checks of its outside nodes (docs/contract.md): each announces itself on /graph/ready within
    ``timeout`` s of the start (``announced``: the names heard), publishes its role's topics of the graph with
    their types and no topic of another role. ``check`` (every 0.5 s) returns the GraphStopped ("contract",
    naming the node, its command and its log's last lines) of the first problem, None while there is none."""

    def __init__(self, node, outside: dict, logs, timeout: float, announced: set):
        self.node, self.outside, self.logs, self.timeout, self.announced = node, outside, logs, timeout, announced
        self._t0 = time.monotonic()
        self._next = 0.0
        self._heard: dict[str, float] = {}

    def command(self, name) -> str:
        """The outside node's command line, shell-quoted."""
        import shlex

        return shlex.join(self.outside[name])

    def log(self, name):
        """The path of the outside node's log file in ``logs``."""
        from pathlib import Path

        return Path(self.logs) / f"{name}.log"

    def tail(self, name, lines=12) -> str:
        """The last ``lines`` of the node's log, as the end of a message (empty without a log)."""
        if self.logs is None:
            return ""
        try:
            text = self.log(name).read_text(errors="replace").rstrip().splitlines()[-lines:]
        except OSError:
            return ""
        body = "\n".join(f"    {x}" for x in text) if text else "    (nothing)"
        return f"; the last lines of its output ({self.log(name)}):\n{body}"

    def check(self, started: bool):
        """The GraphStopped of the first outside node that breaks its role's contract or, while the plant has not
        started (``started`` false), did not announce itself within the timeout; None when there is none or when
        called again within 0.5 s."""
        now = time.monotonic()
        if now < self._next:
            return None
        self._next = now + 0.5
        from tiltrotor_ros.contract import problems

        for name in self.outside:
            if name in self.announced:
                self._heard.setdefault(name, now)
            # what it must publish is looked for 3 s after its announcement (this listener's discovery of its
            # publishers may come after the announcement)
            found = problems(self.node, name, name, published=now - self._heard.get(name, now) > 3.0)
            if found:
                return self._stop(name, "; ".join(found))
            if not started and name not in self.announced and now - self._t0 > self.timeout:
                return self._stop(name, f"did not announce itself on /graph/ready within {self.timeout:g} s (it "
                                        f"publishes String '{name}' there, transient local, once its publishers have "
                                        "matched the readers of graph.await_topic_readers)")
        return None

    def _stop(self, name, what):
        return GraphStopped(f"the outside {name} ({self.command(name)}) {what}: see docs/contract.md{self.tail(name)}",
                            "contract", node=name)


class _Stop(Exception):
    """The run ends before the plant started (``stop`` in _run says why)."""


def _await_remote(node, ex, intr, procs, remote, announced, timeout, peers, progress):
    """Spin until every node of ``remote`` (on the other host) announced itself ready; a GraphStopped
    ("peer_missing", naming the nodes and ``peers``) after ``timeout`` s, or ("node_died") if a local node
    ends meanwhile; None once all are there, or once the plant has ended its flight (exit 0: the plant waits for
    the same announcements, graph.await_ready, before it flies, so it heard them; this listener's copies can
    come later than a whole short flight on a loaded machine)."""
    end = time.monotonic() + timeout
    said = False
    while not set(remote) <= announced:
        intr.check()
        plant = getattr(procs, "procs", {}).get("plant")
        if plant is not None and plant.poll() == 0:
            return None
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
    from tiltrotor_ros.bagio.wire import view_of

    s = msgs["/sim/plant_status"][-1]
    v = view_of(s)
    status = {k: getattr(v, k) for k in v._fields if k != "header"}
    status |= {"stamp": v.header.stamp, "lockstep": s.mode == s.MODE_LOCKSTEP}
    return status_figures(status, wall, duration, msgs.get("plant_exit_code", 0))
