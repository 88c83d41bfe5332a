"""A campaign's results (graph/engine.py flies it): campaign.csv (one row per mission: its coordinates, its
status, and every scalar of its summary.json), campaign.json (the same for scripts, and the campaign's counts,
wall time and throughput), report.md and its plots (position RMSE per trajectory and controller; verdicts per
scenario and controller)."""

from __future__ import annotations

import csv
import json
import math
import statistics
from collections import Counter, defaultdict
from pathlib import Path

from tiltrotor_ros.graph.campaign import Campaign

FIRST = ("id", "trajectory", "controller", "seed", "scenario", "override", "status", "reason", "exit_code", "host",
         "node", "flights", "ros_domain_id", "wall_s", "cpu_s", "returned_s", "archive_bytes")
RMSE = "position_rmse_norm_m"                    # added: the norm of summary.position_rmse_m (x, y, z)


def _scalars(tree, prefix="", out=None) -> dict:
    """Every scalar of a summary, by dotted key (lists left out)."""
    out = {} if out is None else out
    for k, v in (tree or {}).items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            _scalars(v, key + ".", out)
        elif v is None or isinstance(v, (bool, int, float, str)):
            out[key] = v
    return out


def rows(campaign: Campaign, runs: Path, records: dict) -> list[dict]:
    """One row per mission of ``campaign`` that has a record (flown now or before)."""
    out = []
    for m in campaign.missions:
        rec = records.get(m.id)
        if rec is None:
            continue
        row = dict(m.coords())
        row.update({k: rec.get(k) for k in FIRST if k not in row})
        flights = rec.get("flights")             # a mission given up, or never flown: its flights so far
        if flights is None:                      # else the flight that counts is the last one
            flights = rec.get("flight") or (0 if rec.get("status") == "not_flown" else 1)
        row["flights"] = flights
        f = runs / m.id / "summary.json"
        summary = json.loads(f.read_text()) if f.is_file() else {}
        scal = _scalars(summary)
        p = summary.get("position_rmse_m")
        if isinstance(p, dict) and all(isinstance(p.get(a), (int, float)) for a in "xyz"):
            scal[RMSE] = math.sqrt(sum(p[a] ** 2 for a in "xyz"))
        for k, v in scal.items():
            row.setdefault(k, v)
        out.append(row)
    return out


def write_csv(path: Path, table: list[dict]) -> None:
    """Write ``table`` to the CSV file ``path``: the FIRST columns, then every other key sorted; None as empty."""
    cols = list(FIRST) + sorted({k for r in table for k in r} - set(FIRST))
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in table:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})


def _plots(out: Path, table: list[dict]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    made = []
    done = [r for r in table if r["status"] == "completed" and isinstance(r.get(RMSE), (int, float))]
    trajs = sorted({r["trajectory"] for r in done})
    series = sorted({(r["controller"], r["override"]) for r in done})      # an override is a series of its own
    if done:
        from matplotlib.ticker import ScalarFormatter

        fig, ax = plt.subplots(figsize=(max(6.0, 1.2 * len(trajs) * len(series) + 2.0), 4.2))
        width = 0.8 / len(series)
        for j, (c, o) in enumerate(series):
            label = c if o == "none" else f"{c} ({o})"
            for i, t in enumerate(trajs):
                ys = [r[RMSE] * 1e3 for r in done if (r["trajectory"], r["controller"], r["override"]) == (t, c, o)]
                if not ys:
                    continue
                x = i + (j - (len(series) - 1) / 2) * width
                if len(ys) > 2:
                    ax.boxplot([ys], positions=[x], widths=width * 0.7, showfliers=False,
                               medianprops={"color": f"C{j}"})
                ax.scatter([x] * len(ys), ys, s=16, color=f"C{j}", zorder=3, label=label if i == 0 else None)
        ax.set_xticks(range(len(trajs)), trajs, rotation=20, ha="right")
        ax.set_xlim(-0.6, len(trajs) - 0.4)
        ax.set_yscale("log")
        ax.yaxis.set_major_formatter(ScalarFormatter())
        ax.yaxis.set_minor_formatter(ScalarFormatter())
        ax.set_ylabel("position RMSE [mm], log scale")
        ax.set_title("Position RMSE of each mission")
        ax.grid(True, axis="y", which="both", alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "rmse_by_controller.png", dpi=110)
        plt.close(fig)
        made.append("rmse_by_controller.png")
    judged = [r for r in table if r["status"] == "completed"]
    if judged:
        groups = sorted({(r["scenario"], r["controller"]) for r in judged})
        verdicts = ("tracked", "degraded", "lost")
        fig, ax = plt.subplots(figsize=(max(5.0, 0.9 * len(groups) + 2), 4.0))
        bottom = [0] * len(groups)
        colours = {"tracked": "tab:green", "degraded": "tab:orange", "lost": "tab:red"}
        for v in verdicts:
            n = [sum(1 for r in judged if (r["scenario"], r["controller"]) == g and r.get("verdict") == v)
                 for g in groups]
            ax.bar(range(len(groups)), n, bottom=bottom, color=colours[v], label=v)
            bottom = [b + k for b, k in zip(bottom, n)]
        failed = [sum(1 for r in table if (r["scenario"], r["controller"]) == g and r["status"] == "failed")
                  for g in groups]
        if any(failed):
            ax.bar(range(len(groups)), failed, bottom=bottom, color="tab:gray", label="failed (no verdict)")
        ax.set_xticks(range(len(groups)), [f"{s}\n{c}" for s, c in groups])
        ax.set_ylabel("missions")
        ax.set_title("Verdicts per scenario and controller")
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "verdicts.png", dpi=110)
        plt.close(fig)
        made.append("verdicts.png")
    return made


def report(campaign: Campaign, out: Path, result: dict) -> dict:
    """campaign.csv, campaign.json, report.md and the plots for what ``result`` (engine.run) holds; the summary."""
    table = rows(campaign, out / "runs", result["records"])
    write_csv(out / "campaign.csv", table)
    counts = Counter(r["status"] for r in table)
    flown = [r for r in result["records"].values() if r.get("status") in ("completed", "failed")
             and r["id"] in {m.id for m in campaign.missions}]
    wall_now = result["wall_s"]
    now = [r for r in flown if r.get("started", 0) >= result.get("t_start_epoch", 0)]
    summary = {"campaign": campaign.name, "file": str(campaign.file), "missions": len(campaign.missions),
               "completed": counts.get("completed", 0), "failed": counts.get("failed", 0),
               "interrupted": counts.get("interrupted", 0),
               "not_flown": len(campaign.missions) - len(table) + counts.get("not_flown", 0), "flown_now": len(now),
               "from_before": result["skipped"], "wall_time_s": wall_now,
               "missions_per_hour": len(now) / wall_now * 3600.0 if now and wall_now > 0 else None,
               "hosts": sorted({r.get("host") for r in flown if r.get("host")}),
               "nodes": sorted({r.get("node") for r in flown if r.get("node")}),
               "mission_wall_s_median": _median([r.get("wall_s") for r in now]),
               "mission_cpu_s_median": _median([r.get("cpu_s") for r in now]),
               "returned_s_median": _median([r.get("returned_s") for r in now]),
               "flown_again": {r["id"]: r["flights_lost"] for r in result["records"].values()
                               if r.get("flights_lost")},
               "verdicts": dict(Counter(r.get("verdict") for r in table if r["status"] == "completed")),
               "rows": table}
    plots = _plots(out, table)
    summary["plots"] = plots
    (out / "campaign.json").write_text(json.dumps(summary, indent=2, default=str))
    (out / "report.md").write_text(_markdown(campaign, summary, table, plots))
    return summary


def _median(values):
    v = [x for x in values if isinstance(x, (int, float))]
    return statistics.median(v) if v else None


def _fmt_mm(v):
    return f"{v * 1e3:.1f}" if isinstance(v, (int, float)) else "-"


def _markdown(campaign: Campaign, s: dict, table: list[dict], plots: list[str]) -> str:
    lines = [f"# Campaign {campaign.name}", ""]
    if campaign.description:
        lines += [campaign.description.strip(), ""]
    rate = f"{s['missions_per_hour']:.1f} missions per hour" if s["missions_per_hour"] else "no mission flown now"
    lines += [f"{s['missions']} missions in `{campaign.file}`: {s['completed']} completed, {s['failed']} failed, "
              f"{s['interrupted']} interrupted, {s['not_flown']} not flown. This run flew {s['flown_now']} in "
              f"{s['wall_time_s']:.0f} s ({rate}); {s['from_before']} were kept from before. "
              f"Hosts: {', '.join(s['hosts']) or '-'}; Ray nodes: {', '.join(s['nodes']) or '-'}.", ""]
    groups = defaultdict(list)
    for r in table:
        groups[(r["trajectory"], r["controller"], r["scenario"], r["override"])].append(r)
    lines += ["| trajectory | controller | scenario | override | missions | tracked / degraded / lost / failed | "
              "position RMSE median [mm] | max [mm] |", "|---|---|---|---|---|---|---|---|"]
    for (t, c, sc, o), rs in sorted(groups.items()):
        v = Counter(r.get("verdict") if r["status"] == "completed" else r["status"] for r in rs)
        rm = sorted(r[RMSE] for r in rs if r["status"] == "completed" and isinstance(r.get(RMSE), (int, float)))
        med = statistics.median(rm) if rm else None
        top = rm[-1] if rm else None
        lines.append(f"| {t} | {c} | {sc} | {o} | {len(rs)} | {v.get('tracked', 0)} / {v.get('degraded', 0)} / "
                     f"{v.get('lost', 0)} / {v.get('failed', 0)} | {_fmt_mm(med)} | {_fmt_mm(top)} |")
    failed = [r for r in table if r["status"] != "completed"]
    if failed:
        lines += ["", "## Missions that did not complete", ""]
        lines += [f"- `{r['id']}` ({r['status']}): {r.get('reason') or '-'}" for r in failed]
    if s["flown_again"]:
        lines += ["", "## Missions flown again", "",
                  "A flight lost with its node (the node died or went away) is flown again on another node; only the "
                  "flight that finished counts.", ""]
        final = {r["id"]: r for r in table}
        for mid, lost in sorted(s["flown_again"].items()):
            why = "; ".join(f"flight {x['flight']} on node {x['node']} (host {x['host']}): {x['reason']}" for x in lost)
            end = final.get(mid, {})
            lines.append(f"- `{mid}`: {why}; then {end.get('status', '-')}"
                         + (f" on node {end.get('node')}" if end.get("node") else ""))
    if plots:
        lines += ["", "## Plots", ""] + [f"![{p}]({p})" for p in plots]
    lines += ["", "Every mission's bag, summary and plots are in `runs/<id>/`; every figure above is in "
              "`campaign.csv` and `campaign.json`.", ""]
    return "\n".join(lines)
