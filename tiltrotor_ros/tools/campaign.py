"""Many missions of the main job from one campaign file, on Ray (scripts/campaign.sh; docs/campaigns.md).

    python -m tiltrotor_ros.tools.campaign FILE [--out DIR] [--address ADDR] [--cpus-per-mission N]
        [--num-cpus N] [--node-timeout S] [--retry-failed] [--list]

FILE: a campaign (params/campaigns/*.yaml; the format: graph/campaign.py), a name of params/campaigns/ or a path.
Every mission is checked before anything flies. Each mission is one Ray task running the main job unchanged (its
own processes, its own ROS domain) into DIR/runs/<id>/; then DIR/campaign.csv, campaign.json, report.md and plots.
Without --address, a Ray instance of this machine only (127.0.0.1, no dashboard), ended with the campaign; with
it, a running Ray cluster (each node set up with the project at the same path and commit: a node without it, or
at another commit, another Ray version or a token that is not the cluster's are refused before anything flies; a
node that does not answer within --node-timeout s is skipped; a flight lost with its node is flown again on
another). --cpus-per-mission (default 2) is each mission's CPU request: a 2-core host flies one at a time.

Rerunning with the same --out resumes: finished missions (completed, or failed: --retry-failed flies those again)
are kept, interrupted and not flown ones are flown again. The first Ctrl-C stops the running missions (each
finishes its bag), marks those not started not_flown, and says how to resume.

Exit codes: 0 every mission completed (whatever its verdict); 1 some failed or were not flown; 130 / 143
interrupted; 2 bad input (nothing flown).
"""

from __future__ import annotations

import argparse
import datetime
import shlex
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def resolve(name: str) -> Path:
    """params/campaigns/<name>.yaml if there is one, otherwise ``name`` as a path."""
    lib = {p.stem: p for p in sorted((ROOT / "params" / "campaigns").glob("*.yaml"))}
    return lib.get(name, Path(name))


def main(argv=None) -> int:
    """The ``scripts/campaign.sh`` command (usage and exit codes: module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("file", help="campaign file: a name of params/campaigns/ or a path")
    ap.add_argument("--out", type=Path, help="output directory (default bags/campaign_<name>_<date-time>/)")
    ap.add_argument("--address", help="a running Ray cluster (e.g. 10.0.0.5:6379 or ray://...); default: a Ray "
                    "instance of this machine only")
    ap.add_argument("--cpus-per-mission", type=float, default=2.0, help="CPUs each mission asks Ray for (default 2)")
    ap.add_argument("--num-cpus", type=int, help="without --address: the CPUs of the local Ray (default: this "
                    "machine's)")
    ap.add_argument("--node-timeout", type=float, default=60.0,
                    help="s each node of the cluster gets to answer before anything flies; one that does not is "
                         "named and skipped (default 60)")
    ap.add_argument("--retry-failed", action="store_true", help="fly failed missions of an earlier run again")
    ap.add_argument("--list", action="store_true", help="list the missions and exit")
    args = ap.parse_args(argv)
    from tiltrotor_ros.runtime.errors import ParameterError
    from tiltrotor_ros.graph.campaign import load_campaign

    try:
        if not 0 < args.node_timeout <= 3600:
            raise ParameterError(f"--node-timeout {args.node_timeout:g}: give a number of seconds in (0, 3600]")
        if not args.cpus_per_mission > 0:
            raise ParameterError(f"--cpus-per-mission {args.cpus_per_mission:g}: give a positive number")
        if args.num_cpus is not None and (args.address or args.num_cpus < 1):
            raise ParameterError("--num-cpus is the size of the local Ray (at least 1); a cluster has its own"
                                 if args.address else f"--num-cpus {args.num_cpus}: give at least 1")
        path = resolve(args.file)
        if not path.exists():
            names = ", ".join(sorted(p.stem for p in (ROOT / "params" / "campaigns").glob("*.yaml")))
            raise ParameterError(f"no such file; give a name of params/campaigns/ ({names}) or a campaign file",
                                 file=path)
        campaign = load_campaign(path)
    except ParameterError as exc:
        print(f"campaign: {exc}", file=sys.stderr)
        return 2
    if args.list:
        for m in campaign.missions:
            print(m.id)
        print(f"{len(campaign.missions)} missions", file=sys.stderr)
        return 0
    out = args.out or ROOT / "bags" / f"campaign_{campaign.name}_{datetime.datetime.now():%Y%m%d-%H%M%S}"
    if out.exists() and not out.is_dir():
        print(f"campaign: --out {out} is a file; give a directory", file=sys.stderr)
        return 2
    from tiltrotor_ros.graph import engine
    from tiltrotor_ros.graph.campaign_report import report

    where = f"the Ray cluster at {args.address}" if args.address else "a local Ray (127.0.0.1)"
    print(f"campaign {campaign.name}: {len(campaign.missions)} missions on {where}, {args.cpus_per_mission:g} CPU(s) "
          f"each; into {out}", flush=True)
    try:
        result = engine.run(campaign.missions, out, address=args.address, cpus_per_mission=args.cpus_per_mission,
                            num_cpus=args.num_cpus, retry_failed=args.retry_failed,
                            node_timeout=args.node_timeout)
    except engine.CampaignError as exc:
        print(f"campaign: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:                     # while Ray was starting: no mission had started
        print("campaign: interrupted before any mission started; nothing was flown", file=sys.stderr)
        return 130
    s = report(campaign, out, result)
    print(f"wrote {out / 'campaign.csv'}, {out / 'report.md'}, {out / 'campaign.json'}"
          + (f" and {', '.join(s['plots'])}" if s["plots"] else ""))
    again = " ".join(shlex.quote(a) for a in ["scripts/campaign.sh", args.file, "--out", str(out)]
                     + (["--address", args.address] if args.address else [])
                     + (["--cpus-per-mission", f"{args.cpus_per_mission:g}"] if args.cpus_per_mission != 2 else [])
                     + (["--node-timeout", f"{args.node_timeout:g}"] if args.node_timeout != 60.0 else []))
    if result["left_running"]:
        print(f"campaign: WARNING: processes it started had not ended 60 s after it stopped and were killed: "
              f"{result['left_running']}", file=sys.stderr)
    rate = f", {s['missions_per_hour']:.1f} missions/h" if s["missions_per_hour"] else ""
    head = (f"{s['completed']} of {s['missions']} completed, {s['failed']} failed, {s['interrupted']} interrupted, "
            f"{s['not_flown']} not flown; {s['flown_now']} flown in {s['wall_time_s']:.0f} s{rate}")
    if result["interrupted"]:
        import signal

        name = signal.Signals(result["interrupted"]).name
        print(f"STOPPED by {name}: {head}. Resume with: {again}")
        return 128 + result["interrupted"]
    if s["failed"] or s["not_flown"] or s["interrupted"]:
        print(f"NOT ALL COMPLETED: {head}. The reasons are in {out / 'report.md'}; "
              f"fly the failed ones again with: {again} --retry-failed")
        return 1
    print(f"DONE: {head}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
