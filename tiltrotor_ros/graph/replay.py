"""Replaying a recorded run (tools/replay.py is its command line, scripts/replay.sh): ``play`` publishes a
recording on its own timeline; ``replay_nuc`` feeds its Pixhawk/Vicon side tick by tick into live NUC nodes
(started, watched and stopped with graph/processes.py) and compares their outputs with the recorded ones."""

from __future__ import annotations

import datetime
import signal
import sys
import time
from pathlib import Path

import numpy as np

from tiltrotor_ros.bagio.bag import cdr_stamp_ns, message_class
from tiltrotor_ros.graph.compose import module_of
from tiltrotor_ros.bagio.recording import Recording, RecordingError, recorded_params
from tiltrotor_ros.runtime.output import write_json

SKIP = {"/rosout", "/parameter_events", "/graph/ready"}
#: replayed in --nuc mode (the Pixhawk/Vicon side); the plant publishes them in this order in a tick
PIXHAWK = ("/clock", "/sim/lockstep", "/vicon/omav/pose", "/pixhawk/imu", "/pixhawk/actuator_state")
#: the live nodes' outputs that are compared with the recording, by node
OUTPUTS = {"estimator": ("/nuc/odometry", "/nuc/acceleration", "/nuc/estimator_status"),
           "controller": ("/nuc/jerk_command", "/nuc/controller_status"),
           "allocator": ("/pixhawk/actuator_command", "/nuc/allocation_status"),
           "regulator": ("/pixhawk/actuator_command", "/nuc/controller_status")}
CHAIN = ("estimator", "controller", "allocator")
#: the chain of NUC nodes by the recorded run's vehicle (run.json meta.vehicle; graph/mission.py VEHICLES)
CHAINS = {"omav": CHAIN, "fasthex": ("estimator", "regulator")}
#: the topic whose message stamped t_k ends tick k, by last live node
ANSWER = {"estimator": "/nuc/estimator_status", "controller": "/nuc/jerk_command",
          "allocator": "/pixhawk/actuator_command", "regulator": "/pixhawk/actuator_command"}


def chain_of(rec: Recording) -> tuple[str, ...]:
    """The NUC chain of the recorded run's vehicle (the OMAV's without a run.json)."""
    return CHAINS[((rec.run or {}).get("meta") or {}).get("vehicle", "omav")]


class ReplayError(RecordingError):
    """Bad input: the message says what and how to fix it (exit 2)."""


def _publishers(node, rec: Recording, topics):
    from tiltrotor_ros.nodes.topics import RELIABLE

    pubs, missing = {}, []
    for t in topics:
        try:
            pubs[t] = node.create_publisher(message_class(rec.types[t]), t, RELIABLE)
        except (ImportError, AttributeError, ValueError):
            missing.append(f"{t} ({rec.types[t]})")
    if missing:
        print(f"replay: warning: not replayed, type not installed here: {', '.join(missing)}", file=sys.stderr)
    return pubs


# ---------------------------------------------------------------------------------------------- play
def play(rec: Recording, rate=1.0, topics=None, wait=1.0, await_ready=(), progress=True) -> dict:
    """Publish the recording on its own timeline; the figures of the replay. Starts after ``wait`` s of
    discovery, once its publishers matched every subscription the graph lists and the nodes of
    ``await_ready`` announced themselves on /graph/ready (nodes/handshake.py ReadyGate)."""
    chosen = [t for t in rec.types if t not in SKIP and (topics is None or t in topics)]
    if topics is not None and (unknown := sorted(set(topics) - set(rec.types))):
        raise ReplayError(f"{rec.path}: no topic {', '.join(unknown)} in the bag; it holds "
                          f"{', '.join(sorted(rec.types))}")
    from tiltrotor_ros.graph.processes import GraphStopped, Interrupted, Interruptions, listener

    with Interruptions("replay") as intr, listener("replay") as (node, ex):
        intr.armed = True
        try:
            return _play(rec, node, ex, intr, chosen, rate, wait, await_ready, progress)
        except Interrupted as exc:
            raise GraphStopped(f"interrupted by {signal.Signals(exc.signum).name}", "interrupted",
                               signum=exc.signum) from None
        finally:
            intr.armed = False
            intr.stage = "after"


def _play(rec, node, ex, intr, chosen, rate, wait, await_ready, progress) -> dict:
    """The body of :func:`play`, on its listener ``node`` and executor ``ex``."""
    from tiltrotor_ros.nodes.handshake import ReadyGate

    pubs = _publishers(node, rec, chosen)
    heard = _listen_ready(node)
    start = time.monotonic()
    gate = None
    # discovery for `wait` s and the awaited announcements first; then the publishers must have matched
    # every subscription listed by then (a gate made earlier would pass before anyone subscribed)
    while gate is None or not gate.check():
        intr.check()
        if gate is None and time.monotonic() >= start + wait and set(await_ready) <= heard:
            gate = ReadyGate(node, "", announce=False, peers=",".join(await_ready))
        if time.monotonic() > start + wait + 60.0:
            raise RuntimeError("not started: " + "; ".join(
                (gate.pending() if gate else [])
                + [f"no /graph/ready from {n} (--await-ready)" for n in await_ready if n not in heard]))
        ex.spin_once(timeout_sec=0.05)
    msgs = [m for m in rec.messages if m[1] in pubs]
    if not msgs:
        raise ReplayError(f"{rec.path}: nothing to replay on {', '.join(chosen) or 'no topic'}")
    t0 = msgs[0][0]
    wall0 = next_report = time.monotonic()
    for i, (t, topic, data) in enumerate(msgs):
        if rate > 0:
            due = wall0 + (t - t0) * 1e-9 / rate
            while (left := due - time.monotonic()) > 0:
                ex.spin_once(timeout_sec=min(left, 0.05))
        pubs[topic].publish(data)
        intr.check()
        if progress and time.monotonic() > next_report:
            print(f"  replay t = {(t - t0) * 1e-9:6.2f} / {(msgs[-1][0] - t0) * 1e-9:.2f} s "
                  f"({i}/{len(msgs)} messages)",
                  flush=True)
            next_report += 2.0
    ex.spin_once(timeout_sec=0.2)
    wall = time.monotonic() - wall0
    span = (msgs[-1][0] - t0) * 1e-9
    return {"mode": "play", "bag": str(rec.path), "complete_bag": rec.complete, "messages": len(msgs),
            "topics": sorted(pubs), "sim_span_s": span, "wall_time_s": wall, "rate": rate,
            "achieved_rate": span / wall if wall > 0 else float("nan")}


# ---------------------------------------------------------------------------------------------- NUC
def run_params(rec: Recording, extra_files=()):
    """The parameters the recorded NUC nodes ran with (bagio/recording.py ``recorded_params``), the node
    arguments to start them with again, and each chain node's own recorded arguments."""
    params, args = recorded_params(rec, extra_files)
    node_args = {n: list((rec.run or {}).get("nodes", {}).get(n, [])) for n in chain_of(rec)}
    return params, args, node_args


def _ticks(rec: Recording, with_reference: bool):
    """[(stamp, [(topic, data) in the plant's order])] of the recorded Pixhawk/Vicon side, one per tick."""
    need = list(PIXHAWK) + (["/nuc/reference"] if with_reference else [])
    missing = [t for t in need if t not in rec.types]
    if missing:
        raise ReplayError(f"{rec.path}: no {', '.join(missing)} in the bag, which replaying into the NUC nodes "
                          "needs (record every topic: scripts/run.sh does)")
    from rclpy.serialization import deserialize_message

    clock, imu, state, tick = (_recorded_first(rec, t) for t in
                               ("/clock", "/pixhawk/imu", "/pixhawk/actuator_state", "/sim/lockstep"))
    pose = _recorded_first(rec, "/vicon/omav/pose")                 # by measurement stamp
    ref = _recorded_first(rec, "/nuc/reference") if with_reference else {}
    lockstep = message_class(rec.types["/sim/lockstep"])
    ticks = []
    for s in sorted(clock):
        if s not in imu or s not in state or s not in tick or (with_reference and s not in ref):
            break                                          # a truncated bag ends mid-tick
        # the poses the plant published in this tick, as its /sim/lockstep message lists them
        listed = [m.sec * 1_000_000_000 + m.nanosec for m in deserialize_message(tick[s], lockstep).mocap_stamps]
        if any(p not in pose for p in listed):
            break
        msgs = [("/clock", clock[s]), ("/sim/lockstep", tick[s])] + [("/vicon/omav/pose", pose[p]) for p in listed]
        msgs += [("/pixhawk/imu", imu[s])] + ([("/nuc/reference", ref[s])] if with_reference else [])
        ticks.append((s, msgs + [("/pixhawk/actuator_state", state[s])]))
    if not ticks:
        raise ReplayError(f"{rec.path}: not one complete tick (/clock with its IMU sample and actuator state)")
    return ticks


def _numeric(msg, prefix="", out=None) -> dict[str, np.ndarray]:
    """Field groups of a message as float arrays (headers and strings left out)."""
    out = {} if out is None else out
    for name in msg.get_fields_and_field_types():
        v = getattr(msg, name)
        key = f"{prefix}.{name}" if prefix else name
        if hasattr(v, "get_fields_and_field_types"):
            if name != "header":
                _numeric(v, key, out)
        elif isinstance(v, (bool, int, float)):
            out[key] = np.asarray([v], dtype=float)
        elif not isinstance(v, str):
            try:
                out[key] = np.asarray(v, dtype=float).ravel()
            except (TypeError, ValueError):
                pass                                    # sequences of messages or strings: not compared
    return out


def compare(rec: Recording, live: dict[str, dict[int, bytes]], until: int | None = None) -> dict:
    """Per output topic: stamps compared, identical (all fields equal) and byte-identical counts, largest
    absolute difference per numeric field of the others. Recorded messages stamped after ``until`` (the
    last replayed tick) are left out."""
    from rclpy.serialization import deserialize_message

    res = {}
    for topic, got in live.items():
        if topic not in rec.types:
            res[topic] = {"compared": 0, "note": "not in the recording"}
            continue
        cls = message_class(rec.types[topic])
        recorded = {k: d for k, d in _recorded_first(rec, topic).items() if until is None or k <= until}
        common = sorted(set(recorded) & set(got))
        same_bytes = identical = 0
        diff: dict[str, float] = {}
        for s in common:
            if recorded[s] == got[s]:
                same_bytes += 1
                identical += 1
                continue
            # CDR alignment padding is not initialised by the serializer: equal messages can differ there
            a, b = deserialize_message(recorded[s], cls), deserialize_message(got[s], cls)
            if a == b:
                identical += 1
                continue
            na, nb = _numeric(a), _numeric(b)
            for k in na:
                if k in nb and na[k].shape == nb[k].shape and na[k].size:
                    diff[k] = max(diff.get(k, 0.0), float(np.nanmax(np.abs(na[k] - nb[k]))))
        res[topic] = {"compared": len(common), "identical": identical, "byte_identical": same_bytes,
                      "only_recorded": len(set(recorded) - set(got)), "only_replayed": len(set(got) - set(recorded)),
                      "max_abs_difference": {k: v for k, v in sorted(diff.items()) if v > 0}}
    return res


def replay_nuc(rec: Recording, nodes=None, out: Path | None = None, params_files=(), progress=True,
               stall_timeout=60.0) -> dict:
    """Replay the Pixhawk/Vicon side tick by tick into live NUC nodes (default: the whole chain of the recorded
    vehicle, :func:`chain_of`); compare their outputs."""
    from tiltrotor_ros.bagio.bag import BagWriter

    chain = chain_of(rec)
    asked = list(chain if nodes is None else nodes)
    nodes = [n for n in chain if n in asked]
    if not nodes or nodes != list(chain[:len(nodes)]) or len(nodes) != len(asked):
        heads = " | ".join(",".join(chain[:k]) for k in range(1, len(chain) + 1))
        raise ReplayError(f"--nodes {','.join(asked) or '(none)'}: the live nodes must be a head of this run's chain "
                          f"{' -> '.join(chain)} ({heads})")
    if rec.run is None:
        print("replay: warning: no run.json beside the bag: the NUC nodes start with the default parameters (and "
              "--params-file), which may not be the recorded run's", file=sys.stderr)
    params, common, node_args = run_params(rec, params_files)
    ticks = _ticks(rec, len(nodes) > 1)
    outputs = [t for n in nodes for t in OUTPUTS[n]]
    if not rec.complete:
        # the cut can fall between a tick's inputs and its recorded answers: replay only the ticks whose
        # answers the bag still holds, so that every replayed output has a recorded one to compare with
        last = min((max(_recorded_first(rec, t), default=-1) for t in outputs if t in rec.types), default=None)
        if last is not None and last >= ticks[0][0]:
            ticks = [tk for tk in ticks if tk[0] <= last]
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    out = Path(out) if out else (rec.run_dir or rec.path.parent) / f"replay_{stamp}"
    if (out / "bag").exists():
        raise ReplayError(f"{out / 'bag'} exists; choose another --out (nothing was overwritten)")
    answer = ANSWER[nodes[-1]]
    inputs = sorted({t for _, msgs in ticks for t, _ in msgs})
    from tiltrotor_ros.graph.processes import GraphStopped, Interrupted, Interruptions, Processes, listener

    procs = Processes()
    bag = None
    with Interruptions("replay") as intr, listener("replay") as (node, ex):
        from tiltrotor_ros.nodes.handshake import ReadyGate
        from tiltrotor_ros.nodes.topics import RELIABLE, TOPIC_TYPES, TOPICS

        s = None
        try:
            intr.armed = True
            pubs = _publishers(node, rec, inputs)
            if len(pubs) != len(inputs):
                raise ReplayError("the input types above must be installed (scripts/setup.sh)")
            live: dict[str, dict[int, bytes]] = {t: {} for t in outputs}
            graph_types = {TOPICS[k]: v for k, v in TOPIC_TYPES.items()}
            bag = BagWriter(out / "bag")

            def on_output(topic, data):
                st = cdr_stamp_ns(data)
                live[topic].setdefault(st, data)
                if not bag.has_topic(topic):
                    bag.add_topic(topic, graph_types[topic], [])
                bag.write(topic, data, st)

            for t in outputs:
                cls = message_class(graph_types[t])
                node.create_subscription(cls, t, lambda d, t=t: on_output(t, d), RELIABLE, raw=True)
            heard = _listen_ready(node)
            # the live nodes: the run's arguments, but they answer this replay (its subscriptions) before they
            # start
            for n in nodes:
                args = [*common, *node_args[n], "-p", "graph.await_readers:=replay", "-p",
                        f"graph.peers:={','.join(nodes)}"]
                procs.start(n, [module_of(n)], ["--ros-args", *args])
            wall0 = time.monotonic()
            deadline = wall0 + stall_timeout
            gate = None
            # first every live node announces itself (its publishers matched this replay's subscriptions), then
            # this replay's publishers must have matched their subscriptions (a gate made before the nodes
            # existed would pass at once)
            while gate is None or not gate.check():
                intr.check()
                _check_alive(procs)
                if gate is None and set(nodes) <= heard:
                    gate = ReadyGate(node, "", announce=False, peers=",".join(nodes))
                if time.monotonic() > deadline:
                    raise RuntimeError(f"the live nodes did not get ready within {stall_timeout:g} s (heard: "
                                       f"{', '.join(sorted(heard)) or 'none'}"
                                       + (f"; pending: {'; '.join(gate.pending())})" if gate else ")"))
                ex.spin_once(timeout_sec=0.05)
            next_report = time.monotonic() + 2.0
            recorded_answer = _recorded_first(rec, answer)
            for s, msgs in ticks:
                checked = last_progress = time.monotonic()
                for topic, data in msgs:
                    pubs[topic].publish(data)
                    if not bag.has_topic(topic):
                        bag.add_topic(topic, rec.types[topic], [])
                    bag.write(topic, data, s)
                while s not in live[answer]:                 # each tick is published once (reliable)
                    ex.spin_once(timeout_sec=0.02)
                    now = time.monotonic()
                    if now - checked > 1.0:                  # a live node that died: say so, do not wait
                        checked = now
                        intr.check()
                        _check_alive(procs)
                    if now - last_progress > stall_timeout:
                        raise RuntimeError(f"no {answer} stamped t = {s * 1e-9:.3f} s within {stall_timeout:g} s")
                intr.check()
                if progress and time.monotonic() > next_report:
                    same = sum(recorded_answer.get(x) == d for x, d in live[answer].items())
                    print(f"  replay t = {s * 1e-9:6.2f} / {ticks[-1][0] * 1e-9:.2f} s, {answer} byte-identical so "
                          f"far: {same}/{len(live[answer])}", flush=True)
                    next_report += 2.0
            end = time.monotonic() + 0.5                       # the last tick's other outputs
            while time.monotonic() < end:
                ex.spin_once(timeout_sec=0.05)
            wall = time.monotonic() - wall0
        except Interrupted as exc:
            where = f"at t = {s * 1e-9:.2f} s of the recording" if s is not None else "before the first tick"
            raise GraphStopped(f"interrupted by {signal.Signals(exc.signum).name} {where}; the replayed part is in "
                               f"{out / 'bag'}", "interrupted", signum=exc.signum) from None
        finally:
            intr.armed = False
            intr.stage = "stopping"
            procs.stop(recorder=None)
            if bag is not None:
                bag.close()
        intr.stage = "after"
    result = {"mode": "nuc", "bag": str(rec.path), "complete_bag": rec.complete, "nodes": nodes,
              "run_json": rec.run is not None, "params_files": [str(f) for f in params_files],
              "ticks": len(ticks), "sim_span_s": (ticks[-1][0] - ticks[0][0]) * 1e-9, "wall_time_s": wall,
              "outputs": compare(rec, live, ticks[-1][0])}
    # identical: every output compared and equal in every field, and every tick answered
    outs = result["outputs"]
    result["identical"] = all(v.get("compared", 0) > 0 and v["identical"] == v["compared"] and not v["only_replayed"]
                              and not v["only_recorded"] for v in outs.values()) \
        and outs[answer]["compared"] == len(ticks)
    write_json(out / "compare.json", result)
    _plot(out, rec, live)
    result["out"] = str(out)
    return result


def _listen_ready(node) -> set[str]:
    """The names announced on /graph/ready, as they come."""
    from std_msgs.msg import String

    from tiltrotor_ros.nodes.topics import READY_QOS, READY_TOPIC

    heard: set[str] = set()
    node.create_subscription(String, READY_TOPIC, lambda m: heard.add(m.data), READY_QOS)
    return heard


def _recorded_first(rec, topic, shift=0) -> dict[int, bytes]:
    """The recorded messages of ``topic`` by stamp (+ shift); of a stamp recorded twice (bags of versions
    that re-sent lockstep ticks), the first."""
    out = {}
    for _, d in rec.by_topic(topic):
        out.setdefault(cdr_stamp_ns(d) + shift, d)
    return out


def _check_alive(procs):
    dead = procs.dead()
    if dead:
        raise RuntimeError(f"live node {dead[0]} exited with {dead[1]}; its messages are above")


def _plot(out: Path, rec: Recording, live):
    """Recorded and replayed odometry position, and their difference."""
    if "/nuc/odometry" not in rec.types or not live.get("/nuc/odometry"):
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message

    rec_od = _recorded_first(rec, "/nuc/odometry")
    stamps = sorted(set(rec_od) & set(live["/nuc/odometry"]))
    if not stamps:
        return

    def pos(d):
        p = deserialize_message(d, Odometry).pose.pose.position
        return [p.x, p.y, p.z]

    a = np.array([pos(rec_od[s]) for s in stamps])
    b = np.array([pos(live["/nuc/odometry"][s]) for s in stamps])
    t = np.array(stamps) * 1e-9
    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for i, c in enumerate("xyz"):
        ax[0].plot(t, a[:, i], label=f"{c} recorded")
        ax[0].plot(t, b[:, i], "k--", lw=0.8)
        ax[1].plot(t, (b[:, i] - a[:, i]) * 1e3, label=c)
    ax[0].set_ylabel("odometry position [m]")
    ax[0].set_title("recorded (solid) and replayed (dashed) /nuc/odometry")
    ax[1].set_ylabel("replayed - recorded [mm]")
    ax[1].set_xlabel("t [s]")
    ax[0].legend(loc="upper right")
    ax[1].legend(loc="upper right")
    fig.tight_layout()
    fig.savefig(out / "replay.png", dpi=100)
    plt.close(fig)
