"""Planned against flown energy (scripts/energy.sh).

    python -m tiltrotor_ros.tools.energy_flights omav [--trajectory NAME|FILE] [--from K] [--duration S]
        [--controller NAME] [--nodes N] [--out DIR]
    python -m tiltrotor_ros.tools.energy_flights fasthex [--ocp DIR ...] [--out DIR]
    python -m tiltrotor_ros.tools.energy_flights flown [--ocp DIR ...] [--out DIR]

fasthex: the FAST-Hex paper's comparisons flown in the graph (tools/fasthex_flights.py): its regulator on the
paper's boundary problem against the minimum-energy optimum, and the optima flown closed loop. flown: both papers'
comparisons, fasthex's and omav's (into omav/), in one report.

omav: the OMAV's minimum-energy rest-to-rest flight between waypoints K and K + 1 of a waypoint trajectory
(default (a), the figure eight; default K: the pair farthest apart), planned with the FAST-Hex paper's method
(studies/min_energy.py), against the minimum-snap flight between the same poses in the same time (the waypoint
file's own duration of that interval, or --duration). Both are written as sampled trajectory files
(core/trajectory.py) with the same samples of the attitude, so that only the translation differs, and both are
flown by the whole graph (lockstep, seed 0, no visualisation). The report puts the energy each plan predicts beside
what the flight metered (docs/energy.md) and the tracking of both.

Writes into DIR (default bags/energy/<subcommand>_<date-time>/): report.md, summary.json, energy_flown.png, the two
trajectory files and runs/<min_energy|min_snap>/ (each flight's own directory). Exit 0 when both flew and were
tracked, 1 when a flight or the plan failed (the report says which), 2 for bad input.
"""

from __future__ import annotations

import argparse
import datetime
import sys
from pathlib import Path

import numpy as np
import yaml

from tiltrotor_ros.runtime.errors import TiltrotorError
from tiltrotor_ros.runtime.output import write_json

ROOT = Path(__file__).resolve().parents[2]
#: samples per second of the trajectory files
SAMPLE_RATE = 50.0


def _segment_file(out: Path, traj, source: str, k: int, duration: float | None) -> Path:
    """A waypoint file of one segment: waypoints k and k + 1 of the trajectory ``traj`` read from the file named
    ``source`` (absolute attitudes, at rest)."""
    from scipy.spatial.transform import Rotation

    T = float(traj.times[k + 1] - traj.times[k]) if duration is None else duration
    wps = []
    for i, t in ((k, 0.0), (k + 1, T)):
        r = traj.sample(float(traj.times[i]))
        wps.append({"t": t, "position": [float(x) for x in r.p],
                    "rpy_deg": [float(x) for x in Rotation.from_matrix(r.R).as_euler("xyz", degrees=True)]})
    f = out / f"{traj.name}_{k}_{k + 1}_segment.yaml"
    f.write_text(yaml.safe_dump({"name": f"{traj.name}_{k}_{k + 1}", "description": f"waypoints {k} and {k + 1} of "
                                 f"{source}, at rest at both", "waypoints": wps}, sort_keys=False))
    return f


def farthest_pair(traj) -> int:
    """The index k of the waypoint pair (k, k + 1) of the trajectory ``traj`` farthest apart."""
    p = np.array([traj.sample(float(t)).p for t in traj.times])
    return int(np.argmax(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def _write_samples(path: Path, name: str, description: str, rows: list) -> Path:
    path.write_text(yaml.safe_dump({"name": name, "description": description, "samples": rows}, sort_keys=False,
                                   default_flow_style=None))
    return path


def fasthex(args) -> int:
    """``fasthex``: the FAST-Hex paper's comparisons flown in the graph (tools/fasthex_flights.py); writes summary.json,
    report.md and energy_fasthex.png; 0, or 1 when there were problems."""
    from tiltrotor_ros.tools import fasthex_flights as FF

    out = _out(args, "fasthex")
    doc, problems, curves = FF.main_fasthex(out, args.ocp)
    figure = _fasthex_figure(out, doc, curves)
    write_json(out / "summary.json", {"fasthex": doc, "figure": figure, "problems": problems})
    lines = ["# FAST-Hex: the paper's comparisons, flown", "", *FF.report_lines(doc), "", f"Figure: `{figure}`."]
    if problems:
        lines += ["", "Problems: " + "; ".join(problems) + "."]
    (out / "report.md").write_text("\n".join(lines) + "\n")
    print(f"report: {out / 'report.md'}")
    return 1 if problems else 0


def flown(args) -> int:
    """Both papers' comparisons into one report: the FAST-Hex's, then the OMAV's (into omav/)."""
    from tiltrotor_ros.tools import fasthex_flights as FF

    out = _out(args, "flown")
    doc, problems, curves = FF.main_fasthex(out, args.ocp)
    figure = _fasthex_figure(out, doc, curves)
    args.out = out / "omav"
    code = omav(args)
    if code in (130, 143):
        return code
    import json

    om = json.loads((out / "omav" / "summary.json").read_text())
    problems += [f"OMAV: {p}" for p in om.get("problems", [])]
    write_json(out / "summary.json", {"fasthex": doc, "omav": om, "figure": figure, "problems": problems})
    body = (out / "omav" / "report.md").read_text().splitlines()
    lines = ["# Both papers' energy comparisons, flown", "", *FF.report_lines(doc), "", f"Figure: `{figure}`.", "",
             "## OMAV" + body[0].lstrip("#").split(":", 1)[1], *body[1:]]
    if problems:
        lines += ["", "Problems: " + "; ".join(problems) + "."]
    (out / "report.md").write_text("\n".join(lines) + "\n")
    print(f"report: {out / 'report.md'}")
    return 1 if problems or code else 0


def _out(args, name: str) -> Path:
    out = args.out or ROOT / "bags" / "energy" / f"{name}_{datetime.datetime.now():%Y%m%d-%H%M%S}"
    out.mkdir(parents=True, exist_ok=True)
    return out


def _fasthex_figure(out: Path, doc: dict, curves: dict) -> str:
    """energy_fasthex.png: the paths (the optimum planned, flown, and the regulator's), and the power over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tiltrotor_ros.graph.judge import JudgeError, read

    fig = plt.figure(figsize=(13, 8.5))
    for col, key in enumerate(doc["regulator"]):
        ax = fig.add_subplot(2, 2, col + 1, projection="3d")
        axp = fig.add_subplot(2, 2, col + 3)
        for name, r, style in (("regulator on the boundary problem", doc["regulator"][key], "C2"),
                               ("optimum (19) flown", doc["optimum_flown"].get(key), "k")):
            if r is None:
                continue
            try:
                fl = read(out / r["run"] / "bag")
            except JudgeError:                  # a flight without a readable bag: the report says so
                continue
            order = np.argsort(np.frombuffer(fl.truth_t, np.int64))
            p = np.frombuffer(fl.truth_p, float).reshape(-1, 3)[order]
            ax.plot(p[:, 0], p[:, 1], p[:, 2], style, lw=1.2, label=f"{name}: {r['energy_j'] / 1e3:.3f} kJ")
            if name.startswith("optimum"):
                ref = np.array([fl.ref[k][0] for k in sorted(fl.ref)])
                ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], "k--", lw=0.8, label=f"optimum planned: "
                        f"{r['planned_energy_j'] / 1e3:.3f} kJ")
            po = np.argsort(np.frombuffer(fl.power_t, np.int64))
            axp.plot(np.frombuffer(fl.power_t, np.int64)[po] * 1e-9, np.frombuffer(fl.power, float)[po], style,
                     lw=0.8, label=name)
        if key in curves:
            axp.plot(*curves[key], "k--", lw=0.8, label="optimum (19) planned")
        ax.set_title(f"alpha, beta = {key.replace(',', ', ')} deg")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.legend(loc="upper left", fontsize=7)
        axp.set_xlabel("t [s]")
        axp.set_ylabel("electrical power [W]")
        axp.set_yscale("log")
        axp.legend(loc="best", fontsize=7)
    fig.suptitle("FAST-Hex in the graph: the regulator and the minimum-energy optima, metered")
    fig.tight_layout()
    f = out / "energy_fasthex.png"
    fig.savefig(f, dpi=100)
    plt.close(fig)
    return f.name


def omav(args) -> int:
    """``omav``: plan the minimum-energy flight between waypoints K and K + 1, fly it and the minimum-snap flight in the
    graph; writes both trajectory files, summary.json, report.md and energy_flown.png. 0; 1 when a flight was not
    tracked or the plan not optimal; 130 / 143 when a flight was interrupted. TiltrotorError for a bad --from."""
    from tiltrotor_ros.core import params as P
    from tiltrotor_ros.core.trajectory import load_trajectory
    from tiltrotor_ros.core.vehicle import Vehicle
    from tiltrotor_ros.graph.judge import read
    from tiltrotor_ros.graph.mission import MissionSpec, fly_mission
    from tiltrotor_ros.nodes.trajectory import resolve
    from tiltrotor_ros.studies import min_energy as ME

    source = resolve(args.trajectory)
    whole = load_trajectory(source)
    n = len(whole.times) - 1
    k = farthest_pair(whole) if args.from_ is None else args.from_
    if not 0 <= k < n:
        raise TiltrotorError(f"--from {k}: the trajectory {source.name} has waypoints 0..{n}; give 0..{n - 1}")
    out = _out(args, "omav")
    segment = load_trajectory(_segment_file(out, whole, source.name, k, args.duration))
    vehicle = Vehicle.from_params(P.load())
    T = segment.duration
    print(f"energy: planning the minimum-energy flight between waypoints {k} and {k + 1} of {source.name} "
          f"({T:g} s, {args.nodes} LGL nodes)", flush=True)
    plan = ME.plan(vehicle, segment, n=args.nodes)
    print(f"energy: {plan.status} in {plan.solve_s:.1f} s, cost {plan.cost_j:.2f} J", flush=True)
    t = np.linspace(0.0, T, int(round(T * SAMPLE_RATE)) + 1)
    fine = np.linspace(0.0, T, 4001)
    paths = {"min_energy": (plan.derivatives(t), plan.derivatives(fine)),
             "min_snap": (ME.min_snap_path(segment, t), ME.min_snap_path(segment, fine))}
    what = {"min_energy": "the minimum-energy path (studies/min_energy.py)",
            "min_snap": "the minimum-snap path (the waypoint file's)"}
    results, failed = {}, []
    for name, (path, dense) in paths.items():
        planned, power = ME.path_energy(vehicle, segment, fine, dense[2], dense[3])
        f = _write_samples(out / f"{name}.yaml", f"{segment.name}_{name}",
                           f"{what[name]} between waypoints {k} and {k + 1} of {source.name} in {T:g} s",
                           ME.samples(segment, path, t))
        spec = MissionSpec.build(str(f), args.controller, viz=False)
        print(f"energy: flying {name} ({f.name})", flush=True)
        summary = fly_mission(spec, out=out / "runs" / name, progress=False)
        if summary.get("exit_code") in (130, 143):  # Ctrl-C or SIGTERM in the flight: its directory is finished
            print(f"energy: interrupted in the flight of {name}; its directory is {out / 'runs' / name}; no report",
                  file=sys.stderr)
            return summary["exit_code"]
        flight = read(out / "runs" / name / "bag")
        order = np.argsort(np.frombuffer(flight.power_t, np.int64))
        results[name] = {"planned_energy_j": planned, "planned_power": power,
                         "flown_t": np.frombuffer(flight.power_t, np.int64)[order] * 1e-9,
                         "flown_power": np.frombuffer(flight.power, float)[order], "summary": summary}
        if summary.get("verdict") != "tracked":
            failed.append(f"{name}: {summary.get('verdict')} ({'; '.join(summary.get('verdict_reasons') or [])})")
    if plan.status != "optimal":
        failed.append(f"the plan: IPOPT {plan.status}")
    figure = _figure(out, fine, results, f"waypoints {k} -> {k + 1} of {source.name}, {T:g} s")
    doc = _summary(source, k, T, plan, results, args.controller)
    write_json(out / "summary.json", {**doc, "figure": figure, "problems": failed})
    (out / "report.md").write_text(_report(doc, figure, failed))
    print(f"report: {out / 'report.md'}")
    e, s = doc["flights"]["min_energy"], doc["flights"]["min_snap"]
    print(f"energy: planned {e['planned_energy_j']:.1f} J vs {s['planned_energy_j']:.1f} J (minimum snap), flown "
          f"{e['flown_energy_j']:.1f} J vs {s['flown_energy_j']:.1f} J")
    return 1 if failed else 0


def _summary(source, k, T, plan, results, controller) -> dict:
    flights = {}
    for name, r in results.items():
        s = r["summary"]
        flights[name] = {"planned_energy_j": r["planned_energy_j"], "flown_energy_j": s.get("energy_j"),
                         "flown_mean_power_w": s.get("mean_power_w"), "flown_peak_power_w": s.get("peak_power_w"),
                         "position_rmse_m": s.get("position_rmse_m"), "position_max_error_m":
                         s.get("position_max_error_m"), "attitude_rmse_rad": s.get("attitude_rmse_rad"),
                         "verdict": s.get("verdict"), "run": f"runs/{name}"}
    e, m = flights["min_energy"], flights["min_snap"]
    saving = {"planned": 1.0 - e["planned_energy_j"] / m["planned_energy_j"],
              "flown": (1.0 - e["flown_energy_j"] / m["flown_energy_j"])
              if e["flown_energy_j"] and m["flown_energy_j"] else None}
    return {"trajectory": source.name, "from_waypoint": k, "duration_s": T, "controller": controller,
            "plan": {"status": plan.status, "nodes": int(plan.tau.size), "cost_j": plan.cost_j,
                     "solve_s": plan.solve_s},
            "flights": flights, "saving": saving}


def _figure(out: Path, fine, results, title: str) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True)
    for name, color in (("min_energy", "C0"), ("min_snap", "C1")):
        r = results[name]
        ax[0].plot(fine, r["planned_power"], color=color, label=f"{name.replace('_', ' ')}: "
                   f"{r['planned_energy_j']:.1f} J")
        ax[1].plot(r["flown_t"], r["flown_power"], color=color, lw=0.9,
                   label=f"{name.replace('_', ' ')}: {r['summary'].get('energy_j') or float('nan'):.1f} J")
    ax[0].set_ylabel("planned power [W]")
    ax[1].set_ylabel("flown power [W] (a tick's mean)")
    ax[1].set_xlabel("t [s]")
    ax[0].set_title(f"OMAV, {title}: minimum energy against minimum snap")
    for a in ax:
        a.legend(loc="best")
    fig.tight_layout()
    f = out / "energy_flown.png"
    fig.savefig(f, dpi=100)
    plt.close(fig)
    return f.name


def _report(doc, figure, failed) -> str:
    fl = doc["flights"]
    rows = []
    for name in ("min_energy", "min_snap"):
        f = fl[name]
        p = f["position_rmse_m"] or {}
        rmse = "/".join(f"{p[a] * 1e3:.2f}" for a in "xyz") if p else "-"
        rows.append(f"| {name.replace('_', ' ')} | {f['planned_energy_j']:.2f} | "
                    f"{f['flown_energy_j']:.2f} | {f['flown_mean_power_w']:.1f} | {f['flown_peak_power_w']:.1f} | "
                    f"{rmse} | {(f['position_max_error_m'] or 0) * 1e3:.2f} | {f['verdict']} |")
    sv = doc["saving"]
    flown = f"{100 * sv['flown']:.3f} %" if sv["flown"] is not None else "-"
    L = [f"# OMAV: minimum energy against minimum snap, {doc['trajectory']} waypoints {doc['from_waypoint']} -> "
         f"{doc['from_waypoint'] + 1}, {doc['duration_s']:g} s", "",
         f"Planned with studies/min_energy.py ({doc['plan']['nodes']} LGL nodes, IPOPT {doc['plan']['status']} in "
         f"{doc['plan']['solve_s']:.1f} s); both flown by the graph with {doc['controller'].upper()}, lockstep, "
         "seed 0; energy as metered by the plant (docs/energy.md).", "",
         "| path | planned [J] | flown [J] | flown mean power [W] | flown peak power [W] | pos RMSE x/y/z [mm] | "
         "pos max [mm] | verdict |", "|---|---|---|---|---|---|---|---|", *rows, "",
         f"The minimum-energy path saves {100 * sv['planned']:.3f} % of the planned energy and {flown} of the "
         "flown energy." + (f" Figure: `{figure}`." if figure else "")]
    if failed:
        L += ["", "Problems: " + "; ".join(failed) + "."]
    return "\n".join(L) + "\n"


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not np.isfinite(v) or v <= 0.0:
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    """The ``energy`` argument parser: the subcommands omav, fasthex and flown with their options."""
    ap = argparse.ArgumentParser(prog="energy", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True, metavar="{omav,fasthex,flown}")
    for name, what in (("fasthex", "the FAST-Hex's regulator and minimum-energy optima, flown"),
                       ("flown", "both: the FAST-Hex's comparisons and the OMAV's, one report")):
        q = sub.add_parser(name, help=what)
        q.add_argument("--ocp", action="append", default=[], type=Path, help="an output directory of "
                       "scripts/fasthex.sh energy --kinematics euler holding the optima (repeatable; default: solve "
                       "them, ~15 min)")
        q.add_argument("--out", type=Path, help=f"output directory (default bags/energy/{name}_<date-time>/)")
    p = sub.add_parser("omav", help="the OMAV's minimum-energy flight against minimum snap, planned and flown")
    p.add_argument("--trajectory", default="a_figure_eight", help="a waypoint trajectory: a name or a file")
    p.add_argument("--from", dest="from_", type=int, help="waypoint K: fly K -> K + 1 (default: the pair farthest "
                   "apart)")
    p.add_argument("--duration", type=_positive, help="seconds of the flight (default: the waypoint file's)")
    p.add_argument("--controller", default="lqri", help="a registered controller (default lqri)")
    p.add_argument("--nodes", type=int, default=30, help="LGL nodes of the plan (default 30)")
    p.add_argument("--out", type=Path, help="output directory (default bags/energy/omav_<date-time>/)")
    return ap


def main(argv=None) -> int:
    """The ``scripts/energy.sh`` command (usage and exit codes: module docstring)."""
    from tiltrotor_ros import controllers

    args = build_parser().parse_args(argv)
    if args.cmd == "flown":                     # the OMAV part with its defaults
        args.trajectory, args.from_, args.duration, args.controller, args.nodes = "a_figure_eight", None, None, \
            "lqri", 30
    if args.cmd == "fasthex":
        args.nodes, args.controller = 30, "lqri"
    if args.nodes < 5 or args.nodes > 200:
        print(f"energy: --nodes {args.nodes}: give 5..200", file=sys.stderr)
        return 2
    if args.controller not in controllers.names():
        print(f"energy: --controller {args.controller!r}: one of {', '.join(controllers.names())}", file=sys.stderr)
        return 2
    if args.out is not None and args.out.exists() and any(args.out.iterdir()):
        print(f"energy: --out {args.out} is not empty: give a new directory", file=sys.stderr)
        return 2
    try:
        return {"omav": omav, "fasthex": fasthex, "flown": flown}[args.cmd](args)
    except TiltrotorError as exc:
        print(f"energy: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:                 # a flight's own directory is finished by the graph's Ctrl-C handling
        print("energy: interrupted; the report was not written (the flights flown so far are under runs/)",
              file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
