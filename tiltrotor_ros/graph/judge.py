"""A run judged from its bag: the bag is the record of a flight, and summary.json, the verdict, the scenario's
events and the plots are computed from it, after the recorder has closed it (the main job), or at any later
time (``scripts/bag.sh judge RUN``, also for runs recorded by earlier versions).

The bag is streamed chunk by chunk (bag.scan): of each tick only the few numbers the judge needs are kept
(positions, attitudes, the allocation's figures, the actuator commands for the plot), never the messages.
Every message is decoded with the definition the bag stores for its channel (wire.Schema), not with the
installed message classes, so a bag recorded before a message changed is judged as it was recorded. A bag
that was cut short (a killed recorder) is judged on its complete chunks, and the summary says so.

A tick is compared when the bag holds both its ground truth and its reference (same header stamp);
``ticks_compared`` against ``ticks_flown`` (the ground-truth samples) says how many were.
"""

from __future__ import annotations

import json
from array import array
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: the topics the judge reads
JUDGED = ("/sim/ground_truth", "/nuc/reference", "/nuc/allocation_status", "/sim/plant_status", "/sim/failsafe",
          "/sim/scenario", "/pixhawk/actuator_command", "/sim/power")
#: the topics without which a bag holds no flight to judge
NEEDED = ("/sim/ground_truth", "/nuc/reference", "/sim/plant_status")


class JudgeError(Exception):
    """A bag or run directory that cannot be judged: the message names it and what to give instead (exit 2)."""


@dataclass
class Flight:
    """What the judge keeps of a bag: per-tick numbers in flat arrays, the plant's last status, the failsafe
    changes and the scenario's events. Times are header stamps (ns)."""
    path: Path
    truth_t: array = field(default_factory=lambda: array("q"))
    truth_p: array = field(default_factory=lambda: array("d"))       # x, y, z per tick
    truth_q: array = field(default_factory=lambda: array("d"))       # x, y, z, w per tick
    ref: dict = field(default_factory=dict)                          # stamp -> (p, q) tuples
    efficiency: array = field(default_factory=lambda: array("d"))
    saturated: array = field(default_factory=lambda: array("b"))
    cmd_t: array = field(default_factory=lambda: array("q"))
    cmd_speed: array = field(default_factory=lambda: array("d"))     # 12 per command
    cmd_tilt: array = field(default_factory=lambda: array("d"))      # 6 per command
    power_t: array = field(default_factory=lambda: array("q"))      # /sim/power per tick: stamp,
    power: array = field(default_factory=lambda: array("d"))         # total power W,
    voltage: array = field(default_factory=lambda: array("d"))       # battery voltage V,
    soc: array = field(default_factory=lambda: array("d"))           # state of charge
    energy: tuple | None = None                                      # (stamp, total J, per rotor J) of the last
    status: dict | None = None                                       # the last /sim/plant_status, as a dict
    status_t: int = -1
    failsafe: list = field(default_factory=list)                     # (t ns, state, cause)
    scenario: list = field(default_factory=list)                     # (t ns, index, phase, kind, detail)
    complete: bool = True                                            # the bag was read through its footer
    note: str = ""                                                   # why it was not, and what was lost
    messages: int = 0                                                # messages of the judged topics read
    missing: tuple = ()                                              # NEEDED topics the bag has no channel for

    @property
    def ticks(self) -> int:
        """The number of /sim/ground_truth samples kept, one per stamp (control tick)."""
        return len(self.truth_t)

    def pairs(self):
        """(t s, position, reference position, attitude quaternions xyzw, reference quaternions): the ticks
        with both a ground truth and a reference, in the order of the ground truth."""
        t = np.frombuffer(self.truth_t, np.int64) if len(self.truth_t) else np.zeros(0, np.int64)
        p = np.frombuffer(self.truth_p, float).reshape(-1, 3) if len(self.truth_p) else np.zeros((0, 3))
        q = np.frombuffer(self.truth_q, float).reshape(-1, 4) if len(self.truth_q) else np.zeros((0, 4))
        keep = np.array([int(s) in self.ref for s in t], bool)
        refs = [self.ref[int(s)] for s in t[keep]]
        pref = np.array([r[0] for r in refs], float).reshape(-1, 3)
        qref = np.array([r[1] for r in refs], float).reshape(-1, 4)
        return t[keep] * 1e-9, p[keep], pref, q[keep], qref

    def commands(self):
        """(t s, rotor speeds (N, 12), tilt angles (N, 6)) of the actuator commands, in stamp order."""
        t = np.frombuffer(self.cmd_t, np.int64) if len(self.cmd_t) else np.zeros(0, np.int64)
        order = np.argsort(t, kind="stable")
        speed = np.frombuffer(self.cmd_speed, float).reshape(-1, 12) if len(self.cmd_speed) else np.zeros((0, 12))
        tilt = np.frombuffer(self.cmd_tilt, float).reshape(-1, 6) if len(self.cmd_tilt) else np.zeros((0, 6))
        return t[order] * 1e-9, speed[order], tilt[order]


def read(path) -> Flight:
    """Stream the bag at ``path`` (a run directory, its bag/ directory or the .mcap file) into a
    :class:`Flight`. JudgeError for a path that is not a readable MCAP bag of the ros2 profile."""
    from tiltrotor_ros.bagio.bag import scan
    from tiltrotor_ros.bagio.recording import RecordingError, locate
    from tiltrotor_ros.bagio.wire import Schema, WireError

    try:
        mcap, _ = locate(path)
    except RecordingError as exc:
        raise JudgeError(str(exc)) from None
    flight = Flight(mcap)
    codecs: dict[int, object] = {}
    seen: dict[str, set] = {t: set() for t in JUDGED}
    rejected = [0, ""]

    def on_message(m, channel, schema):
        topic = channel.topic
        if topic not in seen:
            return
        schema_ = codecs.get(channel.id)
        if schema_ is None:
            if schema is None or channel.message_encoding != "cdr" or schema.encoding != "ros2msg":
                raise JudgeError(f"{mcap}: channel {topic} is not ROS 2 CDR with a ros2msg schema; only the bags "
                                 "scripts/run.sh writes (MCAP profile ros2) are judged")
            try:
                schema_ = codecs[channel.id] = Schema(schema.name, schema.data.decode())
            except (WireError, UnicodeDecodeError) as exc:
                raise JudgeError(f"{mcap}: the schema of {topic} ({schema.name}) does not parse: {exc}") from None
        try:
            v = schema_.codec.decode(m.data)
        except WireError as exc:
            rejected[0] += 1
            rejected[1] = rejected[1] or f"{topic}: {exc}"
            return
        stamp = v.header.stamp
        # one message per stamp (bags of versions that re-sent lockstep ticks hold some twice); the plant's last
        # status of a run repeats the stamp of the one before, and counts
        if stamp in seen[topic] and topic != "/sim/plant_status":
            return
        seen[topic].add(stamp)
        flight.messages += 1
        _keep(flight, topic, v, schema_)

    try:
        s = scan(mcap, on_message)
    except ValueError as exc:
        raise JudgeError(f"{exc}; give a run directory of scripts/run.sh, its bag/ directory or the .mcap file") \
            from None
    except OSError as exc:
        raise JudgeError(f"{mcap}: cannot read it ({exc.strerror or exc})") from None
    topics = {c.topic for c in s.channels.values()}
    flight.missing = tuple(t for t in NEEDED if t not in topics)
    notes = []
    if not s.complete or s.lost:
        flight.complete = False
        end = max(s.last_time.values(), default=0) * 1e-9
        notes.append(f"the bag is incomplete ({s.stop or 'damaged chunks'}): judged on the {s.message_count} "
                     f"messages of its complete chunks, up to t = {end:.2f} s"
                     + (f"; {len(s.lost)} chunk(s) lost" if s.lost else ""))
    if rejected[0]:
        notes.append(f"{rejected[0]} message(s) that do not decode were left out (first: {rejected[1]})")
    flight.note = "; ".join(notes)
    return flight


def _keep(f: Flight, topic: str, v, schema) -> None:
    t = v.header.stamp
    if topic == "/sim/ground_truth":
        f.truth_t.append(t)
        f.truth_p.extend(v.pose.pose.position)
        f.truth_q.extend(v.pose.pose.orientation)
    elif topic == "/nuc/reference":
        f.ref[t] = (tuple(v.position.tolist()), tuple(v.orientation.tolist()))
    elif topic == "/nuc/allocation_status":
        f.efficiency.append(v.force_efficiency)
        f.saturated.append(bool(v.rotor_speed_saturated.any() or v.rotor_acceleration_saturated.any()
                                or v.tilt_rate_saturated.any()))
    elif topic == "/pixhawk/actuator_command":
        f.cmd_t.append(t)
        f.cmd_speed.extend(v.rotor_speed)
        f.cmd_tilt.extend(v.tilt_angle)
    elif topic == "/sim/plant_status":
        if t >= f.status_t:
            f.status_t = t
            f.status = {k: getattr(v, k) for k in v._fields if k != "header"}
            f.status["stamp"] = t
            f.status["lockstep"] = v.mode == schema.constants[schema.type_name].get("MODE_LOCKSTEP", 0)
    elif topic == "/sim/power":
        f.power_t.append(t)
        f.power.append(v.power)
        f.voltage.append(v.voltage)
        f.soc.append(v.state_of_charge)
        if f.energy is None or t >= f.energy[0]:
            f.energy = (t, float(v.energy), [float(x) for x in v.rotor_energy])
    elif topic == "/sim/failsafe":
        f.failsafe.append((t, v.state, v.cause))
    elif topic == "/sim/scenario":
        f.scenario.append((t, v.index, v.phase, v.kind, v.detail))


def status_figures(status: dict, wall, duration, plant_exit_code) -> dict:
    """The run's figures from the plant's last status (a dict of PlantStatus's fields, "stamp" in ns and
    "lockstep" whether its mode was lockstep)."""
    sec, nsec = divmod(status["stamp"], 1_000_000_000)
    t_end = sec + nsec * 1e-9
    code = plant_exit_code or 0
    return {"completed": t_end >= duration - 1e-9 and code == 0,
            "plant_exit_code": code, "sim_time_s": t_end, "wall_time_s": wall,
            "real_time_factor": status["real_time_factor"], "commands_accepted": status["commands_accepted"],
            "commands_rejected": status["commands_rejected"], "commands_late": status["commands_late"],
            "commands_missing": status["commands_missing"],
            "ticks_resent": status["ticks_resent"], "failsafe": status["failsafe"],
            # real time only (wall-clock figures): how late the ticks went out against their schedule
            "tick_lag_s": None if status["lockstep"] else {
                "p50": status["tick_lag_p50"], "p99": status["tick_lag_p99"], "max": status["tick_lag_max"]}}


def energy_figures(flight: Flight) -> dict:
    """The flight's electrical figures from its /sim/power messages: energy_j (all motors, from the start to the
    last tick in the bag), mean_power_w (that energy over that time), peak_power_w (the highest tick's mean
    power), rotor_energy_j (per motor) and the battery's state ("battery": charge at the start and the end,
    lowest voltage). None for each when the bag has no /sim/power (recorded before the plant metered power)."""
    if flight.energy is None:
        return {"energy_j": None, "mean_power_w": None, "peak_power_w": None, "rotor_energy_j": None,
                "battery": None}
    t_end, energy, rotors = flight.energy
    order = np.argsort(np.frombuffer(flight.power_t, np.int64), kind="stable")
    soc = np.frombuffer(flight.soc, float)[order]
    return {"energy_j": energy, "mean_power_w": energy / (t_end * 1e-9) if t_end > 0 else None,
            "peak_power_w": float(np.max(np.frombuffer(flight.power, float))), "rotor_energy_j": rotors,
            "battery": {"state_of_charge_start": float(soc[0]), "state_of_charge_end": float(soc[-1]),
                        "voltage_min_v": float(np.min(np.frombuffer(flight.voltage, float)))}}


def summarise(flight: Flight, meta: dict, duration: float, criteria=None, wall=0.0, plant_exit_code=0,
              volume=None):
    """(summary, time series for the plots) of a flight; None for the series when no two ticks were compared.
    ``meta`` goes first into the summary; ``wall`` and ``plant_exit_code`` are facts of the run the bag does
    not hold; ``volume`` the flight volume (default: core/trajectory.flight_volume())."""
    from scipy.spatial.transform import Rotation

    from tiltrotor_ros.core.trajectory import flight_volume
    from tiltrotor_ros.core.verdict import Criteria, failsafe_episodes, judge, outside_volume
    from tiltrotor_ros.sim.metrics import attitude_errors, rmse, tracking_figures

    criteria = criteria or Criteria()
    t, pos, pref, q, qref = flight.pairs()
    judged = {"ticks_compared": len(t), "ticks_flown": flight.ticks, "bag_read_complete": flight.complete,
              "judged_note": flight.note}
    if flight.status is None or len(t) < 2:
        truth_end = flight.truth_t[-1] * 1e-9 if len(flight.truth_t) else 0.0
        return {**meta, "completed": False, **judged, "sim_time_s": truth_end, "wall_time_s": wall,
                "verdict": None, "verdict_reasons": ["nothing was flown to judge"], "failsafe_episodes": []}, None
    R, Rr = Rotation.from_quat(q), Rotation.from_quat(qref)
    e_p, e_R = pos - pref, attitude_errors(Rr, R)
    eff, sat = np.frombuffer(flight.efficiency, float), np.frombuffer(flight.saturated, np.int8)
    summary = {**meta, **status_figures(flight.status, wall, duration, plant_exit_code),
               **tracking_figures(e_p, e_R), **energy_figures(flight),
               "eta_f_mean": float(np.mean(eff)) if eff.size else float("nan"),
               "saturation_fraction": float(np.mean(sat > 0)) if sat.size else float("nan"), **judged}
    tt = np.frombuffer(flight.truth_t, np.int64) * 1e-9
    left = outside_volume(tt.tolist(), np.frombuffer(flight.truth_p, float).reshape(-1, 3),
                          flight_volume() if volume is None else volume)
    changes = sorted(flight.failsafe, key=lambda e: e[0])
    episodes = failsafe_episodes([(s * 1e-9, state, cause) for s, state, cause in changes])
    verdict, reasons = judge(criteria, position_rmse_axis=np.sqrt((e_p ** 2).mean(0)),
                             position_max_error=summary["position_max_error_m"],
                             attitude_rmse_deg=float(np.rad2deg(rmse(e_R))),
                             left_volume=left, failsafe_episodes=episodes, diverged=summary["plant_exit_code"] == 3,
                             completed=summary["completed"])
    summary |= {"verdict": verdict, "verdict_reasons": reasons, "flight_volume_exit": left,
                "failsafe_episodes": episodes,
                **scenario_summary(sorted(flight.scenario, key=lambda e: e[0]), t, e_p, e_R, episodes,
                                   summary["sim_time_s"], criteria)}
    series = {"t": t, "pos": pos, "pref": pref, "e_p": e_p, "e_R": e_R, "R": R, "R_ref": Rr}
    return summary, series


def scenario_summary(events, t, e_p, e_R, episodes, t_end, criteria) -> dict:
    """"scenario" (as loaded, or None) and "scenario_events": per event onset its figures over its window
    (to the next onset or the end: sim/metrics.py event_figures) and its verdict (core/verdict.py judge_event).
    ``events``: (stamp ns, index, phase, kind, detail) in stamp order."""
    from tiltrotor_ros.core.verdict import judge_event
    from tiltrotor_ros.sim.metrics import event_figures

    loaded = next((json.loads(detail) for _, _, phase, _, detail in events if phase == "loaded"), None)
    onsets = [e for e in events if e[2] == "onset"]
    ends = {index: s * 1e-9 for s, index, phase, _, _ in events if phase == "end"}
    rows = []
    for i, (s, index, _, kind, detail) in enumerate(onsets):
        t0 = s * 1e-9
        until = onsets[i + 1][0] * 1e-9 if i + 1 < len(onsets) else t_end + 1e-9
        fig = event_figures(t, e_p, e_R, t0, until, criteria.event_recovery_band)
        failsafe = any(t0 <= ep["start_s"] < until for ep in episodes)
        verdict, reasons = judge_event(criteria, fig, failsafe)
        rows.append({"index": index, "kind": kind, "onset_s": t0, "end_s": ends.get(index),
                     "window_end_s": min(until, t_end), "event": json.loads(detail), **fig,
                     "verdict": verdict, "verdict_reasons": reasons})
    return {"scenario": loaded, "scenario_events": rows}


#: the summary's keys that describe how a run was started (graph/mission.py), kept by a later judging
META = ("trajectory", "trajectory_file", "controller", "seed", "realtime", "singularity_handling", "unwinding",
        "nuc_process", "scenario_file", "viz", "host_role", "peers", "link", "bag")
#: the summary's keys that are facts of the run the bag does not hold (the main job's; kept by a later judging)
FACTS = ("wall_time_s", "plant_exit_code", "stopped")


def judge_run(run_dir, *, bag=None, meta=None, duration=None, params=None, facts=None, plots=True) -> dict:
    """Judge the bag of the run directory ``run_dir`` (scripts/run.sh's: bag/, run.json) and write its
    summary.json and plots; the summary. The main job gives ``meta``, ``duration`` (s of the mission),
    ``params`` (the verdict's criteria and the flight volume) and ``facts`` (FACTS and "bag_complete"); judged
    later, they come from the directory's run.json (its parameter files) and the summary.json it replaces.
    ``bag``: the file to judge (default: the directory's bag/). JudgeError for a directory that holds no run,
    or cannot be written.
    """
    from tiltrotor_ros.runtime.output import write_json

    d = Path(run_dir)
    if not (d / "bag").is_dir():
        raise JudgeError(f"{d}: not a run directory (no bag/ in it); give a directory scripts/run.sh wrote")
    run = _read_json(d / "run.json")
    before = _read_json(d / "summary.json")
    flight = read(d / "bag" if bag is None else bag)
    if flight.missing:
        raise JudgeError(f"{flight.path}: holds no flight to judge: no {', '.join(flight.missing)} in it")
    if meta is None:
        meta = run.get("meta") or {k: before[k] for k in META if k in before}
    if facts is None:
        facts = {k: before.get(k) for k in FACTS}
    if duration is None:
        duration = _duration(d, run, meta)
    if params is None:
        params = _params(run)
    from tiltrotor_ros.core.trajectory import flight_volume
    from tiltrotor_ros.core.verdict import Criteria

    summary, series = summarise(flight, meta, duration, Criteria.from_params(params),
                                wall=facts.get("wall_time_s") or 0.0, plant_exit_code=facts.get("plant_exit_code"),
                                volume=flight_volume(params))
    summary["wall_time_s"] = facts.get("wall_time_s")
    summary["stopped"] = facts.get("stopped")
    if "bag_complete" in facts:
        summary["bag_complete"] = facts["bag_complete"]
    else:                                       # the bag as it is now: finished, with its metadata.yaml
        from tiltrotor_ros.bagio.bag import has_footer

        summary["bag_complete"] = has_footer(flight.path) and (flight.path.parent / "metadata.yaml").is_file()
    try:
        write_json(d / "summary.json", summary)
        if plots and series is not None:
            draw(d, series, flight, f"{meta.get('trajectory', d.name)} ({meta.get('controller', '?')})")
    except OSError as exc:
        raise JudgeError(f"{d}: cannot write its summary or plots ({exc.strerror or exc}); judge a copy in a "
                         "writable directory") from None
    return summary


def _read_json(f: Path) -> dict:
    if not f.is_file():
        return {}
    try:
        data = json.loads(f.read_text())
    except (OSError, ValueError) as exc:
        raise JudgeError(f"{f}: not readable JSON ({exc}); remove it or restore the run's copy") from None
    return data if isinstance(data, dict) else {}


def _duration(d: Path, run: dict, meta: dict) -> float:
    """The mission's length (s): run.json's, else its trajectory file's."""
    if "duration_s" in run:
        return float(run["duration_s"])
    from tiltrotor_ros.core.trajectory import load_trajectory

    file = meta.get("trajectory_file") or next(
        (a.split(":=", 1)[1] for a in run.get("nodes", {}).get("trajectory", []) if a.startswith("trajectory.file:=")),
        None)
    # where it was flown, else a copy beside the run directory's run.json, else the library's of its name
    candidates = [Path(file), d / Path(file).name] if file else []
    if meta.get("trajectory"):
        from tiltrotor_ros.core.params import params_dir

        candidates.append(params_dir() / "trajectories" / f"{meta['trajectory']}.yaml")
    found = next((c for c in candidates if c.is_file()), None)
    if found is None:
        raise JudgeError(f"{d}: how long its mission was is unknown (run.json has no duration_s and the trajectory "
                         f"file {file or '(none named)'} is not there, nor beside run.json); copy the waypoint file "
                         "into the run directory")
    return load_trajectory(found).duration


def _params(run: dict):
    """The run's parameters: the defaults and its --params-file arguments, as run.json keeps them."""
    from tiltrotor_ros.core import params as P

    args = run.get("node_args", [])
    files = [args[i + 1] for i, a in enumerate(args[:-1]) if a == "--params-file"]
    return P.load(extra_files=[f for f in files if Path(f).is_file()])


def aligned_quaternions(q_ref, q):
    """The reference's quaternions (N, 4, xyzw) made continuous in time (each the sign nearer the one
    before), and the flown ones given the sign nearer their reference: q and -q are one attitude, so
    equal attitudes draw equal curves, through a flip too."""
    q_ref, q = np.array(q_ref, float), np.array(q, float)
    if len(q_ref):
        flips = np.einsum("ij,ij->i", q_ref[1:], q_ref[:-1]) < 0
        sign = np.concatenate([[1.0], np.where(np.cumsum(flips) % 2, -1.0, 1.0)])
        q_ref *= sign[:, None]
        q *= np.where(np.einsum("ij,ij->i", q, q_ref) < 0, -1.0, 1.0)[:, None]
    return q_ref, q


def draw(out: Path, series, flight: Flight, title: str) -> None:
    """tracking.png (position and attitude, flown and reference), errors.png (per-axis boxplots),
    actuators.png (the commands) and, when the bag has /sim/power, power.png of a judged flight."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = series["t"]
    fig, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    for i, c in enumerate("xyz"):
        ax[0].plot(t, series["pos"][:, i], label=c)
        ax[0].plot(t, series["pref"][:, i], "k--", lw=0.8)
    q_ref, q = aligned_quaternions(series["R_ref"].as_quat(), series["R"].as_quat())
    for i, c in enumerate("xyzw"):
        ax[1].plot(t, q[:, i], label=f"q{c}")
        ax[1].plot(t, q_ref[:, i], "k--", lw=0.8)
    ax[2].plot(t, np.rad2deg(np.linalg.norm(series["e_R"], axis=1)), "C3", lw=0.8)
    ax[0].set_ylabel("position [m]")
    ax[1].set_ylabel("attitude quaternion")
    ax[2].set_ylabel("attitude error [deg]")
    ax[2].set_xlabel("t [s]")
    ax[0].legend(loc="upper right")
    ax[1].legend(loc="best", ncol=4)
    ax[0].set_title(f"{title}: ground truth (solid) and reference (dashed)")
    fig.tight_layout()
    fig.savefig(out / "tracking.png", dpi=100)
    plt.close(fig)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].boxplot([series["e_p"][:, i] * 1e2 for i in range(3)], tick_labels=["x", "y", "z"])
    ax[0].set_ylabel("position error [cm]")
    ax[1].boxplot([np.rad2deg(series["e_R"][:, i]) for i in range(3)], tick_labels=["x", "y", "z"])
    ax[1].set_ylabel("attitude error [deg]")
    fig.suptitle(f"{title}: tracking errors per axis")
    fig.tight_layout()
    fig.savefig(out / "errors.png", dpi=100)
    plt.close(fig)
    tc, speed, tilt = flight.commands()
    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    ax[0].plot(tc, speed, lw=0.8)
    ax[0].set_ylabel("rotor speed commands [rad/s]")
    ax[1].plot(tc, np.rad2deg(tilt), lw=0.8)
    ax[1].set_ylabel("tilt angle commands [deg]")
    ax[1].set_xlabel("t [s]")
    ax[0].set_title(f"{title}: actuator commands (rotors 1-12, arms 1-6)")
    fig.tight_layout()
    fig.savefig(out / "actuators.png", dpi=100)
    plt.close(fig)
    if len(flight.power_t):
        draw_power(out, flight, title)


def draw_power(out: Path, flight: Flight, title: str) -> None:
    """power.png: the motors' electrical power, the battery's voltage and its state of charge over time."""
    import matplotlib.pyplot as plt

    order = np.argsort(np.frombuffer(flight.power_t, np.int64), kind="stable")
    t = np.frombuffer(flight.power_t, np.int64)[order] * 1e-9
    fig, ax = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    ax[0].plot(t, np.frombuffer(flight.power, float)[order], lw=0.8)
    ax[0].set_ylabel("electrical power [W]")
    ax[1].plot(t, np.frombuffer(flight.voltage, float)[order], "C1", lw=0.8)
    ax[1].set_ylabel("battery voltage [V]")
    ax[2].plot(t, 100.0 * np.frombuffer(flight.soc, float)[order], "C2", lw=0.8)
    ax[2].set_ylabel("state of charge [%]")
    ax[2].set_xlabel("t [s]")
    energy = f", {flight.energy[1] / 1e3:.3f} kJ" if flight.energy else ""
    ax[0].set_title(f"{title}: the motors' power and the battery{energy}")
    fig.tight_layout()
    fig.savefig(out / "power.png", dpi=100)
    plt.close(fig)
