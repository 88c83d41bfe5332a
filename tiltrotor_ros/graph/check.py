"""Checking a node of the user's against the node contract (docs/contract.md; tools/check_node.py is its command
line, scripts/check_node.sh): the node runs alone in its role and gets, tick by tick as the plant's lockstep
would give them, that role's inputs recorded in a bag; every answer is timed and decoded.

What is reported: whether every tick was answered, the answer latency (p50, p99, max) against
sim.lockstep_deadline, messages that are not valid CDR of their type or hold non-finite values, and what the node
publishes or takes against the contract (contract.problems). The node conforms when none of these is wrong and
at most 1 % of its answers came after the deadline.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from tiltrotor_ros.contract import MUST
from tiltrotor_ros.nodes.topics import TOPICS
from tiltrotor_ros.runtime.output import write_json

#: the node name of the check's own participant (the node under test waits for its subscriptions)
CHECKER = "check_node"
#: the topic whose message stamped t_k is the answer to tick k, by role: the last a role must publish
ANSWER = {role: TOPICS[must[-1]] for role, must in MUST.items()}
#: ticks without an answer in a row after which the check stops feeding the node
SILENT_TICKS = 5


class CheckError(ValueError):
    """Bad input to the check (exit 2): the message says what and how to fix it."""


def role_ticks(rec, role: str) -> list[tuple[int, list[tuple[str, bytes]]]]:
    """[(stamp, [(topic, bytes), ...])] of the inputs of ``role`` recorded in ``rec``, one entry per tick the
    recorded node answered (ANSWER), in the order the graph delivers them: the estimator's as the plant published
    them in the tick (graph/replay.py), the others' every input stamped with the tick."""
    from tiltrotor_ros.bagio.bag import cdr_stamp_ns
    from tiltrotor_ros.graph.replay import _recorded_first, _ticks
    from tiltrotor_ros.nodes.topics import consumed_by

    inputs = [t.name for t in consumed_by(role)]
    missing = [t for t in inputs if t not in rec.types]
    if missing or ANSWER[role] not in rec.types:
        raise CheckError(f"{rec.path}: no {', '.join(missing or [ANSWER[role]])} in the bag, which checking a "
                         f"{role} needs; give a bag of scripts/run.sh (it records every topic)")
    answered = sorted(_recorded_first(rec, ANSWER[role]))
    if role == "estimator":
        keep = set(inputs)
        asked = set(answered)
        return [(s, [(t, d) for t, d in msgs if t in keep]) for s, msgs in _ticks(rec, False) if s in asked]
    by_stamp: dict[int, list] = {}
    for topic, data in ((t, d) for t in inputs for _, d in rec.by_topic(t)):
        by_stamp.setdefault(cdr_stamp_ns(data), []).append((topic, data))
    ticks = [(s, by_stamp[s]) for s in answered if s in by_stamp]
    if not ticks:
        raise CheckError(f"{rec.path}: not one tick with the {role}'s inputs and its recorded answer")
    return ticks


def nonfinite(value) -> bool:
    """Whether a wire-layer view (tiltrotor_ros/bagio/wire.py) holds a NaN or an infinity in any numeric field."""
    if isinstance(value, float):
        return not math.isfinite(value)
    if isinstance(value, np.ndarray):
        return value.dtype.kind == "f" and not bool(np.all(np.isfinite(value)))
    if isinstance(value, (tuple, list)):
        return any(nonfinite(v) for v in value)
    return False


def check_node(role: str, argv: list[str], rec, out: Path, params_files=(), progress=True) -> dict:
    """Run ``argv`` as the ``role`` node, feed it the recorded inputs of ``rec`` tick by tick, and judge it; the
    result (also out/check.json). The node's output goes to out/ROLE.log."""
    from tiltrotor_ros import contract
    from tiltrotor_ros.bagio import wire
    from tiltrotor_ros.bagio.bag import cdr_stamp_ns, message_class
    from tiltrotor_ros.core.params import default_files
    from tiltrotor_ros.graph.processes import GraphStopped, Interrupted, Interruptions, Processes, listener
    from tiltrotor_ros.graph.replay import _publishers, run_params
    from tiltrotor_ros.nodes.topics import RELIABLE, TOPIC_TYPE, produced_by

    if role not in ANSWER:
        raise CheckError(f"role {role!r}: one of {', '.join(ANSWER)}")
    params, common, _ = run_params(rec, params_files)
    deadline, in_a_row = params["sim.lockstep_deadline"], params["sim.lockstep_deadline_ticks"]
    announce_timeout = params["graph.outside_announce_timeout"]
    ticks = role_ticks(rec, role)
    outputs = [t.name for t in produced_by(role)]
    out.mkdir(parents=True, exist_ok=True)
    log = out / f"{role}.log"
    procs = Processes()
    arrivals: dict[str, dict[int, tuple[float, bytes]]] = {t: {} for t in outputs}
    extra: dict[str, int] = {t: 0 for t in outputs}              # answers to a stamp seen before
    result = {"role": role, "command": list(argv), "bag": str(rec.path), "log": str(log), "deadline_s": deadline,
              "ticks": len(ticks)}
    reasons: list[str] = []
    latencies: list[float] = []
    unanswered: list[float] = []
    stopped_early = None
    with Interruptions("check") as intr, listener(CHECKER) as (node, ex):
        from std_msgs.msg import String

        from tiltrotor_ros.nodes.topics import READY_QOS, READY_TOPIC

        heard: set[str] = set()
        node.create_subscription(String, READY_TOPIC, lambda m: heard.add(m.data), READY_QOS)
        for t in outputs:
            def on_output(data, t=t):
                got = arrivals[t]
                s = cdr_stamp_ns(data) if len(data) >= 12 else -1
                if s in got:
                    extra[t] += 1
                else:
                    got[s] = (time.monotonic(), data)
            node.create_subscription(message_class(TOPIC_TYPE[t]), t, on_output, RELIABLE, raw=True)
        inputs = sorted({t for _, msgs in ticks for t, _ in msgs})
        pubs = _publishers(node, rec, inputs)
        readers = ",".join(f"{CHECKER}@{t}" for t in outputs)
        # as the graph starts it (graph/run.py), with the recorded run's arguments (run.json), but the readers it
        # waits for are this check's
        own = list((rec.run or {}).get("nodes", {}).get(role, []))
        args = [*argv, "--ros-args", "-r", f"__node:={role}",
                *[a for f in default_files() for a in ("--params-file", str(f))], *common, *own,
                "-p", f"graph.await_readers:={CHECKER}", "-p", "graph.peers:=''", "-p", "sim.lockstep:=true",
                "-p", f"graph.await_topic_readers:={readers}"]
        try:
            intr.armed = True
            try:
                procs.start_command(role, args, log=log)
            except OSError as exc:
                raise CheckError(f"{' '.join(argv)}: cannot be started ({exc.strerror})") from None
            t0 = next_look = time.monotonic()
            found = []
            while role not in heard:                                   # the node announces itself
                intr.check()
                if time.monotonic() > next_look:                      # a wrong type is said at once
                    next_look += 0.5
                    found = contract.problems(node, role, role)
                    if found:
                        stopped_early = "it did not announce itself, and its topics break the contract"
                        break
                if procs.dead():
                    stopped_early = f"it exited with {procs.dead()[1]} before it announced itself"
                    break
                if time.monotonic() - t0 > announce_timeout:
                    stopped_early = (f"it did not announce itself on /graph/ready within {announce_timeout:g} s "
                                     "(docs/contract.md \"Ready\")")
                    break
                ex.spin_once(timeout_sec=0.05)
            if stopped_early is None:
                _await_matches(node, ex, pubs, role, intr)
                stopped_early = _feed(node, ex, intr, procs, ticks, pubs, arrivals[ANSWER[role]], deadline, in_a_row,
                                      latencies, unanswered, progress)
                end = time.monotonic() + 0.3                           # the last tick's other outputs
                while time.monotonic() < end:
                    ex.spin_once(timeout_sec=0.05)
            found = found or contract.problems(node, role, role, published=stopped_early is None)
        except Interrupted as exc:
            raise GraphStopped("interrupted", "interrupted", signum=exc.signum) from None
        finally:
            intr.armed = False
            procs.stop(recorder=None)
    # what came: decoded by the wire layer (malformed: not CDR of the type) and looked at (non-finite)
    malformed, bad_values = {}, {}
    for t in outputs:
        codec = wire.codec(TOPIC_TYPE[t])
        for s, (_, data) in sorted(arrivals[t].items()):
            try:
                view = codec.decode(data)
            except wire.WireError:
                malformed[t] = malformed.get(t, 0) + 1
                continue
            if nonfinite(view):
                bad_values.setdefault(t, []).append(s * 1e-9)
    answered = len(latencies)
    lat = np.array(latencies) if latencies else np.zeros(0)
    result |= {"announced": role in heard, "answered": answered, "unanswered_at_s": unanswered[:20],
               "latency_s": None if not answered else {"p50": float(np.percentile(lat, 50)),
                                                       "p99": float(np.percentile(lat, 99)), "max": float(lat.max())},
               "past_deadline": int((lat > deadline).sum()) if deadline else 0,
               "malformed": malformed, "non_finite": {t: {"count": len(v), "first_at_s": v[0]}
                                                      for t, v in bad_values.items()},
               "answered_twice": {t: n for t, n in extra.items() if n}, "contract": found,
               "outputs": {t: len(arrivals[t]) for t in outputs}, "stopped_early": stopped_early}
    if stopped_early:
        reasons.append(stopped_early)
    if answered < len(ticks) and not stopped_early:
        reasons.append(f"{len(ticks) - answered} of {len(ticks)} ticks unanswered (first at t = "
                       f"{unanswered[0]:.2f} s)")
    if answered and deadline and result["past_deadline"] > 0.01 * answered:
        reasons.append(f"{result['past_deadline']} of {answered} answers after sim.lockstep_deadline = {deadline:g} s "
                       f"(p99 {result['latency_s']['p99']:.3f} s)")
    reasons += [f"{n} malformed message(s) on {t} (not CDR of {TOPIC_TYPE[t]})" for t, n in malformed.items()]
    reasons += [f"{len(v)} message(s) on {t} with NaN or infinite values (first at t = {v[0]:.2f} s)"
                for t, v in bad_values.items()]
    reasons += found
    result["conforms"] = not reasons
    result["reasons"] = reasons
    write_json(out / "check.json", result)
    result["out"] = str(out)
    return result


def _await_matches(node, ex, pubs, role, intr, timeout=5.0):
    """Spin until every subscription the node under test has on an input is matched by this check's publisher
    (it announced itself; its subscriptions may have been discovered before or after)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        intr.check()
        if all(p.get_subscription_count() >= sum(i.node_name == role for i in node.get_subscriptions_info_by_topic(t))
               for t, p in pubs.items()):
            return
        ex.spin_once(timeout_sec=0.05)


def _feed(node, ex, intr, procs, ticks, pubs, answers, deadline, in_a_row, latencies, unanswered, progress):
    """Publish each tick's inputs and wait for its answer (at most max(5 deadlines, 5 s)); the latencies and the
    stamps of unanswered ticks go into the lists. Returns why it stopped before the last tick, or None."""
    wait = max(5.0 * deadline, 5.0) if deadline else 5.0
    silent = late = 0
    next_report = time.monotonic() + 2.0
    for s, msgs in ticks:
        intr.check()
        sent = time.monotonic()
        for topic, data in msgs:
            pubs[topic].publish(data)
        while s not in answers and time.monotonic() - sent < wait:
            ex.spin_once(timeout_sec=0.01)
            if procs.dead():
                return f"it exited with {procs.dead()[1]} at t = {s * 1e-9:.2f} s of the bag"
        if s not in answers:
            unanswered.append(s * 1e-9)
            silent += 1
            if silent >= SILENT_TICKS:
                return f"it stopped answering: no answer to {SILENT_TICKS} ticks in a row from t = " \
                       f"{unanswered[-SILENT_TICKS]:.2f} s (each waited {wait:g} s)"
            continue
        silent = 0
        lat = answers[s][0] - sent
        latencies.append(lat)
        late = late + 1 if deadline and lat > deadline else 0
        if late >= in_a_row:
            return (f"{late} answers in a row after sim.lockstep_deadline = {deadline:g} s (the last after {lat:.2f} "
                    "s): the plant would end the run there")
        if progress and time.monotonic() > next_report:
            print(f"  check t = {s * 1e-9:6.2f} / {ticks[-1][0] * 1e-9:.2f} s, {len(latencies)} answered", flush=True)
            next_report += 2.0
    return None
