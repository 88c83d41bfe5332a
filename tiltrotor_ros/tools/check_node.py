"""Check a node of yours against the node contract before flying it (scripts/check_node.sh; docs/contract.md).

    scripts/check_node.sh ROLE 'COMMAND ...' [--bag BAG] [--out DIR] [--params-file F ...]

ROLE is estimator, controller, allocator or trajectory. COMMAND is started as the graph would start it (after
``--ros-args -r __node:=ROLE`` and the run's parameters), alone, and fed tick by tick the inputs of ROLE recorded
in BAG (a run directory of scripts/run.sh, its bag/ or the .mcap; without --bag a 3 s hop is flown first with the
built-in nodes, into DIR/flight). Reported, and written to DIR/check.json (default bags/check_<date-time>_ROLE/):
every tick answered, the answer latency p50 / p99 / max against sim.lockstep_deadline, malformed or non-finite
outputs, topics or types that do not match the contract. The node's output is DIR/ROLE.log.

Exit codes: 0 the node conforms; 1 it does not (each reason printed); 2 bad input (an unknown role, a command
that cannot be run, a bag that cannot be read or lacks the role's inputs); 130 / 143 interrupted.
"""

from __future__ import annotations

import argparse
import datetime
import shlex
import sys
from pathlib import Path

import yaml

#: the flight a check feeds from when no bag is given: a 0.3 m hop with a 20 deg roll in 3 s
HOP = {"name": "check_hop", "description": "the flight scripts/check_node.sh feeds a node from",
       "waypoints": [{"t": 0.0, "position": [0.0, 0.0, 1.0], "rpy_deg": [0, 0, 0]},
                     {"t": 2.0, "position": [0.3, 0.0, 1.1], "rpy_deg": [20, 0, 0]},
                     {"t": 3.0, "position": [0.3, 0.0, 1.1]}]}


def main(argv=None) -> int:
    """The ``scripts/check_node.sh`` command (usage and exit codes: module docstring)."""
    from tiltrotor_ros.graph.check import ANSWER

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("role", help=", ".join(ANSWER))
    ap.add_argument("command", help="the command that starts your node (one argument: quote it)")
    ap.add_argument("--bag", help="a recorded run to feed from (default: a 3 s hop flown first)")
    ap.add_argument("--out", type=Path, help="directory for check.json and the node's log")
    ap.add_argument("--params-file", action="append", default=[], type=Path,
                    help="parameter file for the node (and the flight), e.g. another sim.lockstep_deadline")
    args = ap.parse_args(argv)
    from tiltrotor_ros.runtime.errors import ParameterError
    from tiltrotor_ros.graph.check import CheckError, check_node
    from tiltrotor_ros.graph.mission import ROOT, MissionSpec, fly_mission, outside_nodes
    from tiltrotor_ros.graph.processes import GraphStopped
    from tiltrotor_ros.bagio.recording import RecordingError, load

    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    out = args.out or ROOT / "bags" / f"check_{stamp}_{args.role}"
    try:
        if args.role not in ANSWER:
            raise CheckError(f"role {args.role!r}: one of {', '.join(ANSWER)}")
        command = list(dict(outside_nodes({args.role: args.command}))[args.role])
        if (out / "check.json").exists():
            raise CheckError(f"{out / 'check.json'} exists; choose another --out (nothing was overwritten)")
        if args.bag:
            rec = load(args.bag, warn_as="check")
        else:
            out.mkdir(parents=True, exist_ok=True)
            wp = out / "check_hop.yaml"
            wp.write_text(yaml.safe_dump(HOP))
            print(f"check: flying a 3 s hop with the built-in nodes into {out / 'flight'} ...", flush=True)
            s = fly_mission(MissionSpec.build(str(wp), params_files=args.params_file, viz=False), out=out / "flight",
                            progress=False)
            if not s["completed"]:
                print(f"check: the flight to feed from did not complete: {s.get('stopped')}", file=sys.stderr)
                return 1
            rec = load(out / "flight", warn_as="check")
        print(f"check: {args.role} = {shlex.join(command)}", flush=True)
        r = check_node(args.role, command, rec, out, params_files=args.params_file)
    except (CheckError, ParameterError, RecordingError) as exc:
        print(f"check: {exc}", file=sys.stderr)
        return 2
    except GraphStopped as exc:
        print(f"check: {exc}", file=sys.stderr)
        return 128 + (exc.signum or 2)
    print(report(r))
    return 0 if r["conforms"] else 1


def report(r: dict) -> str:
    """The result ``r`` of a check (graph/check.py check_node) as the text to print: ticks answered, latency (ms)
    against the deadline, outputs per topic, where the report and the node's log are, whether it conforms and why
    not."""
    lat = r["latency_s"]
    lines = [f"{r['role']}: {r['answered']} of {r['ticks']} ticks answered"
             + (f"; latency p50 {lat['p50'] * 1e3:.1f} ms, p99 {lat['p99'] * 1e3:.1f} ms, max "
                f"{lat['max'] * 1e3:.1f} ms (deadline {r['deadline_s'] * 1e3:.0f} ms)" if lat else ""),
             "outputs: " + ", ".join(f"{t} {n}" for t, n in r["outputs"].items()),
             f"report: {Path(r['out']) / 'check.json'}; the node's output: {r['log']}"]
    if r["conforms"]:
        lines.append("CONFORMS: every tick answered in time, every output well formed and finite, topics and types "
                     "as docs/contract.md says")
    else:
        lines.append("DOES NOT CONFORM:")
        lines += [f"  - {x}" for x in r["reasons"]]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
