"""The paper's seven trajectories with both controllers in the loop without ROS (plant, estimator,
controller, allocator in one process; the same stack as the node graph), against the tracking bounds.

    python -m tiltrotor_ros.tools.fidelity [--trajectories a_figure_eight,...] [--controllers lqri,pid]
                                           [--set KEY=VALUE ...] [--out DIR]

--set overrides a parameter for every run (values in YAML syntax, e.g. --set allocation.transit_angle=0.0
--set estimator.savgol_window=11): that is how the ablations of docs/fidelity.md are flown. --out writes
fidelity.json (every run's figures) and fidelity.png (largest error and attitude RMSE per run against the
bounds). Exit 0 when every run is within the bounds, 1 when one is not, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from tiltrotor_ros import controllers as registered
from tiltrotor_ros.core import params as P
from tiltrotor_ros.core.trajectory import flight_volume, library, load_trajectory
from tiltrotor_ros.core.verdict import TRACKED, Criteria, failsafe_episodes, judge, outside_volume
from tiltrotor_ros.runtime.errors import TiltrotorError
from tiltrotor_ros.sim.loop import simulate
from tiltrotor_ros.sim.metrics import tracking_errors
from tiltrotor_ros.sim.plant import PlantFault
from tiltrotor_ros.runtime.output import write_json


#: the default bounds (params/verdict.yaml as shipped)
BOUNDS = Criteria.from_params(P.load()).bounds()


def fly_one(params, name: str, controller: str) -> dict:
    """Fly the library trajectory ``name`` (its duration + 1 s) with ``controller`` and the estimator in the loop: its
    row of figures (position RMSE per axis and largest error, m; attitude RMSE and largest error, deg; estimator
    resets, rejected poses, wall time, s) and its verdict; a run whose plant diverged is lost."""
    traj = load_trajectory(library()[name])
    p = params.with_overrides({**traj.start(), "controller.type": controller})
    row = {"trajectory": name, "controller": controller}
    t0 = time.monotonic()
    events = []
    try:
        ticks, est = simulate(p, traj.duration + 1.0, traj.sample, estimator=True, failsafe_events=events)
    except PlantFault as exc:
        return row | {"diverged": str(exc), "verdict": "lost", "within": False, "wall_s": time.monotonic() - t0}
    pos, att = tracking_errors(ticks)
    axis = np.sqrt((pos ** 2).mean(0))
    row |= {"position_rmse_axis_m": axis.tolist(), "position_max_m": float(np.linalg.norm(pos, axis=1).max()),
            "attitude_rmse_deg": float(np.rad2deg(np.sqrt((att ** 2).sum(1).mean()))),
            "attitude_max_deg": float(np.rad2deg(np.linalg.norm(att, axis=1).max())),
            "estimator_resets": est.counters.resets, "mocap_rejected": est.counters.mocap_rejected_outliers,
            "wall_s": time.monotonic() - t0}
    left = outside_volume([t.obs.t for t in ticks], [t.obs.position for t in ticks], flight_volume(params))
    row["verdict"], row["verdict_reasons"] = judge(
        Criteria.from_params(params), position_rmse_axis=axis, position_max_error=row["position_max_m"],
        attitude_rmse_deg=row["attitude_rmse_deg"], left_volume=left, failsafe_episodes=failsafe_episodes(events))
    row["within"] = row["verdict"] == TRACKED
    return row


def _line(r: dict) -> str:
    head = f"{r['trajectory']:24s} {r['controller']:4s}"
    if "diverged" in r:
        return f"{head} DIVERGED: {r['diverged']}"
    ax = "/".join(f"{x * 1e3:.1f}" for x in r["position_rmse_axis_m"])
    return (f"{head} pos RMSE x/y/z {ax} mm, max {r['position_max_m'] * 1e3:.0f} mm, attitude RMSE "
            f"{r['attitude_rmse_deg']:.2f} deg (max {r['attitude_max_deg']:.1f})  "
            + ("within" if r["within"] else f"OUTSIDE the bounds ({r['verdict']}: {'; '.join(r['verdict_reasons'])})"))


def _plot(path: Path, rows, b) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [f"{r['trajectory'][0]} {r['controller']}" for r in rows]
    big = [r.get("position_max_m", np.nan) * 1e3 for r in rows]
    att = [r.get("attitude_rmse_deg", np.nan) for r in rows]
    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    x = np.arange(len(rows))
    ax[0].bar(x, np.nan_to_num(big, nan=0.0), color=["#4c72b0" if r["within"] else "#c44e52" for r in rows])
    ax[0].axhline(b["max_m"] * 1e3, color="k", ls="--", lw=1)
    ax[0].set_ylabel("largest position error [mm]")
    ax[0].set_yscale("symlog", linthresh=10)
    ax[1].bar(x, np.nan_to_num(att, nan=0.0), color=["#4c72b0" if r["within"] else "#c44e52" for r in rows])
    ax[1].axhline(b["attitude_rmse_deg"], color="k", ls="--", lw=1)
    ax[1].set_ylabel("attitude RMSE [deg]")
    ax[1].set_xticks(x, labels, rotation=45, ha="right")
    ax[0].set_title("paper trajectories, loop without ROS (red: outside the bounds, missing bar: diverged)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _overrides(items) -> dict:
    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--set {item!r}: write KEY=VALUE, e.g. --set allocation.transit_angle=0.0")
        out[key.strip()] = yaml.safe_load(value)
    return out


def main(argv=None) -> int:
    """The ``fidelity`` tool (usage and exit codes: module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trajectories", default="all", help="comma-separated names of params/trajectories/ (all)")
    ap.add_argument("--controllers", default="lqri,pid", help="comma-separated registered controllers "
                    "(tiltrotor_ros/controllers/; default: the paper's two)")
    ap.add_argument("--set", action="append", metavar="KEY=VALUE", help="parameter override for every run")
    ap.add_argument("--out", type=Path, help="directory for fidelity.json and fidelity.png")
    args = ap.parse_args(argv)
    names = list(library()) if args.trajectories == "all" else [x.strip() for x in args.trajectories.split(",")]
    unknown = [n for n in names if n not in library()]
    controllers = [x.strip() for x in args.controllers.split(",")]
    bad_ctl = [c for c in controllers if c not in registered.names()]
    try:
        if unknown:
            raise ValueError(f"--trajectories: unknown {', '.join(unknown)}; known: {', '.join(library())}")
        if bad_ctl:
            raise ValueError(f"--controllers: unknown {', '.join(bad_ctl)}; a comma-separated list of "
                             f"{', '.join(registered.names())}")
        params = P.load().with_overrides(_overrides(args.set))
    except (ValueError, TiltrotorError) as exc:
        print(f"fidelity: {exc}", file=sys.stderr)
        return 2
    rows = []
    for name in names:
        for c in controllers:
            rows.append(fly_one(params, name, c))
            print(f"[{len(rows)}/{len(names) * len(controllers)}] " + _line(rows[-1]), flush=True)
    n_ok = sum(r["within"] for r in rows)
    b = Criteria.from_params(params).bounds()
    print(f"{n_ok} of {len(rows)} runs within the bounds (per-axis position RMSE < {b['axis_rmse_m'] * 1e3:.0f} "
          f"mm, largest error < {b['max_m'] * 1e3:.0f} mm, attitude RMSE < {b['attitude_rmse_deg']:g} deg)")
    if args.out:
        write_json(args.out / "fidelity.json", {"bounds": b, "overrides": _overrides(args.set), "runs": rows})
        _plot(args.out / "fidelity.png", rows, b)
        print(f"wrote {args.out / 'fidelity.png'}")
    return 0 if n_ok == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
