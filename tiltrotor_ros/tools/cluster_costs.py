"""What the campaign engine's cluster path costs, measured on one machine (as root; scripts/cluster_costs.sh).

    python -m tiltrotor_ros.tools.cluster_costs [--out DIR] [--campaign smoke] [--workers 2]
                                                [--profiles direct,wired,wifi,bad-wifi]

The campaign is flown once on a local Ray of this machine (one node, --cpus-per-mission 1, as many CPUs as the
cluster's workers have together) and once on a Ray cluster of network namespaces per link profile
(graph/testbed.py: a head with no CPU, WORKERS workers of one CPU each, Ray started as docs/campaigns.md says;
"direct" is a kernel bridge, the others the user-space relay with that profile on every path). The last worker
does not see the campaign's directory, so its runs come back as archives. All of it shares this machine's cores:
the figures are the cluster path's overhead, not scaling. Writes report.md, summary.json and costs.png into DIR
(default bags/cluster_costs_<date-time>/), each campaign under campaigns/ (a cluster's in
cluster_<profile>/campaign/). Exit 0 when every campaign completed, 1 otherwise, 2 on bad input (not root, an
unknown profile or campaign).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from tiltrotor_ros.runtime.errors import ParameterError

ROOT = Path(__file__).resolve().parents[2]


def _campaign(cmd: list[str], env: dict, out: Path) -> dict:
    t0 = time.monotonic()
    r = subprocess.run(cmd + ["--out", str(out)], env=env, capture_output=True, text=True, timeout=3600, cwd=ROOT)
    wall = time.monotonic() - t0
    (out / "driver.log").parent.mkdir(parents=True, exist_ok=True)
    (out / "driver.log").write_text(r.stdout + r.stderr)
    summary = json.loads((out / "campaign.json").read_text()) if (out / "campaign.json").is_file() else {}
    return {"exit": r.returncode, "command_wall_s": wall, "summary": summary}


def _row(name: str, run: dict) -> dict:
    s = run["summary"]
    rows = s.get("rows", [])

    def med(key, pick=lambda r: True):
        v = [float(r[key]) for r in rows if pick(r) and r.get(key) not in (None, "")]
        return statistics.median(v) if v else None

    return {"config": name, "exit": run["exit"], "completed": s.get("completed"), "missions": s.get("missions"),
            "campaign_wall_s": s.get("wall_time_s"), "command_wall_s": run["command_wall_s"],
            "missions_per_hour": s.get("missions_per_hour"), "nodes": s.get("nodes"),
            "mission_wall_s_median": med("wall_s"), "mission_cpu_s_median": med("cpu_s"),
            "returned_s_shared_median": med("returned_s", lambda r: r.get("archive_bytes") in (None, "")),
            "returned_s_archive_median": med("returned_s", lambda r: r.get("archive_bytes") not in (None, "")),
            "archive_bytes_median": med("archive_bytes")}


def main(argv=None) -> int:
    """The ``cluster_costs`` command (usage and exit codes: module docstring)."""
    ap = argparse.ArgumentParser(prog="cluster_costs", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, help="output directory (default bags/cluster_costs_<date-time>/)")
    ap.add_argument("--campaign", default="smoke", help="a campaign name of params/campaigns/ or a file (default "
                    "smoke: five 10 s hover missions)")
    ap.add_argument("--workers", type=int, default=2, help="worker nodes of the cluster, one CPU each (default 2)")
    ap.add_argument("--profiles", default="direct,wired,wifi,bad-wifi",
                    help="link profiles of the cluster's paths, comma-separated; direct: a kernel bridge")
    args = ap.parse_args(argv)
    from tiltrotor_ros.graph.link import load_link

    try:
        if os.geteuid() != 0:
            raise ParameterError("the cluster is made of network namespaces: run this as root")
        if not 1 <= args.workers <= 8:
            raise ParameterError(f"--workers {args.workers}: give 1 to 8")
        profiles = list(dict.fromkeys(p.strip() for p in args.profiles.split(",") if p.strip()))
        if not profiles:
            raise ParameterError(f"--profiles {args.profiles!r}: give one or more of direct and params/links/'s names")
        for p in profiles:
            if p != "direct":
                load_link(p)
        listed = subprocess.run([sys.executable, "-m", "tiltrotor_ros.tools.campaign", args.campaign, "--list"],
                                capture_output=True, text=True, cwd=ROOT)
        if listed.returncode != 0:
            raise ParameterError(listed.stderr.strip().removeprefix("campaign: "))
    except ParameterError as exc:
        print(f"cluster_costs: {exc}", file=sys.stderr)
        return 2
    out = args.out or ROOT / "bags" / f"cluster_costs_{datetime.datetime.now():%Y%m%d-%H%M%S}"
    (out / "campaigns").mkdir(parents=True, exist_ok=True)
    campaign = [str(ROOT / "scripts" / "campaign.sh"), args.campaign, "--cpus-per-mission", "1"]
    rows = []
    print(f"cluster_costs: [1/{len(profiles) + 1}] one node (a local Ray of {args.workers} CPUs)", flush=True)
    run = _campaign(campaign + ["--num-cpus", str(args.workers)], dict(os.environ), out / "campaigns" / "one_node")
    rows.append(_row("one node", run))
    try:
        _clusters(args, profiles, campaign, out, rows)
    except (RuntimeError, subprocess.TimeoutExpired) as exc:
        print(f"cluster_costs: the cluster could not be made or flown: {str(exc).strip()[-800:]}", file=sys.stderr)
        return 1
    for r in rows:
        print(f"  {r['config']:<22} exit {r['exit']}, {r['completed']}/{r['missions']} completed in "
              f"{r['campaign_wall_s'] or 0:.0f} s: {r['missions_per_hour'] or 0:.0f} missions/h; mission wall "
              f"{_f(r['mission_wall_s_median'])} s, CPU {_f(r['mission_cpu_s_median'])} s; back in "
              f"{_f(r['returned_s_shared_median'])} s (shared), {_f(r['returned_s_archive_median'])} s (archive of "
              f"{_mb(r['archive_bytes_median'])} MB)", flush=True)
    summary = {"campaign": args.campaign, "workers": args.workers, "cpus": os.cpu_count(), "rows": rows}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    _plot(out / "costs.png", rows)
    (out / "report.md").write_text(_report(summary))
    print(f"wrote {out / 'report.md'}, {out / 'summary.json'}, {out / 'costs.png'}")
    return 0 if all(r["exit"] == 0 for r in rows) else 1


def _clusters(args, profiles: list[str], campaign: list[str], out: Path, rows: list) -> None:
    """The campaign on a cluster of namespaces per profile (module docstring): a row each into ``rows``."""
    from tiltrotor_ros.graph import testbed

    for k, prof in enumerate(profiles, start=2):
        print(f"cluster_costs: [{k}/{len(profiles) + 1}] cluster of {args.workers} workers, {prof}", flush=True)
        private = out / "campaigns" / f"cluster_{prof}"      # the last worker mounts a private tmpfs over it
        private.mkdir(parents=True, exist_ok=True)
        with testbed.cluster_hosts(args.workers, None if prof == "direct" else prof) as bed:
            t0 = time.monotonic()
            env = testbed.start_ray(bed, ROOT, out / "homes" / prof, mounts={args.workers - 1: [(None, str(private))]})
            start_s = time.monotonic() - t0
            cmd = ["ip", "netns", "exec", bed.head] + campaign + ["--address", f"{bed.head_addr}:{testbed.RAY_PORT}"]
            run = _campaign(cmd, env, private / "campaign")
        rows.append(dict(_row(f"cluster, {prof}", run), ray_start_s=start_s))


def _f(v) -> str:
    return f"{v:.2f}" if isinstance(v, (int, float)) else "-"


def _mb(v) -> str:
    return _f(v / 1e6 if isinstance(v, (int, float)) else None)


def _report(s: dict) -> str:
    lines = [f"# The cluster path's costs: campaign {s['campaign']}", "",
             f"One machine of {s['cpus']} CPUs: a local Ray against a cluster of network namespaces ({s['workers']} "
             "workers of one CPU, the head with none; the last worker does not see the campaign's directory). "
             "Every node shares the same cores: this is overhead, not scaling.", "",
             "| configuration | completed | campaign wall [s] | missions/h | mission wall, median [s] | "
             "mission CPU, median [s] | back, shared [s] | back, archive [s] | archive [MB] | Ray start [s] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in s["rows"]:
        lines.append(f"| {r['config']} | {r['completed']}/{r['missions']} | {_f(r['campaign_wall_s'])} | "
                     f"{_f(r['missions_per_hour'])} | {_f(r['mission_wall_s_median'])} | "
                     f"{_f(r['mission_cpu_s_median'])} | {_f(r['returned_s_shared_median'])} | "
                     f"{_f(r['returned_s_archive_median'])} | {_mb(r['archive_bytes_median'])} | "
                     f"{_f(r.get('ray_start_s'))} |")
    lines += ["", "Campaign wall: from the engine's start to its last result (one node: its local Ray's start "
              "included; a cluster's Ray was started before, column Ray start). Back: from a flight's end on its "
              "worker to its run directory in the campaign's `--out` (the result through Ray; for a worker without "
              "the directory, its archive too).", ""]
    return "\n".join(lines)


def _plot(path: Path, rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    names = [r["config"] for r in rows]
    ax[0].barh(names, [r["missions_per_hour"] or 0 for r in rows], color="tab:blue")
    ax[0].set_xlabel("missions per hour")
    ax[0].invert_yaxis()
    wall = [r["mission_wall_s_median"] or 0 for r in rows]
    ax[1].barh(names, wall, color="tab:gray", label="mission wall")
    ax[1].barh(names, [r["returned_s_archive_median"] or r["returned_s_shared_median"] or 0 for r in rows],
               left=wall, color="tab:orange", label="then back to --out (an archive where there is one)")
    ax[1].set_xlabel("s (median per mission)")
    ax[1].invert_yaxis()
    ax[1].legend(loc="lower right")
    fig.suptitle("The campaign engine on one node and on a cluster of namespaces (same cores)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
