"""Off-nominal flight in simulation (scripts/experiments.sh --faults): every single rotor
failure in hover and during trajectory (a), a stuck servo, a 2 s mocap dropout and 5 m/s wind with
turbulence, each with LQRI and PID, with the wrench envelopes the faults leave (studies/morphology/faults.py).

The rotor failures are scenarios written into the report directory (rotor j stops at 3 s, as the
library's params/scenarios/rotor_failure.yaml does for rotor 1); the others are the library's servo_stuck, mocap_dropout
and wind_moderate. Hover is params/trajectories/hover.yaml (10 s at 1.3 m). Targets: every
single rotor failure survived (never lost, peak position error < 10 cm, back within 2 cm in < 3 s), and
position RMSE < 5 cm in the wind. The event figures are those of each run's summary.json
(graph/mission.py scenario_summary); what the allocator excluded, and when, from /nuc/allocation_status.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tiltrotor_ros.controllers import PAPER as CONTROLLERS     # the paper's two, compared
ONSET_S = 3.0                      # the rotor failures, as in params/scenarios/rotor_failure.yaml
PEAK_MAX_M, RECOVERY_MAX_S, WIND_RMSE_MAX_M = 0.10, 3.0, 0.05
PHASES = (("hover", "hover"), ("a", "a_figure_eight"))
OTHERS = ("servo_stuck", "mocap_dropout", "wind_moderate")


@dataclass(frozen=True)
class FaultRun:
    """One run of the fault study: its ``id``, trajectory, controller, and either the rotor that fails (1-based) or a
    scenario of params/scenarios/."""

    id: str
    trajectory: str
    controller: str
    rotor: int | None = None       # a rotor failure (1-based), its scenario written by mission()
    scenario: str | None = None    # otherwise a scenario of params/scenarios/

    @property
    def what(self) -> str:
        """The fault in words: "rotor j fails at 3 s", or the scenario's name."""
        return f"rotor {self.rotor} fails at {ONSET_S:g} s" if self.rotor else self.scenario

    def describe(self) -> str:
        """The run in words: trajectory, controller and fault."""
        return f"{self.trajectory} with {self.controller}, {self.what}"

    def mission(self, out: Path) -> dict:
        """MissionSpec.build's arguments (graph/sweep.py); writes a rotor failure's scenario file."""
        scenario = self.scenario
        if self.rotor:
            import yaml

            f = out / "scenarios" / f"rotor_failure_{self.rotor:02d}.yaml"
            f.parent.mkdir(parents=True, exist_ok=True)
            f.write_text(yaml.safe_dump({"name": f.stem, "description": f"rotor {self.rotor} stops at {ONSET_S:g} s",
                                         "events": [{"t": ONSET_S, "kind": "rotor_failure", "rotor": self.rotor}]},
                                        sort_keys=False))
            scenario = str(f)
        return {"trajectory": self.trajectory, "controller": self.controller, "scenario": scenario}


RUNS = tuple(FaultRun(f"{tag}_rotor{j:02d}_{c}", traj, c, rotor=j)
             for tag, traj in PHASES for j in range(1, 13) for c in CONTROLLERS) \
    + tuple(FaultRun(f"a_{s}_{c}", "a_figure_eight", c, scenario=s) for s in OTHERS for c in CONTROLLERS)


# ---------------------------------------------------------------------------------------------- reading
def read_fault_run(d: Path) -> dict | None:
    """From a run's bag: the position error norm over time, what the allocator excluded and since when,
    and the measured tilts at the end (a stuck servo's angle). None without a readable bag."""
    from tiltrotor_ros.graph.mission import read_flight

    flight = read_flight(d, extra=("/pixhawk/actuator_state",))
    if flight is None:
        return None
    msgs, s = flight
    out = {"t": s["t"], "error_m": np.linalg.norm(s["e_p"], axis=1)}
    alloc = msgs["/nuc/allocation_status"]
    last = alloc[-1] if alloc else None
    out["rotors_excluded"] = [j + 1 for j in range(12) if last is not None and last.rotor_excluded[j]]
    out["rotors_excluded_since_s"] = [float(last.rotor_excluded_since[j - 1]) for j in out["rotors_excluded"]]
    out["tilts_excluded"] = [i + 1 for i in range(6) if last is not None and last.tilt_excluded[i]]
    out["tilts_excluded_since_s"] = [float(last.tilt_excluded_since[i - 1]) for i in out["tilts_excluded"]]
    state = msgs["/pixhawk/actuator_state"]
    out["tilt_at_end_rad"] = [float(x) for x in state[-1].tilt_angle] if state else None
    return out


# ---------------------------------------------------------------------------------------------- findings
def _event(s: dict) -> dict:
    ev = s.get("scenario_events") or []
    return ev[0] if ev else {}


def _rmse(s):
    r = s.get("position_rmse_m")
    return float(np.linalg.norm([r[c] for c in "xyz"])) if r else None


def rows(summaries: dict, series: dict) -> list[dict]:
    """One row per run that exists: its event's figures, the allocator's exclusions and the target check."""
    out = []
    for r in RUNS:
        s = summaries.get(r.id)
        if s is None:
            continue
        e, x = _event(s), series.get(r.id) or {}
        row = {"run": r.id, "trajectory": r.trajectory, "controller": r.controller, "fault": r.what,
               "rotor": r.rotor, "completed": bool(s.get("completed")), "verdict": s.get("verdict"),
               "error": s.get("error") or (s.get("stopped") or {}).get("reason"),
               "event_verdict": e.get("verdict"), "onset_s": e.get("onset_s"),
               "peak_position_error_m": e.get("peak_position_error_m"),
               "peak_attitude_error_deg": e.get("peak_attitude_error_deg"),
               "recovery_time_s": e.get("recovery_time_s"), "position_rmse_m": _rmse(s),
               "rotors_excluded": x.get("rotors_excluded"), "tilts_excluded": x.get("tilts_excluded")}
        since = (x.get("rotors_excluded_since_s") or []) + (x.get("tilts_excluded_since_s") or [])
        row["detected_after_s"] = float(min(since) - e["onset_s"]) if since and e.get("onset_s") is not None else None
        if r.rotor:
            peak, rec = row["peak_position_error_m"], row["recovery_time_s"]
            row["target_met"] = bool(row["completed"] and row["event_verdict"] != "lost" and peak is not None
                                     and peak < PEAK_MAX_M and rec is not None and rec < RECOVERY_MAX_S)
            row["right_actuator_excluded"] = row["rotors_excluded"] == [r.rotor]
        elif r.scenario == "wind_moderate":
            row["target_met"] = bool(row["completed"] and row["position_rmse_m"] is not None
                                     and row["position_rmse_m"] < WIND_RMSE_MAX_M)
        elif r.scenario == "servo_stuck":
            row["right_actuator_excluded"] = row["tilts_excluded"] == [2]      # params/scenarios/servo_stuck.yaml
        out.append(row)
    return out


def envelopes(series: dict, dirs=None) -> dict:
    """The envelopes each fault leaves (studies/morphology/faults.py fault_figures, beside the nominal
    vehicle's): every single rotor failure, and the servo of arm 2 stuck at the angle it was measured at in
    the stuck-servo runs (0 rad if none ran); over ``dirs`` (default: fault_figures' grid)."""
    from tiltrotor_ros.core import params as P
    from tiltrotor_ros.core.vehicle import Vehicle
    from tiltrotor_ros.studies.morphology.faults import FaultyVehicle, fault_figures

    v = Vehicle.from_params(P.load())
    nominal = fault_figures(FaultyVehicle(v), dirs=dirs)
    out = {"nominal": nominal}
    for j in range(1, 13):
        out[f"rotor{j:02d}"] = fault_figures(FaultyVehicle.rotor_failure(v, j), nominal, dirs)
    for c in CONTROLLERS:
        x = series.get(f"a_servo_stuck_{c}")
        angle = x["tilt_at_end_rad"][1] if x and x.get("tilt_at_end_rad") else 0.0
        out[f"servo2_{c}"] = fault_figures(FaultyVehicle.servo_stuck(v, 2, angle), nominal, dirs) | {"angle_rad": angle}
    return out


def targets(table: list[dict]) -> dict:
    """The targets over the rows of :func:`rows`: rotor failures flown, met and missed, how many excluded the failed
    rotor, the worst peak error (m) and recovery time (s; inf where there is none), and per controller whether the
    wind target was met and the position RMSE (m)."""
    rotor = [r for r in table if r["rotor"]]
    wind = [r for r in table if r["fault"] == "wind_moderate"]
    return {"rotor_failures_flown": len(rotor), "rotor_failures_met": sum(r["target_met"] for r in rotor),
            "rotor_failures_missed": [r["run"] for r in rotor if not r["target_met"]],
            "rotor_failures_right_rotor_excluded": sum(bool(r["right_actuator_excluded"]) for r in rotor),
            "worst_peak_m": max((math.inf if r["peak_position_error_m"] is None else r["peak_position_error_m"]
                                 for r in rotor), default=None),
            "worst_recovery_s": max((math.inf if r["recovery_time_s"] is None else r["recovery_time_s"]
                                     for r in rotor), default=None),
            "wind_met": {r["controller"]: r["target_met"] for r in wind},
            "wind_rmse_m": {r["controller"]: r["position_rmse_m"] for r in wind}}


# ---------------------------------------------------------------------------------------------- figures
def fig_rotor_failures(out: Path, table: list[dict]) -> str | None:
    """Peak position error (mm) and recovery time (s) per failed rotor, in hover and on (a), both controllers: writes
    fig_rotor_failures.png into ``out`` and returns its name; None without rotor-failure rows."""
    rotor = [r for r in table if r["rotor"]]
    if not rotor:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    for col, (tag, traj) in enumerate(PHASES):
        for c, mk in zip(CONTROLLERS, ("o", "s")):
            rs = [r for r in rotor if r["trajectory"] == traj and r["controller"] == c]
            j = [r["rotor"] for r in rs]
            ax[0, col].plot(j, [1e3 * (r["peak_position_error_m"] or np.nan) for r in rs], mk, label=c.upper())
            ax[1, col].plot(j, [np.nan if r["recovery_time_s"] is None else r["recovery_time_s"] for r in rs], mk,
                            label=c.upper())
        ax[0, col].axhline(1e3 * PEAK_MAX_M, color="r", ls="--", lw=0.8, label="target")
        ax[1, col].axhline(RECOVERY_MAX_S, color="r", ls="--", lw=0.8, label="target")
        ax[0, col].set_yscale("log")
        ax[0, col].set_title(f"{'hover' if tag == 'hover' else 'trajectory (a)'}: rotor j fails at {ONSET_S:g} s")
        ax[1, col].set_xlabel("failed rotor (1-6 upper, 7-12 lower)")
        ax[1, col].set_xticks(range(1, 13))
    ax[0, 0].set_ylabel("peak position error after it [mm]")
    ax[1, 0].set_ylabel("time back within 2 cm [s] (0: never left)")
    ax[0, 1].legend(loc="lower right")
    fig.tight_layout()
    name = "fig_rotor_failures.png"
    fig.savefig(out / name, dpi=100)
    plt.close(fig)
    return name


def fig_time_series(out: Path, series: dict, summaries: dict) -> str | None:
    """Position error norm (mm) over time on (a) with rotor 1 failing, the stuck servo, the mocap dropout and the wind,
    both controllers: writes fig_fault_time_series.png into ``out`` and returns its name; None when none of those
    runs has a series."""
    ids = [i for i in ("a_rotor01_lqri", "a_rotor01_pid", "a_servo_stuck_lqri", "a_servo_stuck_pid",
                       "a_mocap_dropout_lqri", "a_mocap_dropout_pid", "a_wind_moderate_lqri", "a_wind_moderate_pid")
           if i in series]
    if not ids:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    for k, (what, a) in enumerate(zip(("rotor01", "servo_stuck", "mocap_dropout", "wind_moderate"), ax.flat)):
        for c in CONTROLLERS:
            x = series.get(f"a_{what}_{c}")
            if x is not None:
                a.plot(x["t"], 1e3 * x["error_m"], lw=0.9, label=c.upper())
        for e in (summaries.get(f"a_{what}_lqri") or {}).get("scenario_events") or []:
            a.axvline(e["onset_s"], color="k", ls=":", lw=0.8)
        a.axhline(20.0, color="r", ls="--", lw=0.8)
        a.set_title(f"(a), {what.replace('rotor01', 'rotor 1 fails').replace('_', ' ')}")
        a.set_ylabel("|position error| [mm]")
        if k >= 2:
            a.set_xlabel("t [s]")
        if a.get_legend_handles_labels()[0]:
            a.legend(loc="upper right")
    fig.tight_layout()
    name = "fig_fault_time_series.png"
    fig.savefig(out / name, dpi=100)
    plt.close(fig)
    return name


def fig_envelopes(out: Path, stuck_angle: float = 0.0, points: int = 121) -> str:
    """Cross-sections of the zero-torque force envelope in the x_B-z_B and y_B-z_B planes: nominal, rotor 1
    stopped, servo 2 stuck, for the allocator (pseudo-inverse) and for any command within the limits."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tiltrotor_ros.core import params as P
    from tiltrotor_ros.core.vehicle import Vehicle
    from tiltrotor_ros.studies.morphology.faults import FaultyVehicle

    v = Vehicle.from_params(P.load())
    cases = (("nominal", FaultyVehicle(v)), ("rotor 1 stopped", FaultyVehicle.rotor_failure(v, 1)),
             (f"servo 2 stuck at {stuck_angle:.2f} rad", FaultyVehicle.servo_stuck(v, 2, stuck_angle)))
    th = np.linspace(0, 2 * np.pi, points)
    fig, ax = plt.subplots(1, 2, figsize=(11, 5.2), subplot_kw={"projection": "polar"})
    for a, (plane, axis) in zip(ax, (("x_B-z_B", 0), ("y_B-z_B", 1))):
        d = np.zeros((len(th), 3))
        d[:, axis], d[:, 2] = np.cos(th), np.sin(th)
        for (name, f), color in zip(cases, ("k", "C0", "C3")):
            a.plot(th, f.force_envelope(d), color=color, lw=1.2, label=f"{name}: allocator")
            a.plot(th, f.reachable_force(d), color=color, lw=0.8, ls="--", label=f"{name}: reachable")
        a.plot(th, np.full_like(th, v.weight), color="0.5", lw=0.8, ls=":", label="weight m g")
        a.set_title(f"force envelope [N] in the {plane} plane", fontsize=10)
    ax[1].legend(loc="lower left", bbox_to_anchor=(0.75, -0.12), fontsize=7)
    fig.tight_layout()
    name = "fig_fault_envelopes.png"
    fig.savefig(out / name, dpi=100)
    plt.close(fig)
    return name


# ---------------------------------------------------------------------------------------------- report
def _mm(x):
    return "-" if x is None else f"{x * 1e3:.1f}"


def _s(x):
    return "not back" if x is None else f"{x:.2f}"


def report(out: Path, summaries: dict, series: dict, dirs=None, plane_points: int = 121) -> dict:
    """Write out/report.md and the figures; the findings (also for summary.json). ``dirs`` and
    ``plane_points``: the envelopes' direction grid and the points of their cross-sections."""
    import datetime

    table = rows(summaries, series)
    env = envelopes(series, dirs)
    tg = targets(table)
    figures = {"rotor_failures": fig_rotor_failures(out, table), "time_series": fig_time_series(out, series, summaries),
               "envelopes": fig_envelopes(out, env["servo2_lqri"]["angle_rad"], plane_points)}
    L = ["# Off-nominal flight: faults, wind, mocap dropout", "",
         f"Generated by `scripts/experiments.sh --faults` on {datetime.datetime.now():%Y-%m-%d %H:%M}: every run is "
         "the whole graph (every node its own process, lockstep, recorded), seed 0; its directory is runs/<id>/. "
         "Event figures from each run's summary.json: peak position and attitude error from the event to the end, "
         "time until the position error stays within 2 cm (verdict.event_recovery_band).", ""]
    L += ["## Targets", "",
          f"- Single rotor failures: {tg['rotor_failures_met']} of {tg['rotor_failures_flown']} runs met every target "
          f"(completed, not lost, peak < {PEAK_MAX_M * 100:g} cm, back within 2 cm in < {RECOVERY_MAX_S:g} s); "
          f"worst peak {_mm(tg['worst_peak_m'])} mm, worst recovery {tg['worst_recovery_s']:.2f} s"
          if tg["rotor_failures_flown"] else "- Single rotor failures: none flown.",
          f"- The allocator excluded exactly the failed rotor in {tg['rotor_failures_right_rotor_excluded']} of "
          f"{tg['rotor_failures_flown']} rotor-failure runs (AllocationStatus.rotor_excluded at the end)."]
    if tg["rotor_failures_missed"]:
        L.append(f"- Missed: {', '.join(tg['rotor_failures_missed'])}.")
    for c, ok in tg["wind_met"].items():
        L.append(f"- Wind (5 m/s mean, Dryden turbulence, 2 m/s gust), {c.upper()}: position RMSE "
                 f"{_mm(tg['wind_rmse_m'][c])} mm, target < {WIND_RMSE_MAX_M * 100:g} cm: {'met' if ok else 'MISSED'}.")
    L += ["", "## Every run", "",
          "| run | fault | controller | completed | event verdict | peak [mm] | peak [deg] | back in 2 cm [s] | "
          "RMSE whole run [mm] | excluded (detected after) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in table:
        exc = ", ".join([f"rotor {j}" for j in r["rotors_excluded"] or []]
                        + [f"servo {i}" for i in r["tilts_excluded"] or []]) or "none"
        if r["detected_after_s"] is not None:
            exc += f" ({r['detected_after_s'] * 1e3:.0f} ms)"
        L.append(f"| {r['run']} | {r['fault']} | {r['controller'].upper()} | {'yes' if r['completed'] else 'NO'} | "
                 f"{r['event_verdict'] or '-'} | {_mm(r['peak_position_error_m'])} | "
                 + ("-" if r["peak_attitude_error_deg"] is None else f"{r['peak_attitude_error_deg']:.1f}")
                 + f" | {_s(r['recovery_time_s'])} | {_mm(r['position_rmse_m'])} | {exc} |")
    if figures["rotor_failures"]:
        L += ["", f"![rotor failures]({figures['rotor_failures']})"]
    if figures["time_series"]:
        L += ["", f"![time series]({figures['time_series']})"]
    n, r1 = env["nominal"], env["rotor01"]
    worst = min((k for k in env if k.startswith("rotor")), key=lambda k: env[k]["reachable"]["hover_margin_level"])
    L += ["", "## What the faults leave: wrench envelopes", "",
          "From studies/morphology/faults.py: the allocator's pseudo-inverse envelope (the morphology tool's "
          "convention over the healthy actuators, as the allocator allocates) and the set any command within the "
          "rotor limits reaches (a linear programme). Hover margin: the largest vertical force without torque over "
          "m g; torque: the smallest radius of the torque envelope at the level hover force.", "",
          "| fault | hover margin, allocator | reachable | attitudes that can hover, allocator | reachable | "
          "torque left at hover [N m], allocator | reachable |", "|---|---|---|---|---|---|---|"]
    for k, f in env.items():
        a, b = f["allocator"], f["reachable"]
        if k == "nominal":
            label = "none"
        elif k.startswith("rotor"):
            label = f"rotor {int(k[5:])} stopped"
        else:
            c = k.split("_")[1]
            label = f"servo 2 stuck at {f['angle_rad']:.2f} rad " + (
                f"(as in the {c.upper()} run)" if f"a_servo_stuck_{c}" in series else "(no run: 0 rad)")
        L.append(f"| {label} | {a['hover_margin_level']:.2f} | {b['hover_margin_level']:.2f} | "
                 f"{a['hover_attitudes_fraction'] * 100:.0f} % | {b['hover_attitudes_fraction'] * 100:.0f} % | "
                 f"{a['torque_min_Nm']:.1f} | {b['torque_min_Nm']:.1f} |")
    keys = [k for k in env if k.startswith("rotor")]
    open_all = all(env[k]["reachable"]["force_min_N"] > 0 and env[k]["reachable"]["torque_min_Nm"] > 0 for k in keys)
    hover_frac = min(env[k]["reachable"]["hover_attitudes_fraction"] for k in keys)
    L += ["", f"![envelopes]({figures['envelopes']})", "",
          "- A single rotor failure leaves a hover margin of at least "
          f"{env[worst]['reachable']['hover_margin_level']:.2f} (reachable; rotor 1: "
          f"{r1['reachable']['hover_margin_level']:.2f}, "
          f"{r1['allocator']['hover_margin_level']:.2f} for the allocator) against "
          f"{n['reachable']['hover_margin_level']:.2f} nominal, and at least "
          f"{min(env[k]['reachable']['torque_min_Nm'] for k in keys):.1f} N m of torque in every direction while "
          "hovering level. "
          + ("No direction of force or torque becomes unreachable, so the physics allows every single rotor "
             f"failure to be survived; hovering stays possible in {hover_frac * 100:.0f} % of the grid's attitudes."
             if open_all else "Some direction of force or torque becomes unreachable (a zero radius above)."),
          f"- The servo of arm 2 stuck (at {env['servo2_lqri']['angle_rad']:.2f} rad, as measured in the LQRI run): "
          f"attitudes that can hover {env['servo2_lqri']['reachable']['hover_attitudes_fraction'] * 100:.0f} % "
          f"(reachable), {env['servo2_lqri']['allocator']['hover_attitudes_fraction'] * 100:.0f} % (allocator); the "
          f"weakest force direction {env['servo2_lqri']['reachable']['force_min_N']:.1f} N against "
          f"{n['reachable']['force_min_N']:.1f} N nominal. For "
          f"{env['servo2_lqri']['stuck_negative_fraction'] * 100:.0f} % of the force directions the pseudo-inverse "
          "would ask the stuck arm for negative thrust along its fixed axis; the allocator then solves without "
          "that arm (the least-norm command with its thrust at 0) instead of clamping it away."]
    failed = [r for r in table if r["rotor"] and not r["target_met"]]
    if failed:
        L += ["", "## Where a target was missed", ""]
        for r in failed:
            f = env[f"rotor{r['rotor']:02d}"]
            L.append(f"- {r['run']}: {r['event_verdict'] or 'no event figures'}, peak {_mm(r['peak_position_error_m'])}"
                     f" mm, back within 2 cm: {_s(r['recovery_time_s'])}; the envelope of rotor {r['rotor']} stopped "
                     f"still has a hover margin of {f['reachable']['hover_margin_level']:.2f} and "
                     f"{f['reachable']['torque_min_Nm']:.1f} N m of torque in every direction, so this is the "
                     "controller's or the allocator's transient, not the physics.")
    L.append("")
    (out / "report.md").write_text("\n".join(L))
    return {"table": table, "targets": tg, "envelopes": env, "figures": figures}
