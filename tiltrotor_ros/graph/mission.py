"""The main job as a library: the mission's graph (the plant, the recorder, the NUC nodes; graph_args),
flying it (fly_mission, through graph/run.py), and what it gives back: summary.json with the verdict and the
scenario's events (summarise), the plots and the closing lines (report). tools/mission.py is its command
line (scripts/run.sh); experiments and benchmarks fly it too."""

from __future__ import annotations

import datetime
import signal
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from tiltrotor_ros.graph.compose import NUC_NODES
from tiltrotor_ros.graph.hosts import NUC_LISTENER
from tiltrotor_ros.graph.run import listener_readers
from tiltrotor_ros.output import write_json

ROOT = Path(__file__).resolve().parents[2]
#: exit code of a run whose flight was lost (summary.json "verdict": "lost"); 0 tracked or degraded (and
#: completed), 1 did not complete for another reason (a node died, the graph stalled), 2 bad input
EXIT_LOST = 4
#: the layouts of the NUC side offered (graph/compose.py NUC_NODES: in one process, or each in its own)
NUC_PROCESS = ("one", "per-node")
#: what the main job's run listener takes besides the plant's status and ground truth (graph/run.py)
LISTENED = ("/nuc/reference", "/nuc/allocation_status", "/pixhawk/actuator_command", "/sim/failsafe", "/sim/scenario")


def _fmt(v) -> str:
    return "[" + ",".join(f"{float(x):.6f}" for x in v) + "]"


def _stamp(m):
    return m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec


def _xyz(v):
    return [v.x, v.y, v.z]


def _xyzw(q):
    return [q.x, q.y, q.z, q.w]


def summarise(msgs, wall, duration, meta, criteria=None):
    from tiltrotor_ros.core.trajectory import FLIGHT_VOLUME
    from tiltrotor_ros.core.verdict import Criteria, failsafe_episodes, judge, outside_volume
    from tiltrotor_ros.graph.run import plant_figures
    from tiltrotor_ros.sim.metrics import attitude_errors, rmse, tracking_figures

    import warnings

    warnings.filterwarnings("ignore", message="Gimbal lock detected")   # roll-pitch-yaw for the plot only
    ref = {_stamp(m): m for m in msgs["/nuc/reference"]}
    pairs = [(m, ref[_stamp(m)]) for m in msgs["/sim/ground_truth"] if _stamp(m) in ref]
    t = np.array([_stamp(m) * 1e-9 for m, _ in pairs])
    pos = np.array([_xyz(m.pose.pose.position) for m, _ in pairs])
    pref = np.array([_xyz(r.position) for _, r in pairs])
    R = Rotation.from_quat([_xyzw(m.pose.pose.orientation) for m, _ in pairs])
    Rr = Rotation.from_quat([_xyzw(r.orientation) for _, r in pairs])
    e_p, e_R = pos - pref, attitude_errors(Rr, R)
    alloc = msgs["/nuc/allocation_status"]
    sat = [any(a.rotor_speed_saturated) or any(a.rotor_acceleration_saturated) or any(a.tilt_rate_saturated)
           for a in alloc]
    summary = {**meta, **plant_figures(msgs, wall, duration), **tracking_figures(e_p, e_R),
               "eta_f_mean": float(np.mean([a.force_efficiency for a in alloc])) if alloc else float("nan"),
               "saturation_fraction": float(np.mean(sat)) if sat else float("nan"),
               "ticks_compared": len(pairs)}
    truth = msgs["/sim/ground_truth"]
    left = outside_volume([_stamp(m) * 1e-9 for m in truth],
                          [[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] for m in truth],
                          FLIGHT_VOLUME)
    episodes = failsafe_episodes([(_stamp(m) * 1e-9, m.state, m.cause) for m in msgs["/sim/failsafe"]])
    verdict, reasons = judge(criteria or Criteria(), position_rmse_axis=np.sqrt((e_p ** 2).mean(0)),
                             position_max_error=summary["position_max_error_m"],
                             attitude_rmse_deg=float(np.rad2deg(rmse(e_R))),
                             left_volume=left, failsafe_episodes=episodes, diverged=summary["plant_exit_code"] == 3,
                             completed=summary["completed"])
    summary |= {"verdict": verdict, "verdict_reasons": reasons, "flight_volume_exit": left,
                "failsafe_episodes": episodes,
                **scenario_summary(msgs.get("/sim/scenario", []), t, e_p, e_R, episodes, summary["sim_time_s"],
                                   criteria or Criteria())}
    series = {"t": t, "pos": pos, "pref": pref, "e_p": e_p, "e_R": e_R, "rpy": R.as_euler("xyz"),
              "rpy_ref": Rr.as_euler("xyz")}
    return summary, series


#: the topics summarise reads
SUMMARY_TOPICS = ("/sim/ground_truth", "/nuc/reference", "/nuc/allocation_status", "/sim/plant_status",
                  "/sim/failsafe", "/sim/scenario")


def read_flight(d, extra=(), warn_as="experiments"):
    """(messages by topic, summarise's time series) of the bag of a run directory ``d``: the topics summarise
    reads and ``extra``, one message per stamp (Recording.decoded). None if the bag cannot be read or holds
    no flight (no ground truth, reference or plant status)."""
    from tiltrotor_ros.recording import RecordingError, load

    try:
        rec = load(d, warn_as=warn_as)
    except RecordingError:
        return None
    msgs = rec.decoded(SUMMARY_TOPICS + tuple(t for t in extra if t not in SUMMARY_TOPICS))
    if not msgs["/sim/ground_truth"] or not msgs["/nuc/reference"] or not msgs["/sim/plant_status"]:
        return None
    return msgs, summarise(msgs, 0.0, 0.0, {})[1]


def scenario_summary(messages, t, e_p, e_R, episodes, t_end, criteria) -> dict:
    """"scenario" (as loaded, or None) and "scenario_events": per event onset its figures over its window
    (to the next onset or the end: sim/metrics.py event_figures) and its verdict (core/verdict.py judge_event)."""
    import json

    from tiltrotor_ros.core.verdict import judge_event
    from tiltrotor_ros.sim.metrics import event_figures

    loaded = next((json.loads(m.detail) for m in messages if m.phase == "loaded"), None)
    onsets = [m for m in messages if m.phase == "onset"]
    ends = {m.index: _stamp(m) * 1e-9 for m in messages if m.phase == "end"}
    rows = []
    for i, m in enumerate(onsets):
        t0 = _stamp(m) * 1e-9
        until = _stamp(onsets[i + 1]) * 1e-9 if i + 1 < len(onsets) else t_end + 1e-9
        fig = event_figures(t, e_p, e_R, t0, until, criteria.event_recovery_band)
        failsafe = any(t0 <= ep["start_s"] < until for ep in episodes)
        verdict, reasons = judge_event(criteria, fig, failsafe)
        rows.append({"index": m.index, "kind": m.kind, "onset_s": t0, "end_s": ends.get(m.index),
                     "window_end_s": min(until, t_end), "event": json.loads(m.detail), **fig,
                     "verdict": verdict, "verdict_reasons": reasons})
    return {"scenario": loaded, "scenario_events": rows}


def plot(out: Path, series, msgs, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = series["t"]
    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for i, c in enumerate("xyz"):
        ax[0].plot(t, series["pos"][:, i], label=c)
        ax[0].plot(t, series["pref"][:, i], "k--", lw=0.8)
        ax[1].plot(t, np.rad2deg(np.unwrap(series["rpy"][:, i])), label="rpy"[i])
        ax[1].plot(t, np.rad2deg(np.unwrap(series["rpy_ref"][:, i])), "k--", lw=0.8)
    ax[0].set_ylabel("position [m]")
    ax[1].set_ylabel("attitude (roll, pitch, yaw) [deg]")
    ax[1].set_xlabel("t [s]")
    ax[0].legend(loc="upper right")
    ax[1].legend(loc="upper right")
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
    cmd = msgs["/pixhawk/actuator_command"]
    tc = np.array([_stamp(m) * 1e-9 for m in cmd])
    fig, ax = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    ax[0].plot(tc, np.array([m.rotor_speed for m in cmd]), lw=0.8)
    ax[0].set_ylabel("rotor speed commands [rad/s]")
    ax[1].plot(tc, np.rad2deg(np.array([m.tilt_angle for m in cmd])), lw=0.8)
    ax[1].set_ylabel("tilt angle commands [deg]")
    ax[1].set_xlabel("t [s]")
    ax[0].set_title(f"{title}: actuator commands (rotors 1-12, arms 1-6)")
    fig.tight_layout()
    fig.savefig(out / "actuators.png", dpi=100)
    plt.close(fig)


def graph_args(traj, path, out: Path, controller="lqri", seed=0, realtime=False, singularity=True, unwinding=True,
               params_files=(), scenario: Path | None = None, viz=True):
    """(arguments for every node, {node: its own arguments}) of the main job's graph: the plant starts at
    the trajectory's first pose, with the events of the ``scenario`` file if one is given; every publisher
    waits for the recorder (start-up handshake). ``viz``: with the visualisation node (nodes/viz.py)."""
    from tiltrotor_ros.nodes.topics import TOPICS, VIZ_TOPICS

    r0 = traj.sample(traj.times[0])
    rpy0 = Rotation.from_matrix(r0.R).as_euler("xyz", degrees=True)
    common = [a for f in params_files for a in ("--params-file", str(Path(f).resolve()))]
    # every publisher (the plant's too) waits until the recorder's subscription is matched: nothing is lost
    peers = ["plant", *NUC_NODES, *(["viz"] if viz else [])]
    common += ["-p", "graph.await_readers:=recorder", "-p", "graph.peers:=" + ",".join(peers)]
    common += ["-p", f"sim.seed:={seed}", "-p", f"sim.initial.position:={_fmt(r0.p)}",
               "-p", f"sim.initial.rpy_deg:={_fmt(rpy0)}", "-p", f"sim.lockstep:={'false' if realtime else 'true'}"]
    if scenario is not None:
        common += ["-p", f"sim.scenario:={Path(scenario).resolve()}"]
    # the recorder is ready once its subscription has matched every publisher of every topic of the graph
    topics = [t for k, t in TOPICS.items() if viz or k not in VIZ_TOPICS]
    nodes = {"recorder": ["-p", f"recorder.output:={out / 'bag'}", "-p", "recorder.wait_for:=" + ",".join(topics)],
             "estimator": [],
             "controller": ["-p", f"controller.type:={controller}", "-p", "controller.wait_for_reference:=true"],
             "allocator": ["-p", f"allocation.singularity_bias:={'true' if singularity else 'false'}",
                           "-p", f"allocation.unwinding:={'true' if unwinding else 'false'}"],
             "trajectory": ["-p", f"trajectory.file:={path}"]}
    if viz:
        nodes["viz"] = []
    return common, nodes


def prepare(trajectory: str, params_files, scenario):
    """(params, trajectory path, trajectory, scenario path or None), each validated before anything starts
    (ParameterError naming the file, the waypoint or event and the problem)."""
    from tiltrotor_ros.core import params as P
    from tiltrotor_ros.core.trajectory import check_feasible, load_trajectory
    from tiltrotor_ros.core.vehicle import Vehicle
    from tiltrotor_ros.nodes.trajectory import resolve

    params = P.load(extra_files=params_files)
    path = resolve(trajectory)
    traj = load_trajectory(path)
    check_feasible(traj, Vehicle.from_params(params), params["trajectory.max_rotor_speed_fraction"])
    scenario_path = None
    if scenario:
        from tiltrotor_ros.sim import scenario as S

        scenario_path = S.resolve(scenario)
        S.load_scenario(scenario_path)
    return params, path, traj, scenario_path


def fly_mission(trajectory: str, controller="lqri", *, seed=0, out: Path | None = None, realtime=False,
                singularity=True, unwinding=True, params_files=(), progress=True, nuc_process="one",
                scenario: str | None = None, viz=True, host_role="all", peers=(), peer_timeout=60.0,
                link: dict | None = None) -> dict:
    """Fly one mission with the whole graph; the summary (also written to out/summary.json).
    ``scenario``: a name of params/scenarios/ or a scenario file (sim/scenario.py), validated first.
    ``nuc_process``: "one" runs the NUC nodes (estimator, controller, allocator, trajectory publisher) in
    one process (graph/compose.py), "per-node" each in its own; the plant and the recorder always have
    their own. ``viz``: with the visualisation node (/tf, /tf_static, /viz/vehicle, /viz/path).
    ``host_role`` "world": only the world side runs here, the NUC nodes on the host of ``peers``
    (graph/hosts.py: the environment must be set by hosts.enter_role first); ``link``, the link profile
    between the two (graph/link.py), goes into the summary."""
    if nuc_process not in NUC_PROCESS:
        raise ValueError(f"nuc_process {nuc_process!r}: one of {', '.join(NUC_PROCESS)}")
    if host_role not in ("all", "world"):
        raise ValueError(f"host_role {host_role!r}: fly_mission runs all or the world side (serve_nuc: the NUC side)")
    from tiltrotor_ros.graph.processes import Interruptions

    params, path, traj, scenario_path = prepare(trajectory, params_files, scenario)
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    out = Path(out) if out else ROOT / "bags" / f"{stamp}_{path.stem}_{controller}"
    if (out / "bag").exists():
        raise FileExistsError(f"{out / 'bag'} exists; choose another --out (nothing was overwritten)")
    hosts = {"role": host_role, "peers": list(peers), "peer_timeout": peer_timeout, "link": link}
    # from here on a SIGINT / SIGTERM stops the graph in order (or, before it starts, right away), and no
    # later one can cut the bag or the summary short (Interruptions)
    with Interruptions("run") as intr:
        return _fly(intr, out, traj, path, params, controller, seed, realtime, singularity, unwinding, params_files,
                    nuc_process, progress, scenario_path, viz, hosts)


def serve_nuc_side(trajectory: str, controller="lqri", *, seed=0, realtime=False, singularity=True, unwinding=True,
                   params_files=(), progress=True, nuc_process="one", scenario: str | None = None, peers=(),
                   peer_timeout=60.0, viz=True) -> dict:
    """The NUC side of a mission whose world side runs on the host of ``peers`` (graph/hosts.py): the same
    validated arguments as fly_mission (so both sides fly the same mission), the NUC nodes only, until the
    world's plant has gone. ``viz`` must be the world side's: with it the NUC nodes also wait for the
    visualisation node's subscriptions before they announce themselves."""
    from tiltrotor_ros.graph.hosts import serve_nuc

    params, path, traj, scenario_path = prepare(trajectory, params_files, scenario)
    common, nodes = graph_args(traj, path, Path("on-the-world-host"), controller, seed, realtime, singularity,
                               unwinding, params_files, scenario_path, viz)
    # the NUC's publishers also wait for the world host's run listener (summary.json is made from what it hears)
    common += ["-p", "graph.await_topic_readers:=" + listener_readers(LISTENED)]
    return serve_nuc(traj.duration, common, nodes, list(peers), peer_timeout=peer_timeout,
                     compose=nuc_process == "one", progress=progress)


def _fly(intr, out, traj, path, params, controller, seed, realtime, singularity, unwinding, params_files,
         nuc_process, progress, scenario, viz, hosts) -> dict:
    from tiltrotor_msgs.msg import ActuatorCommand, AllocationStatus, FailsafeEvent, FullStateReference, ScenarioEvent
    from tiltrotor_ros.core.verdict import Criteria
    from tiltrotor_ros.errors import ParameterError
    from tiltrotor_ros.graph.processes import GraphStopped
    from tiltrotor_ros.graph.run import run_graph

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"--out {out}: cannot create the run directory ({exc.strerror}); choose a writable "
                             "directory") from None
    common, nodes = graph_args(traj, path, out, controller, seed, realtime, singularity, unwinding, params_files,
                               scenario, viz)
    # how every node was started, for a replay of the NUC side with the same parameters (graph/replay.py)
    write_json(out / "run.json", {"node_args": common, "nodes": nodes, "nuc_process": nuc_process})
    types = {"/nuc/reference": FullStateReference, "/nuc/allocation_status": AllocationStatus,
             "/pixhawk/actuator_command": ActuatorCommand, "/sim/failsafe": FailsafeEvent,
             "/sim/scenario": ScenarioEvent}
    topics = {t: types[t] for t in LISTENED}

    def label(msgs):
        ref = {_stamp(m): m for m in msgs["/nuc/reference"][-50:]}
        for m in reversed(msgs["/sim/ground_truth"][-50:]):
            r = ref.get(_stamp(m))
            if r is not None:
                p = m.pose.pose.position
                e = np.linalg.norm([p.x - r.position.x, p.y - r.position.y, p.z - r.position.z])
                return f", tracking error {e * 1e3:.1f} mm"
        return ""

    meta = {"trajectory": path.stem, "trajectory_file": str(path), "controller": controller, "seed": seed,
            "realtime": realtime, "singularity_handling": singularity, "unwinding": unwinding,
            "nuc_process": nuc_process, "scenario_file": str(scenario) if scenario else None, "viz": viz,
            "host_role": hosts["role"], "peers": hosts["peers"], "link": hosts["link"],
            "bag": str(Path("bag") / "bag.mcap")}
    stop = None
    try:
        world = hosts["role"] == "world"        # the NUC nodes run on the other host (graph/hosts.py)
        local = {n: a for n, a in nodes.items() if not (world and n in NUC_NODES)}
        msgs, wall = run_graph(traj.duration, local, node_args=common, topics=topics, progress=progress,
                               min_subscribers=3, label=label, interruptions=intr,  # estimator, recorder, us
                               compose=NUC_NODES if nuc_process == "one" and not world else (),
                               remote=(*NUC_NODES, NUC_LISTENER) if world else (),
                               remote_readers={"/clock": [NUC_LISTENER]} if world else None,
                               peer_timeout=hosts["peer_timeout"], peers=",".join(hosts["peers"]))
    except GraphStopped as exc:
        stop, msgs, wall = exc, exc.msgs, exc.wall
    bag = bag_state(out / "bag", stop)
    refs = {_stamp(m) for m in msgs.get("/nuc/reference", [])}
    compared = sum(_stamp(m) in refs for m in msgs.get("/sim/ground_truth", []))
    if msgs.get("/sim/plant_status") and compared > 1:
        summary, series = summarise(msgs, wall, traj.duration, meta, Criteria.from_params(params))
    else:
        truth = msgs.get("/sim/ground_truth", [])
        summary, series = {**meta, "completed": False, "ticks_compared": compared,
                           "sim_time_s": _stamp(truth[-1]) * 1e-9 if truth else 0.0, "wall_time_s": wall,
                           "verdict": None, "verdict_reasons": ["nothing was flown to judge"],
                           "failsafe_episodes": []}, None
    summary["stopped"] = None if stop is None else {
        "kind": stop.kind, "reason": str(stop), "node": stop.node, "exit_code": stop.exit_code,
        "signal": signal.Signals(stop.signum).name if stop.signum else None,
        "node_exit_codes": stop.exit_codes, "nodes_killed": stop.killed}
    summary["bag_complete"] = bag["complete"]
    write_json(out / "summary.json", summary)
    if series is not None and len(series["t"]) > 1:
        plot(out, series, msgs, f"{path.stem} ({controller})")
    summary["out"] = str(out)
    summary["bag_note"] = bag["note"]
    summary["exit_code"] = _exit_code(summary, stop)
    return summary


def bag_state(bag_dir: Path, stop=None) -> dict:
    """Whether the run's bag was finished (footer, summary, metadata.yaml) and, if not, what to do."""
    from tiltrotor_ros.bag import has_footer

    mcap = bag_dir / "bag.mcap"
    if not mcap.exists():
        return {"complete": False, "note": f"no bag was written ({mcap} does not exist: the run stopped before "
                                           "the recorder opened it)"}
    complete = has_footer(mcap) and (bag_dir / "metadata.yaml").exists()
    if complete:
        return {"complete": True, "note": ""}
    if mcap.stat().st_size == 0:
        return {"complete": False, "note": f"{mcap} is empty: the recorder was stopped before it wrote anything "
                                           "(nothing was recorded)"}
    if stop is not None and "recorder" in stop.killed:
        why = "the recorder did not stop when asked and had to be killed"
    elif stop is not None and stop.node == "recorder":
        code = stop.exit_code
        why = f"the recorder was killed by {signal.Signals(-code).name}" if code and code < 0 else \
            f"the recorder exited with {code}"
    else:
        why = "the recorder did not finish it"
    return {"complete": False, "note": f"the bag is not finished ({why}): scripts/bag.sh repair {bag_dir} "
                                       "rewrites it into a complete one, losing no message that reached the file"}


def _exit_code(summary: dict, stop) -> int:
    """130 / 143 interrupted by SIGINT / SIGTERM; 1 a node died or the graph stalled; 4 lost; 1 did not
    complete otherwise; 0 completed, tracked or degraded."""
    from tiltrotor_ros.graph.processes import exit_code

    if stop is not None:
        return exit_code(stop)
    if summary["verdict"] == "lost":
        return EXIT_LOST
    return 0 if summary["completed"] else 1


def report(s: dict) -> str:
    """The closing lines of a run: what was flown, the bag, and last the verdict (or why it stopped)."""
    lines = []
    if s["verdict"] is not None:
        lines.append(
            f"{'done' if s['completed'] else 'stopped early'}: {s['trajectory']} with {s['controller']}: "
            f"{s['sim_time_s']:.2f} s sim in {s['wall_time_s']:.1f} s (RTF {s['real_time_factor']:.2f}); position "
            f"RMSE {np.linalg.norm(list(s['position_rmse_m'].values())) * 1e3:.1f} mm, max "
            f"{s['position_max_error_m'] * 1e3:.1f} mm; attitude max "
            f"{np.rad2deg(s['attitude_max_error_rad']):.2f} deg; "
            f"eta_f {s['eta_f_mean']:.3f}; output in {s['out']}")
    else:
        lines.append(f"nothing was flown; output in {s['out']}")
    for e in s.get("scenario_events", []):
        rec = e["recovery_time_s"]
        peak = e["peak_position_error_m"]
        lines.append(f"event {e['index']} {e['kind']} at {e['onset_s']:.2f} s: "
                     + ("no tick after it" if peak is None else
                        f"peak {peak * 1e3:.1f} mm / {e['peak_attitude_error_deg']:.1f} deg, "
                        + ("never left 2 cm" if rec == 0.0 else "not back within 2 cm" if rec is None
                           else f"back within 2 cm after {rec:.2f} s"))
                     + f": {e['verdict'].upper()}" + (f" ({'; '.join(e['verdict_reasons'])})" if e['verdict_reasons']
                                                       else ""))
    if s["bag_note"]:
        lines.append(f"bag: {s['bag_note']}")
    why = "; ".join(s["verdict_reasons"])
    verdict = (s["verdict"] or "not judged").upper() + (f": {why}" if why else ": within every bound of "
                                                                               "params/verdict.yaml")
    if s["stopped"]:
        lines.append(f"flown until then: {verdict}")
        lines.append(f"STOPPED: {s['stopped']['reason']} (exit {s['exit_code']}); summary.json says "
                     f"completed: false")
    else:
        lines.append(verdict)
    return "\n".join(lines)
