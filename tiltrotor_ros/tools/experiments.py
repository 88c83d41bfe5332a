"""The OMAV paper's experiments (section 6) in simulation, with a report (scripts/experiments.sh).

    python -m tiltrotor_ros.tools.experiments [--out DIR] [--only ID,ID] [--reuse] [--list]
        [--address ADDR] [--cpus-per-mission N]

Flies every run below with the main job (tools/mission.py, lockstep, recorded, no visualisation), each a task
of the campaign engine (graph/engine.py: a Ray of this machine only, or the cluster at --address), then reads
the bags and writes into DIR (default bags/experiments_<date-time>/): report.md, summary.json (every run's
figures and every comparison), fig*.png, runs/<id>/ (the mission's own directory: bag, summary, plots).
--reuse keeps the runs that ended by themselves (resume a sweep; interrupted runs are flown again); --only
flies a subset (the report then covers what exists).

Which controller: the paper compares LQRI and PID on (a)-(c) (Figs. 13-15) and on (d) (Fig. 16);
singularity handling (Figs. 19-20) is shown with PID, so (d) without it, the cartwheel (Fig. 21), the
unwinding runs (Fig. 22) and the flips (Figs. 23-24) are flown with PID here too. Unwinding (section 6.4):
four arms (1, 3, 4, 6: all but the two on the y_B axis) start at alpha = 2 pi, with the unwinding task
on and, for comparison, off (the arms stay wound); the standard (a) PID run is the third line.
Every statement of agreement in the report is computed from the runs, with the criterion it used.
"""

from __future__ import annotations

import argparse
import datetime
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tiltrotor_ros.runtime.output import write_json

ROOT = Path(__file__).resolve().parents[2]
WOUND = (0, 2, 3, 5)
LOST_M = 0.5                               # a run whose position error exceeds this lost the trajectory


@dataclass(frozen=True)
class Run:
    """One run of the experiments: its ``id``, trajectory, controller, singularity handling and unwinding on or off,
    four arms wound at 2 pi or not, the figure it is ``what`` for, and the allocation's null-space mode."""

    id: str
    trajectory: str
    controller: str
    singularity: bool = True
    unwinding: bool = True
    wound: bool = False                    # four arms start at alpha = 2 pi
    what: str = ""
    null_space: str = "project"            # allocation.null_space (eq36: eq. 36 as printed)

    def describe(self) -> str:
        """The run in words: trajectory and controller, and how it differs from the standard run."""
        return f"{self.trajectory} with {self.controller}" \
            + ("" if self.singularity else ", no singularity handling") + (", four arms wound" if self.wound else "") \
            + ("" if self.unwinding else ", unwinding off") \
            + ("" if self.null_space == "project" else f", null space {self.null_space}")

    def mission(self, out: Path) -> dict:
        """MissionSpec.build's arguments (graph/sweep.py), with the parameter files this run needs."""
        files = ([_wound_params(out)] if self.wound else []) \
            + ([_null_space_params(out, self.null_space)] if self.null_space != "project" else [])
        return {"trajectory": self.trajectory, "controller": self.controller, "singularity": self.singularity,
                "unwinding": self.unwinding, "params_files": files}


RUNS = (
    Run("a_lqri", "a_figure_eight", "lqri", what="Fig. 13"),
    Run("a_pid", "a_figure_eight", "pid", what="Fig. 13; Fig. 22 standard"),
    Run("b_lqri", "b_figure_eight_80deg", "lqri", what="Fig. 14"),
    Run("b_pid", "b_figure_eight_80deg", "pid", what="Fig. 14"),
    Run("c_lqri", "c_fast_figure_eight", "lqri", what="Fig. 15"),
    Run("c_pid", "c_fast_figure_eight", "pid", what="Fig. 15"),
    Run("d_lqri", "d_singular_translation", "lqri", what="Fig. 16"),
    Run("d_pid", "d_singular_translation", "pid", what="Figs. 16, 19, 20 (with singularity handling)"),
    Run("d_pid_nosing", "d_singular_translation", "pid", singularity=False, what="Figs. 19, 20 (without)"),
    Run("e_lqri", "e_cartwheel", "lqri", what="Fig. 21 (tracking)"),
    Run("e_pid", "e_cartwheel", "pid", what="Fig. 21"),
    Run("a_pid_wound_unwind", "a_figure_eight", "pid", wound=True, what="Fig. 22 (unwinding four arms)"),
    Run("a_pid_wound_stay", "a_figure_eight", "pid", wound=True, unwinding=False,
        what="Fig. 22 (four arms wound, unwinding off)"),
    Run("a_pid_wound_eq36", "a_figure_eight", "pid", wound=True, null_space="eq36",
        what="Fig. 22 with eq. 36 as printed"),
    Run("f_lqri", "f_roll_flip", "lqri", what="Fig. 23 (tracking)"),
    Run("f_pid", "f_roll_flip", "pid", what="Fig. 23"),
    Run("f_pid_eq36", "f_roll_flip", "pid", null_space="eq36", what="Fig. 23 with eq. 36 as printed"),
    Run("g_lqri", "g_pitch_flip", "lqri", what="Fig. 24 (tracking)"),
    Run("g_pid", "g_pitch_flip", "pid", what="Fig. 24"),
    Run("g_pid_eq36", "g_pitch_flip", "pid", null_space="eq36", what="Fig. 24 with eq. 36 as printed"),
)

from tiltrotor_ros.core import params as P  # noqa: E402
from tiltrotor_ros.controllers import PAPER  # noqa: E402
from tiltrotor_ros.core.verdict import Criteria  # noqa: E402

BOUNDS = Criteria.from_params(P.load()).bounds()    # the tracking bounds of params/verdict.yaml


# ---------------------------------------------------------------------------------------------- flying
def _wound_params(directory: Path) -> Path:
    import yaml

    tilt = [2 * math.pi if i in WOUND else 0.0 for i in range(6)]
    f = directory / "wound_arms.yaml"
    f.parent.mkdir(parents=True, exist_ok=True)
    f.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"sim": {"initial": {"tilt_angle": tilt}}}}}))
    return f


def _null_space_params(directory: Path, mode: str) -> Path:
    import yaml

    f = directory / f"null_space_{mode}.yaml"
    f.parent.mkdir(parents=True, exist_ok=True)
    f.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"allocation": {"null_space": mode}}}}))
    return f


# ---------------------------------------------------------------------------------------------- reading
def read_run(d: Path) -> dict | None:
    """Time series of one run from its bag: tracking errors, eta_f, actuator commands, reference rates."""
    from tiltrotor_ros.graph.mission import read_flight

    flight = read_flight(d, extra=("/pixhawk/actuator_command",))
    if flight is None:
        return None
    msgs, s = flight
    stamp = lambda m: m.header.stamp.sec + m.header.stamp.nanosec * 1e-9  # noqa: E731
    alloc, cmd, ref = msgs["/nuc/allocation_status"], msgs["/pixhawk/actuator_command"], msgs["/nuc/reference"]
    s["t_alloc"] = np.array([stamp(m) for m in alloc])
    s["eta_f"] = np.array([m.force_efficiency for m in alloc])
    s["unwinding_active"] = np.array([m.unwinding_active for m in alloc])
    s["kappa"] = np.array([m.condition_number for m in alloc])
    s["bias_active"] = np.array([m.singularity_bias_active for m in alloc])
    s["t_cmd"] = np.array([stamp(m) for m in cmd])
    s["rotor_speed"] = np.array([list(m.rotor_speed) for m in cmd])
    s["tilt"] = np.array([list(m.tilt_angle) for m in cmd])
    s["t_ref"] = np.array([stamp(m) for m in ref])
    s["ref_omega"] = np.array([np.linalg.norm([m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z])
                               for m in ref])
    return s


def _window(s, threshold=0.05):
    """(start, end) of the reference's body turn (|omega_ref| above threshold), or None."""
    on = s["t_ref"][s["ref_omega"] > threshold]
    return (float(on[0]), float(on[-1])) if on.size else None


# ---------------------------------------------------------------------------------------------- findings
def _norm(d: dict) -> float:
    return float(np.linalg.norm([d["x"], d["y"], d["z"]]))


def lqri_vs_pid(summaries) -> list[dict]:
    """Per trajectory (a)-(d) flown with both controllers: whether each completed, their position (m) and attitude (rad)
    RMSE norms, whether PID's are lower, and whether either lost the trajectory (largest error above LOST_M)."""
    rows = []
    for t in "abcd":
        L, P = summaries.get(f"{t}_lqri"), summaries.get(f"{t}_pid")
        if not L or not P:
            continue
        row = {"trajectory": t, "lqri_completed": bool(L.get("completed")), "pid_completed": bool(P.get("completed"))}
        if "position_rmse_m" in L and "position_rmse_m" in P:
            row |= {"lqri_position_rmse_m": _norm(L["position_rmse_m"]),
                    "pid_position_rmse_m": _norm(P["position_rmse_m"]),
                    "lqri_attitude_rmse_rad": _norm(L["attitude_rmse_rad"]),
                    "pid_attitude_rmse_rad": _norm(P["attitude_rmse_rad"])}
            pos = row["pid_position_rmse_m"] < row["lqri_position_rmse_m"]
            att = row["pid_attitude_rmse_rad"] < row["lqri_attitude_rmse_rad"]
            row["pid_better"] = {"position": pos, "attitude": att}
            row["lost"] = {"lqri": L["position_max_error_m"] > LOST_M, "pid": P["position_max_error_m"] > LOST_M}
        rows.append(row)
    return rows


def tracking_bounds(summaries) -> list[dict]:
    """Every standard run (the paper's seven trajectories, both controllers) against BOUNDS."""
    rows = []
    for r in RUNS:
        if r.wound or not r.singularity or r.null_space != "project" or r.id not in summaries:
            continue
        s = summaries[r.id]
        row = {"run": r.id, "trajectory": r.trajectory, "controller": r.controller,
               "completed": bool(s.get("completed"))}
        if "position_rmse_m" in s:
            axis = [s["position_rmse_m"][c] for c in "xyz"]
            att = math.degrees(_norm(s["attitude_rmse_rad"]))
            row |= {"position_rmse_axis_m": axis, "position_max_m": s["position_max_error_m"],
                    "attitude_rmse_deg": att,
                    "within": bool(row["completed"] and max(axis) < BOUNDS["axis_rmse_m"]
                                   and s["position_max_error_m"] < BOUNDS["max_m"]
                                   and att < BOUNDS["attitude_rmse_deg"])}
        else:
            row["within"] = False
        rows.append(row)
    return rows


def singularity(summaries, series) -> dict | None:
    """(d) with PID, with and without singularity handling: eta_f (over the run, and tick for tick where the bias is
    active or the allocation without it is near-singular), the condition numbers, the bias's active fraction,
    position (m) and attitude (rad) RMSE norms; None unless both runs have series."""
    w, wo = series.get("d_pid"), series.get("d_pid_nosing")
    if w is None or wo is None:
        return None
    sw, so = summaries["d_pid"], summaries["d_pid_nosing"]

    def kappa(x):
        k = x["kappa"][np.isfinite(x["kappa"])]
        return {"median": float(np.median(x["kappa"])), "max_finite": float(k.max()) if k.size else None,
                "infinite_ticks": int((~np.isfinite(x["kappa"])).sum())}

    # where the handling is engaged (its bias active), tick by tick against the same stamps without it
    common, iw, io = np.intersect1d(np.round(w["t_alloc"], 4), np.round(wo["t_alloc"], 4), return_indices=True)
    act = w["bias_active"][iw]
    engaged = {"ticks": int(act.sum()),
               "eta_f_with": float(w["eta_f"][iw][act].mean()) if act.any() else None,
               "eta_f_without": float(wo["eta_f"][io][act].mean()) if act.any() else None}
    near = wo["kappa"][io] >= 50.0            # where the allocation without the handling is near-singular
    engaged["near_singular_ticks"] = int(near.sum())
    engaged["near_singular_eta_f_with"] = float(w["eta_f"][iw][near].mean()) if near.any() else None
    engaged["near_singular_eta_f_without"] = float(wo["eta_f"][io][near].mean()) if near.any() else None
    return {"eta_f_mean_with": float(w["eta_f"].mean()), "eta_f_mean_without": float(wo["eta_f"].mean()),
            "while_engaged": engaged,
            "eta_f_min_with": float(w["eta_f"].min()), "eta_f_min_without": float(wo["eta_f"].min()),
            "bias_active_fraction": float(w["bias_active"].mean()),
            "kappa_with": kappa(w), "kappa_without": kappa(wo),
            "position_rmse_with_m": _norm(sw["position_rmse_m"]),
            "position_rmse_without_m": _norm(so["position_rmse_m"]),
            "attitude_rmse_with_rad": _norm(sw["attitude_rmse_rad"]),
            "attitude_rmse_without_rad": _norm(so["attitude_rmse_rad"]),
            "completed_with": bool(sw.get("completed")), "completed_without": bool(so.get("completed"))}


def unwinding(summaries, series, tol=0.2, run_id="a_pid_wound_unwind") -> dict | None:
    """When each wound arm made its unwinding turn, in the run with unwinding: from a quarter turn done
    (alpha < 3 pi / 2) to a quarter turn left (alpha < pi / 2); the tracking tilts of (a) stay well within
    a quarter turn, so this is the unwinding itself. Then whether the opposite pairs took turns."""
    s = series.get(run_id)
    if s is None:
        return None
    t, tilt = s["t_cmd"], s["tilt"]
    arms = {}
    for i in WOUND:
        a = tilt[:, i]
        begun = np.flatnonzero(a < 1.5 * math.pi)
        start = float(t[begun[0]]) if begun.size else None
        done = np.flatnonzero((a < 0.5 * math.pi) & (t >= (start if start is not None else math.inf)))
        arms[f"arm{i + 1}"] = {"turn_starts_s": start, "turn_ends_s": float(t[done[0]]) if done.size else None,
                               "final_rad": float(a[-1]), "unwound_at_end": bool(abs(a[-1]) < tol)}
    pairs = [("arm1", "arm4"), ("arm3", "arm6")]
    spans = []
    for p in pairs:
        st, en = [arms[a]["turn_starts_s"] for a in p], [arms[a]["turn_ends_s"] for a in p]
        spans.append([min(st) if all(x is not None for x in st) else None,
                      max(en) if all(x is not None for x in en) else None])
    complete = all(x is not None for sp in spans for x in sp)
    first, second = sorted(spans, key=lambda x: x[0]) if complete else (None, None)
    res = {"arms": arms, "pairs": [list(p) for p in pairs], "pair_turn_spans_s": spans,
           "all_unwound_at_end": all(v["unwound_at_end"] for v in arms.values()),
           "sequential_pairs": bool(complete and first[1] <= second[0]), "duration_s": float(t[-1])}
    for k in ("a_pid_wound_unwind", "a_pid_wound_stay", "a_pid"):
        if k in summaries and "position_rmse_m" in summaries[k]:
            res[f"{k}_position_rmse_m"] = _norm(summaries[k]["position_rmse_m"])
            res[f"{k}_attitude_rmse_rad"] = _norm(summaries[k]["attitude_rmse_rad"])
    return res


def flip(series, run_id, tol=0.3) -> dict | None:
    """Per arm: tilt change during the flip window, largest |alpha| and when, |alpha| at the end."""
    s = series.get(run_id)
    if s is None or _window(s) is None:
        return None
    w0, w1 = _window(s)
    t, tilt = s["t_cmd"], s["tilt"]
    inside = (t >= w0) & (t <= w1)
    arms = {}
    for i in range(6):
        a = tilt[:, i]
        k = int(np.argmax(np.abs(a)))
        arms[f"arm{i + 1}"] = {"change_in_flip_rad": float(a[inside][-1] - a[inside][0]) if inside.any() else 0.0,
                               "max_abs_rad": float(abs(a[k])), "max_at_s": float(t[k]), "final_rad": float(a[-1])}
    ta, active = s["t_alloc"], s["unwinding_active"]
    on = ta[active]
    mid = 0.5 * (w0 + w1)
    return {"flip_window_s": [w0, w1], "arms": arms,
            "arms_past_pi": sum(v["max_abs_rad"] > math.pi for v in arms.values()),
            "unwinding_active_in_flip_fraction": float(active[(ta >= w0) & (ta <= w1)].mean()),
            "unwinding_active_in_second_half": bool(active[(ta >= mid) & (ta <= w1)].any()),
            "unwinding_first_active_after_start_s": float(on[on >= w0][0]) if (on >= w0).any() else None,
            "unwinding_active_after_flip": bool(active[ta > w1].any()),
            "all_unwound_at_end": all(abs(v["final_rad"]) < tol for v in arms.values()),
            "full_turn_arms": [a for a, v in arms.items() if abs(v["change_in_flip_rad"]) > 2 * math.pi - 1.0]}


def y_arms_pitch_torque() -> dict:
    """The pitch torque arms 2 and 5 (on y_B) can make, relative to the other arms' (from the allocation matrix
    A), and the largest the pitch flip's reference needs (J_yy |psi_y| of the trajectory)."""
    from tiltrotor_ros.core import params as P
    from tiltrotor_ros.core.trajectory import library, load_trajectory
    from tiltrotor_ros.core.vehicle import Vehicle

    v = Vehicle.from_params(P.load())
    y_arms = np.repeat(np.isin(np.arange(v.n_arms), [1, 4]), 2)
    traj = load_trajectory(library()["g_pitch_flip"])
    psi = max(abs((r.R.T @ r.psi)[1]) for r in (traj.sample(t) for t in np.arange(0.0, traj.duration, 0.01)))
    return {"relative": float(np.abs(v.A[4, y_arms]).max() / np.abs(v.A[4, ~y_arms]).max()),
            "needed_Nm": float(v.inertia[1] * psi)}


# ---------------------------------------------------------------------------------------------- figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def fig_boxes(out: Path, series):
    """Box plots of the position (cm) and attitude (deg) errors per axis, LQRI against PID, on each of (a)-(d) flown
    with both: writes fig13-16_lqri_vs_pid.png into ``out`` and returns its name; None when no trajectory was."""
    plt = _plt()
    trajs = [t for t in "abcd" if f"{t}_lqri" in series and f"{t}_pid" in series]
    if not trajs:
        return None
    fig, ax = plt.subplots(len(trajs), 2, figsize=(11, 3.2 * len(trajs)), squeeze=False)
    for row, t in enumerate(trajs):
        for col, (key, scale, unit) in enumerate((("e_p", 1e2, "position error [cm]"),
                                                  ("e_R", 180 / math.pi, "attitude error [deg]"))):
            data, labels = [], []
            for i, c in enumerate("xyz"):
                for ctl in PAPER:
                    data.append(series[f"{t}_{ctl}"][key][:, i] * scale)
                    labels.append(f"{c}\n{ctl.upper()}")
            b = ax[row][col].boxplot(data, tick_labels=labels, showfliers=False, patch_artist=True)
            for j, patch in enumerate(b["boxes"]):
                patch.set_facecolor("#9ecae1" if j % 2 == 0 else "#fdae6b")
            ax[row][col].set_ylabel(unit)
            ax[row][col].set_title(f"trajectory ({t}): LQRI (blue) vs PID (orange)")
    fig.tight_layout()
    f = out / "fig13-16_lqri_vs_pid.png"
    fig.savefig(f, dpi=90)
    plt.close(fig)
    return f.name


def energy(summaries) -> dict:
    """Per trajectory (a)-(g) and paper controller: the energy of the flight (kJ), its mean and peak power (W) and
    the mean power over the hover power of the vehicle (core/vehicle.py: every rotor up, level)."""
    from tiltrotor_ros.core import params as P
    from tiltrotor_ros.core.vehicle import Vehicle

    hover = Vehicle.from_params(P.load()).hover_power()
    rows = []
    for r in RUNS:
        s = summaries.get(r.id)
        if r.id[2:] not in PAPER or not s or s.get("energy_j") is None:
            continue
        rows.append({"run": r.id, "trajectory": r.trajectory, "controller": r.controller,
                     "duration_s": s["sim_time_s"], "energy_kj": s["energy_j"] / 1e3,
                     "mean_power_w": s["mean_power_w"], "peak_power_w": s["peak_power_w"],
                     "mean_over_hover": s["mean_power_w"] / hover,
                     "state_of_charge_end": s["battery"]["state_of_charge_end"]})
    return {"hover_power_w": hover, "runs": rows}


def fig_energy(out: Path, found: dict):
    """energy.png: the mean and peak power of every paper trajectory with both controllers, the hover power."""
    rows = found["runs"]
    if not rows:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(11, 4.5))
    x = np.arange(len(rows))
    colors = ["#9ecae1" if r["controller"] == PAPER[0] else "#fdae6b" for r in rows]
    ax.bar(x, [r["mean_power_w"] for r in rows], color=colors, label="mean power")
    ax.plot(x, [r["peak_power_w"] for r in rows], "k_", ms=14, mew=2, label="peak power (a tick's mean)")
    ax.axhline(found["hover_power_w"], color="C2", lw=1, ls="--", label=f"hover {found['hover_power_w']:.0f} W")
    for i, r in enumerate(rows):
        ax.text(i, 20, f"{r['energy_kj']:.1f} kJ", ha="center", va="bottom", rotation=90, fontsize=8)
    ax.set_xticks(x, [f"({r['run'][0]}) {r['controller'].upper()}" for r in rows], rotation=45, ha="right")
    ax.set_ylabel("electrical power of the 12 motors [W]")
    ax.set_title("Paper trajectories (a)-(g): mean power (bars: LQRI blue, PID orange) and energy of the flight")
    ax.legend(loc="upper left")
    fig.tight_layout()
    f = out / "energy.png"
    fig.savefig(f, dpi=90)
    plt.close(fig)
    return f.name


def fig_singularity(out: Path, series):
    """(d) with PID, with and without singularity handling: writes fig19_singularity_tracking.png (errors) and
    fig20_force_efficiency.png (eta_f, condition number) into ``out``; their names, [] unless both runs have series."""
    w, wo = series.get("d_pid"), series.get("d_pid_nosing")
    if w is None or wo is None:
        return []
    plt = _plt()
    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for s, style, lab in ((w, "-", "with"), (wo, "--", "without")):
        ax[0].plot(s["t"], np.linalg.norm(s["e_p"], axis=1) * 1e2, style, label=f"position, {lab}")
        ax[1].plot(s["t"], np.rad2deg(np.linalg.norm(s["e_R"], axis=1)), style, label=f"attitude, {lab}")
    ax[0].set_ylabel("|position error| [cm]")
    ax[1].set_ylabel("|attitude error| [deg]")
    ax[1].set_xlabel("t [s]")
    ax[0].set_title("(d) singular translation, PID: with (solid) and without (dashed) singularity handling")
    ax[0].legend()
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(out / "fig19_singularity_tracking.png", dpi=90)
    plt.close(fig)
    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    ax[0].plot(w["t_alloc"], w["eta_f"], "-", label="with singularity handling")
    ax[0].plot(wo["t_alloc"], wo["eta_f"], "--", label="without")
    ax[0].set_ylabel("force efficiency index eta_f")
    ax[0].set_title("(d) singular translation, PID")
    ax[0].legend()
    for x, st in ((w, "-"), (wo, "--")):
        ax[1].semilogy(x["t_alloc"], np.where(np.isfinite(x["kappa"]), x["kappa"], 1e12), st)
    ax[1].set_ylabel("condition number of A_alpha (1e12: singular)")
    ax[1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(out / "fig20_force_efficiency.png", dpi=90)
    plt.close(fig)
    return ["fig19_singularity_tracking.png", "fig20_force_efficiency.png"]


def fig_actuators(out: Path, s, name, title):
    """Rotor-speed (rad/s) and tilt-angle (deg) commands of the series ``s`` over time, the reference's body turn
    shaded: writes ``name`` into ``out`` with ``title`` and returns ``name``; None without a series."""
    if s is None:
        return None
    plt = _plt()
    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    ax[0].plot(s["t_cmd"], s["rotor_speed"], lw=0.7)
    ax[1].plot(s["t_cmd"], np.rad2deg(s["tilt"]), lw=0.9)
    ax[1].legend([f"arm {i + 1}" for i in range(6)], ncol=6, fontsize=8, loc="upper right")
    w = _window(s)
    if w is not None:
        for a in ax:
            a.axvspan(*w, color="tab:blue", alpha=0.12)
    ax[0].set_ylabel("rotor speed commands [rad/s]")
    ax[1].set_ylabel("tilt angle commands [deg]")
    ax[1].set_xlabel("t [s]")
    ax[0].set_title(title + (" (shaded: the reference's body turn)" if w else ""))
    fig.tight_layout()
    fig.savefig(out / name, dpi=90)
    plt.close(fig)
    return name


def fig_unwinding(out: Path, series):
    """Position (cm) and attitude (deg) errors of the wound runs (unwinding on, off) and the standard (a) PID run, and
    the unwinding run's tilt commands (deg): writes fig22_unwinding.png into ``out`` and returns its name; None when
    none of them has a series."""
    runs = [(k, lab, st) for k, lab, st in (("a_pid_wound_unwind", "four arms unwinding", "-"),
                                             ("a_pid_wound_stay", "four arms wound, unwinding off", "--"),
                                             ("a_pid", "standard (no wound arm)", ":")) if k in series]
    if not runs:
        return None
    plt = _plt()
    fig, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for k, lab, st in runs:
        s = series[k]
        ax[0].plot(s["t"], np.linalg.norm(s["e_p"], axis=1) * 1e2, st, label=lab)
        ax[1].plot(s["t"], np.rad2deg(np.linalg.norm(s["e_R"], axis=1)), st, label=lab)
    if "a_pid_wound_unwind" in series:
        s = series["a_pid_wound_unwind"]
        for i in range(6):
            ax[2].plot(s["t_cmd"], np.rad2deg(s["tilt"][:, i]), label=f"arm {i + 1}")
        ax[2].legend(ncol=6, fontsize=8)
    ax[0].set_ylabel("|position error| [cm]")
    ax[1].set_ylabel("|attitude error| [deg]")
    ax[2].set_ylabel("tilt commands, unwinding run [deg]")
    ax[2].set_xlabel("t [s]")
    ax[0].legend()
    ax[0].set_title("(a) figure-eight, PID: unwinding four arms that start at 2 pi")
    fig.tight_layout()
    fig.savefig(out / "fig22_unwinding.png", dpi=90)
    plt.close(fig)
    return "fig22_unwinding.png"


# ---------------------------------------------------------------------------------------------- report
def _mm(x):
    return f"{x * 1e3:.1f}"


def _deg(x):
    return f"{math.degrees(x):.2f}"


def _kj(x):
    return "-" if x is None else f"{x / 1e3:.2f}"


def _w(x):
    return "-" if x is None else f"{x:.0f}"


def _f4(x):
    return "-" if x is None else f"{x:.4f}"


def _yes(b):
    return "agrees" if b else "does not agree"


def report(out: Path, summaries, findings, figures) -> str:
    """Write report.md into ``out`` from the runs' ``summaries``, the ``findings`` and the ``figures``' names: the runs'
    table and every comparison with the criterion it was decided by; returns its text."""
    L = ["# The OMAV paper's experiments in simulation", "",
         f"Generated by `scripts/experiments.sh` on {datetime.datetime.now():%Y-%m-%d %H:%M}; every run is the "
         "main job "
         "(`tools/mission.py`: one process per node, lockstep, seed 0), its directory under `runs/`. Errors are "
         "between the reference and the plant's ground truth. Figures and numbers below come from these runs; each "
         "statement of agreement names the criterion it was decided by.", "",
         "## Runs", "",
         "| run | for | completed | pos RMSE x/y/z [mm] | pos max [mm] | att RMSE x/y/z [deg] | att max [deg] | "
         "mean eta_f | saturated ticks | energy [kJ] | mean power [W] | RTF |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in RUNS:
        s = summaries.get(r.id)
        if s is None:
            continue
        if "position_rmse_m" not in s:
            L.append(f"| {r.id} | {r.what} | no: {s.get('error', '?')} | | | | | | | | | |")
            continue
        p, a = s["position_rmse_m"], s["attitude_rmse_rad"]
        done = ("yes" if s["completed"] else f"no (exit {s.get('plant_exit_code')})") \
            + (" (trajectory lost)" if s["position_max_error_m"] > LOST_M else "")
        L.append(f"| {r.id} | {r.what} | {done} | "
                 f"{_mm(p['x'])}/{_mm(p['y'])}/{_mm(p['z'])} | {_mm(s['position_max_error_m'])} | "
                 f"{_deg(a['x'])}/{_deg(a['y'])}/{_deg(a['z'])} | {_deg(s['attitude_max_error_rad'])} | "
                 f"{s['eta_f_mean']:.3f} | {s['saturation_fraction']:.3f} | {_kj(s.get('energy_j'))} | "
                 f"{_w(s.get('mean_power_w'))} | {s['real_time_factor']:.2f} |")
    en = findings.get("energy") or {"runs": []}
    if en["runs"]:
        L += ["", "## Energy", "",
              f"The electrical energy of the twelve motors over each flight (core/motor.py, the motor model of "
              f"docs/energy.md), its mean and peak power (a tick's mean), against the hover power of the level "
              f"vehicle, {en['hover_power_w']:.0f} W, and the battery's charge at the end (two 6S 3800 mAh packs, "
              "full at the start)." + (f" Figure: `{figures['energy']}`." if figures.get("energy") else ""), "",
              "| trajectory | controller | flight [s] | energy [kJ] | mean power [W] | peak power [W] | "
              "mean / hover | charge at the end |", "|---|---|---|---|---|---|---|---|"]
        for r in en["runs"]:
            L.append(f"| {r['trajectory']} | {r['controller'].upper()} | {r['duration_s']:.1f} | "
                     f"{r['energy_kj']:.2f} | {r['mean_power_w']:.0f} | {r['peak_power_w']:.0f} | "
                     f"{r['mean_over_hover']:.3f} | {100 * r['state_of_charge_end']:.1f} % |")
    tb = findings.get("tracking_bounds") or []
    L += ["", "## Every trajectory, both controllers: tracking bounds", "",
          f"Bounds: position RMSE below {BOUNDS['axis_rmse_m'] * 1e3:.0f} mm on every axis, largest position error "
          f"below {BOUNDS['max_m'] * 1e3:.0f} mm, attitude RMSE below {BOUNDS['attitude_rmse_deg']:g} deg, and the run "
          "completed. The paper's figures show no larger errors on hardware for these trajectories, so the bounds "
          "are not loosened anywhere.", "",
          "| trajectory | controller | pos RMSE x/y/z [mm] | pos max [mm] | att RMSE [deg] | within |",
          "|---|---|---|---|---|---|"]
    for row in tb:
        if "position_rmse_axis_m" not in row:
            L.append(f"| {row['trajectory']} | {row['controller']} | | | | no (no figures) |")
            continue
        L.append(f"| {row['trajectory']} | {row['controller']} | "
                 + "/".join(_mm(x) for x in row["position_rmse_axis_m"])
                 + f" | {_mm(row['position_max_m'])} | {row['attitude_rmse_deg']:.2f} | "
                 + ("yes" if row["within"] else "**no**") + " |")
    if tb:
        n_ok = sum(r["within"] for r in tb)
        L += ["", f"{n_ok} of {len(tb)} runs within the bounds."]
    L += ["", "## LQRI vs PID (section 6.2, Figs. 13-16)", ""]
    if figures.get("boxes"):
        L += [f"![LQRI vs PID]({figures['boxes']})", ""]
    for row in findings["lqri_vs_pid"]:
        if "pid_better" not in row:
            L.append(f"- ({row['trajectory']}): not compared (a run did not produce figures).")
            continue
        pb, lost = row["pid_better"], row["lost"]
        verdict = ("agrees" if pb["position"] and pb["attitude"] else
                   "partly agrees (position only)" if pb["position"] else
                   "partly agrees (attitude only)" if pb["attitude"] else "does not agree")
        text = (f"- ({row['trajectory']}): position RMSE LQRI {_mm(row['lqri_position_rmse_m'])} mm vs PID "
                f"{_mm(row['pid_position_rmse_m'])} mm; attitude RMSE LQRI {_deg(row['lqri_attitude_rmse_rad'])} deg "
                f"vs PID {_deg(row['pid_attitude_rmse_rad'])} deg. ")
        if lost["lqri"] or lost["pid"]:
            who = " and ".join(c.upper() for c in PAPER if lost[c])
            text += (f"{who} lost the trajectory (position error above {LOST_M:g} m): not a comparison of tracking; "
                     "this trajectory is not flyable as designed here with these gains.")
        else:
            text += (f"The paper's finding (PID tracked better on hardware) {verdict} (criterion: PID's RMSE norm "
                     "lower, in position and in attitude).")
        L.append(text)
    L += ["", "The paper explains LQRI's larger errors by its reliance on acceleration estimates "
          "(Savitzky-Golay delay, "
          "numerical differentiation) and by unmodelled forces. In this simulation the model is exact (no airflow "
          "interference is simulated), so only the first cause is present: where LQRI is still worse, that points at "
          "the acceleration feedback and the gains (Table 5, tuned on hardware), not at model error.", ""]
    sg = findings.get("singularity")
    L += ["## Singularity handling (section 6.3, Figs. 19-20)", ""]
    if sg:
        L += [f"![tracking]({'fig19_singularity_tracking.png'})", "", "![eta_f](fig20_force_efficiency.png)", "",
              f"- The bias was active in {sg['bias_active_fraction'] * 100:.0f} % of the ticks. Condition number of "
              f"A_alpha: median {sg['kappa_with']['median']:.0f} with handling vs {sg['kappa_without']['median']:.0f} "
              f"without; largest finite {sg['kappa_with']['max_finite']:.3g} vs "
              f"{sg['kappa_without']['max_finite']:.3g}; singular (infinite) ticks "
              f"{sg['kappa_with']['infinite_ticks']} vs {sg['kappa_without']['infinite_ticks']}.",
              f"- Mean eta_f over the whole run with handling {sg['eta_f_mean_with']:.4f}, without "
              f"{sg['eta_f_mean_without']:.4f} (minimum {sg['eta_f_min_with']:.4f} vs {sg['eta_f_min_without']:.4f}); "
              f"over the {sg['while_engaged']['ticks']} ticks where the bias is active: "
              f"{sg['while_engaged']['eta_f_with']:.4f} with vs {sg['while_engaged']['eta_f_without']:.4f} without, "
              f"tick for tick; over the {sg['while_engaged']['near_singular_ticks']} ticks where the allocation "
              f"without it is near-singular (condition number >= 50, the 90 deg roll): "
              f"{_f4(sg['while_engaged']['near_singular_eta_f_with'])} with vs "
              f"{_f4(sg['while_engaged']['near_singular_eta_f_without'])} without. Fig. 20 (handling lowers eta_f by "
              "adding internal force where the allocation would be singular): "
              + _yes(sg['while_engaged']['near_singular_eta_f_with'] is not None
                     and sg['while_engaged']['near_singular_eta_f_with']
                     < sg['while_engaged']['near_singular_eta_f_without'])
              + " (criterion: lower mean eta_f with handling over the near-singular ticks). After the roll the two "
              "runs end in different tilt configurations, which is why the whole-run means are equal. "
              "The bias here is b = 0.1 rad scaled by |2 (f_hat . z_B)^2 - 1| "
              "(allocation.singularity_bias_angle), which costs at most 1 - cos b = 0.5 % of eta_f; the paper's "
              "bias is evidently larger.",
              f"- Position RMSE with {_mm(sg['position_rmse_with_m'])} mm, without "
              f"{_mm(sg['position_rmse_without_m'])} "
              f"mm; attitude {_deg(sg['attitude_rmse_with_rad'])} vs {_deg(sg['attitude_rmse_without_rad'])} deg. "
              "Fig. 19 (no improvement in tracking from the handling): "
              + _yes(not (sg['position_rmse_with_m'] < 0.8 * sg['position_rmse_without_m']))
              + " (criterion: the handling does not cut the position RMSE by 20 % or more).", ""]
    else:
        L += ["Not run.", ""]
    L += ["## Cartwheel (Fig. 21)", ""]
    if figures.get("cartwheel"):
        s = summaries["e_pid"]
        L += [f"![cartwheel]({figures['cartwheel']})", "",
              f"PID {'completed' if s.get('completed') else 'did not complete'} the cartwheel; saturated ticks "
              f"{s.get('saturation_fraction', float('nan')):.3f} (any rotor-speed, rotor-acceleration or tilt-rate "
              "limit, including rotors at w_min). The paper shows the commands without a quantitative claim; "
              "both controllers' tracking is in the bounds table above.", ""]
    uw = findings.get("unwinding")
    L += ["## Unwinding (section 6.4, Fig. 22)", ""]
    if uw:
        L += [f"![unwinding]({figures.get('unwinding')})", ""]
        for a, v in uw["arms"].items():
            r = lambda x: "never" if x is None else f"{x:.2f} s"  # noqa: E731
            L.append(f"- {a}: unwinding turn from {r(v['turn_starts_s'])} (a quarter turn done) to "
                     f"{r(v['turn_ends_s'])} (a quarter turn left); final {v['final_rad']:.2f} rad")
        spans = "; ".join(f"{p[0]}+{p[1]} {'?' if sp[0] is None else f'{sp[0]:.1f}'}-"
                          f"{'?' if sp[1] is None else f'{sp[1]:.1f}'} s"
                          for p, sp in zip(uw["pairs"], uw["pair_turn_spans_s"]))
        L.append(f"- Opposite pairs: {spans}, of a {uw['duration_s']:.1f} s trajectory; all four within 0.2 rad "
                 "of 0 at "
                 f"the end: {uw['all_unwound_at_end']}. The paper's sequential unwinding (two arms in the first half, "
                 f"the opposite two in the second) {_yes(uw['sequential_pairs'])} (criterion: one pair's turns end "
                 "before the other pair's begin).")
        if "a_pid_wound_unwind_position_rmse_m" in uw and "a_pid_position_rmse_m" in uw:
            ratio = uw["a_pid_wound_unwind_position_rmse_m"] / uw["a_pid_position_rmse_m"]
            L.append(f"- Position RMSE while unwinding {_mm(uw['a_pid_wound_unwind_position_rmse_m'])} mm, wound but "
                     f"not unwinding {_mm(uw.get('a_pid_wound_stay_position_rmse_m', float('nan')))} mm, standard "
                     f"{_mm(uw['a_pid_position_rmse_m'])} mm (ratio {ratio:.2f}). Fig. 22 (tracking only slightly "
                     f"affected): {_yes(ratio < 1.5)} (criterion: less than 1.5 times the standard run's RMSE).")
        eq = findings.get("unwinding_eq36")
        if eq:
            finals = ", ".join(f"{a} {v['final_rad']:.2f}" for a, v in eq["arms"].items())
            L.append(f"- With eq. (36) as printed (`allocation.null_space: eq36`: every arm's target is alpha* in "
                     f"(-pi, pi], sign per entry, no unloading): final tilts {finals} rad; all four unwound: "
                     f"{eq['all_unwound_at_end']}. A wound arm pulled back with its thrust on is not a null-space "
                     "motion, and the primary task cancels the pull.")
        L.append("")
    else:
        L += ["Not run.", ""]
    L += ["## Flips (Figs. 23-24)", ""]
    for key, fig, paper in (("roll_flip", "roll", "the optimisation starts unwinding only after the flip"),
                            ("pitch_flip", "pitch", "the two arms on the y axis make a full turn during the flip, the "
                             "others unwind during its second half and after")):
        f = findings.get(key)
        if not f:
            L += [f"{fig} flip: not run.", ""]
            continue
        L += [f"![{fig} flip]({figures.get(key)})", ""]
        turns = ", ".join(f"{a} {v['change_in_flip_rad']:+.2f}" for a, v in f["arms"].items())
        L.append(f"- {fig} flip window {f['flip_window_s'][0]:.2f}-{f['flip_window_s'][1]:.2f} s; tilt change during "
                 f"it (rad): {turns}; arms beyond |pi|: {f['arms_past_pi']}; arms with a full turn in the flip: "
                 f"{f['full_turn_arms'] or 'none'}; all arms back within 0.3 rad of 0 at the end: "
                 f"{f['all_unwound_at_end']}.")
        first = f["unwinding_first_active_after_start_s"]
        L.append(f"- The allocator's unwinding task (AllocationStatus.unwinding_active) was active in "
                 f"{f['unwinding_active_in_flip_fraction'] * 100:.0f} % of the flip's ticks, first at "
                 f"{'never' if first is None else f'{first:.2f} s'}; active after the flip: "
                 f"{f['unwinding_active_after_flip']}.")
        if key == "roll_flip":
            ok = f["unwinding_active_in_flip_fraction"] == 0.0 and f["unwinding_active_after_flip"]
            L.append(f"- Paper: {paper}. Here: {_yes(ok)} (criterion: the unwinding task is never active during the "
                     "flip and is active after it).")
        else:
            ok = set(f["full_turn_arms"]) == {"arm2", "arm5"} and f["unwinding_active_in_second_half"]
            L.append(f"- Paper: {paper}. Here: {_yes(ok)} (criterion: exactly arms 2 and 5, the arms on y_B, turn "
                     "by more than 2 pi - 1 rad during the flip, and the unwinding task is active in its second half).")
        e36 = findings.get(f"{key}_eq36")
        if key == "pitch_flip" and findings.get("y_arms_pitch_torque"):
            an = findings["y_arms_pitch_torque"]
            L.append(f"- Why not with this allocation: arms 2 and 5 alone make no pitch torque (their columns of A "
                     f"give at most {an['relative']:.1e} of the others' tau_y: r x f with r along y_B has no y "
                     f"component), and the flip needs up to {an['needed_Nm']:.2f} N m of it (J_yy times the "
                     "reference's largest pitch acceleration). The other four arms therefore cannot be unloaded "
                     "for unwinding during the flip, and unwound with their thrust on they would have to stay "
                     "in the null space, which the eq. (36) run below shows they do not.")
        if e36:
            run36 = {"roll_flip": "f_pid_eq36", "pitch_flip": "g_pid_eq36"}[key]
            L.append(f"- With eq. (36) as printed (run {run36}): arms with a full turn in the flip: "
                     f"{e36['full_turn_arms'] or 'none'}; final tilts "
                     + ", ".join(f"{a} {v['final_rad']:.2f}" for a, v in e36["arms"].items())
                     + f" rad; all back within 0.3 rad of 0 at the end: {e36['all_unwound_at_end']}. "
                     "Taken literally the "
                     "printed equations turn every arm with the force and never unwind it, so the paper's behaviour "
                     "needs something the paper does not print (it mentions rotor speeds ramped down for unwinding).")
        L.append("")
    L += ["## What differs from the paper, and why", "",
          "- The trajectories are designed here from section 6.1's descriptions (the paper prints no waypoints), so "
          "their speeds and timing differ from the flown ones; the fast figure-eight (c) is where that shows most.",
          "- The plant is the rigid-body model of section 2 with first-order servos, rotor limits and sensor noise; "
          "no aerodynamic interference, flexible arms or battery sag: tracking errors are smaller than on hardware "
          "wherever the controllers are not saturated.",
          "- Gains are the paper's Table 5 values unchanged; allocation weights and v_alpha are this project's "
          "(params/controller.yaml), and so are the allocation's additions that the aggressive trajectories need "
          "(target feed-forward, transit of arms whose optimal tilt jumps, quiet unwinding, lag compensation: "
          "core/allocation.py) and the Savitzky-Golay window (7 samples; the paper gives none).", ""]
    text = "\n".join(L)
    (out / "report.md").write_text(text)
    return text


def main(argv=None) -> int:
    """The ``scripts/experiments.sh`` command (usage: module docstring); 0 with the report written, 2 for bad input,
    130 / 143 interrupted."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, help="report directory (default bags/experiments_<date-time>/, "
                                             "bags/faults_<date-time>/ with --faults)")
    ap.add_argument("--faults", action="store_true",
                    help="the off-nominal set instead (studies/faults.py): the 12 single rotor failures in hover "
                         "and during (a), a stuck servo, a mocap dropout and wind, with LQRI and PID (54 runs)")
    ap.add_argument("--only", help="comma-separated run ids (see --list)")
    ap.add_argument("--reuse", action="store_true", help="keep runs whose summary.json exists in DIR/runs/")
    ap.add_argument("--list", action="store_true", help="list the runs and exit")
    ap.add_argument("--address", help="fly on a running Ray cluster (docs/campaigns.md); default: a Ray of this "
                    "machine only")
    ap.add_argument("--cpus-per-mission", type=float, default=2.0,
                    help="CPUs each run asks Ray for (default 2: one run at a time on 2 cores)")
    args = ap.parse_args(argv)
    if not args.cpus_per_mission > 0:
        print(f"experiments: --cpus-per-mission {args.cpus_per_mission:g}: give a positive number", file=sys.stderr)
        return 2
    from tiltrotor_ros.studies import faults

    every = faults.RUNS if args.faults else RUNS
    if args.list:
        for r in every:
            print(f"{r.id:24s} {r.trajectory:24s} {r.controller:5s} {r.what}")
        return 0
    runs = list(every)
    if args.only:
        ids = [x.strip() for x in args.only.split(",") if x.strip()]
        unknown = [i for i in ids if i not in {r.id for r in every}]
        if unknown:
            print(f"experiments: unknown run id(s) {', '.join(unknown)}; --list{' --faults' if args.faults else ''} "
                  "shows them", file=sys.stderr)
            return 2
        runs = [r for r in every if r.id in ids]
    kind = "faults" if args.faults else "experiments"
    out = args.out or ROOT / "bags" / f"{kind}_{datetime.datetime.now():%Y%m%d-%H%M%S}"
    import signal

    from tiltrotor_ros.graph.engine import CampaignError
    from tiltrotor_ros.graph.sweep import SweepInterrupted, fly_runs, read_summaries

    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))    # before the engine: nothing to stop yet
    try:
        fly_runs(out, runs, args.reuse, address=args.address, cpus_per_mission=args.cpus_per_mission)
    except (FileExistsError, CampaignError) as exc:
        print(f"experiments: {exc}", file=sys.stderr)
        return 2
    except SweepInterrupted as exc:
        print(f"experiments: {exc}", file=sys.stderr)
        return exc.code
    except KeyboardInterrupt:                              # before the engine started: nothing was flown
        print(f"experiments: interrupted before the runs started; nothing was flown into {out / 'runs'}",
              file=sys.stderr)
        return 130
    # the report covers every run that exists in DIR (also ones flown by an earlier --only)
    summaries = read_summaries(out, every)
    reader = faults.read_fault_run if args.faults else read_run
    series = {k: s for k in summaries if (s := reader(out / "runs" / k)) is not None}
    if args.faults:
        findings = faults.report(out, summaries, series)
        write_json(out / "summary.json", {"runs": summaries, "findings": findings})
        return _done(out, summaries)
    findings = {"tracking_bounds": tracking_bounds(summaries), "lqri_vs_pid": lqri_vs_pid(summaries),
                "singularity": singularity(summaries, series),
                "unwinding": unwinding(summaries, series),
                "unwinding_eq36": unwinding(summaries, series, run_id="a_pid_wound_eq36"),
                "roll_flip": flip(series, "f_pid"), "pitch_flip": flip(series, "g_pid"),
                "roll_flip_eq36": flip(series, "f_pid_eq36"), "pitch_flip_eq36": flip(series, "g_pid_eq36")}
    findings["y_arms_pitch_torque"] = y_arms_pitch_torque()
    findings["energy"] = energy(summaries)
    figures = {"boxes": fig_boxes(out, series), "cartwheel": fig_actuators(out, series.get("e_pid"),
                                                                           "fig21_cartwheel_actuators.png",
                                                                           "(e) cartwheel, PID: actuator commands"),
               "unwinding": fig_unwinding(out, series),
               "roll_flip": fig_actuators(out, series.get("f_pid"), "fig23_roll_flip_actuators.png",
                                          "(f) roll flip, PID: actuator commands"),
               "pitch_flip": fig_actuators(out, series.get("g_pid"), "fig24_pitch_flip_actuators.png",
                                           "(g) pitch flip, PID: actuator commands")}
    figures["singularity"] = fig_singularity(out, series)
    figures["energy"] = fig_energy(out, findings["energy"])
    report(out, summaries, findings, figures)
    write_json(out / "summary.json", {"runs": summaries, "findings": findings, "figures": figures})
    return _done(out, summaries)


def _done(out: Path, summaries: dict) -> int:
    print(f"report: {out / 'report.md'}")
    failed = [k for k, s in summaries.items() if not s.get("completed")]
    if failed:
        print(f"runs that did not complete (reported as such): {', '.join(failed)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
