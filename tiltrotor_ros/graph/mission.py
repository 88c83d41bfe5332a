"""The main job as a library: the mission (MissionSpec: validated once, its graph's nodes and their arguments),
flying it (fly_mission, through graph/run.py; outside nodes in place of built-in ones: docs/contract.md), and
what it gives back: summary.json with the verdict and the scenario's events (summarise), the plots and the
closing lines (report). tools/mission.py is its command line (scripts/run.sh); campaigns, experiments and
benchmarks fly it too."""

from __future__ import annotations

import datetime
import signal
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tiltrotor_ros.graph.compose import NUC_NODES, VEHICLE_NUC_NODES
from tiltrotor_ros.graph.hosts import NUC_LISTENER
from tiltrotor_ros.graph.run import RECORDER_FEEDS_VIZ
from tiltrotor_ros.runtime.output import write_json

if TYPE_CHECKING:
    from tiltrotor_ros.core.params import Params
    from tiltrotor_ros.core.trajectory import Trajectory

ROOT = Path(__file__).resolve().parents[2]
#: exit code of a run whose flight was lost (summary.json "verdict": "lost"); 0 tracked or degraded (and
#: completed), 1 did not complete for another reason (a node died, the graph stalled), 2 bad input
EXIT_LOST = 4
#: the layouts of the NUC side offered (graph/compose.py NUC_NODES: in one process, or each in its own)
NUC_PROCESS = ("one", "per-node")


#: the vehicles a mission can fly (scripts/run.sh --vehicle): {name: the parameter file that makes the graph fly it
#: (params/, loaded before the user's --params-file), None for the default one}
VEHICLES = {"omav": None, "fasthex": Path("fasthex") / "vehicle.yaml"}


def composed(nuc_process: str, viz: bool, realtime: bool = False, vehicle: str = "omav") -> tuple[str, ...]:
    """The nodes that run in the NUC process in layout ``nuc_process`` (graph/run.py run_graph ``compose``):
    "one", the NUC nodes with the recorder (which records what they publish and take from the process, as a
    bag is recorded on the vehicle's computer) and the visualisation (fed by the recorder); "per-node", none.
    In real time the recorder and the visualisation run in a process of their own (nodes/recorder.py --viz):
    the bag's chunks, its flushes and the frames then never stand between a tick's inputs and its command
    (in the NUC process they made late and missing commands on this machine; docs/benchmarks.md)."""
    if nuc_process != "one":
        return ()
    nuc = VEHICLE_NUC_NODES[vehicle]
    if realtime:
        return nuc
    return (*nuc, "recorder", *(("viz",) if viz else ()))


def min_subscribers(compose) -> int:
    """The plant's sim.lockstep_min_subscribers: /pixhawk/imu's subscribers, the estimator and the recorder
    (none of its own with the recorder and the estimator in the NUC process: it records the estimator's takes)."""
    return 1 if "recorder" in compose and "estimator" in compose else 2


def _fmt(v) -> str:
    return "[" + ",".join(f"{float(x):.6f}" for x in v) + "]"


#: the topics read_flight decodes besides its ``extra``
SUMMARY_TOPICS = ("/sim/ground_truth", "/nuc/reference", "/nuc/allocation_status", "/sim/plant_status",
                  "/sim/failsafe", "/sim/scenario")


def read_flight(d, extra=(), warn_as="experiments"):
    """(messages by topic, the judge's time series) of the bag of a run directory ``d``: the topics
    SUMMARY_TOPICS and ``extra`` as rclpy messages, one per stamp (Recording.decoded), and the series the
    plots draw (graph/judge.py summarise). None if the bag cannot be read or holds no flight."""
    from tiltrotor_ros.graph.judge import JudgeError, read, summarise
    from tiltrotor_ros.bagio.recording import RecordingError, load

    try:
        rec = load(d, warn_as=warn_as)
        flight = read(d)
    except (RecordingError, JudgeError):
        return None
    msgs = rec.decoded(SUMMARY_TOPICS + tuple(t for t in extra if t not in SUMMARY_TOPICS))
    series = summarise(flight, {}, 0.0)[1]
    if series is None or not msgs["/sim/plant_status"]:
        return None
    return msgs, series


#: the roles a command of the user's can take in place of the built-in node (scripts/run.sh --node ROLE=COMMAND;
#: docs/contract.md): the NUC nodes
ROLES = NUC_NODES
#: what summary.json calls a controller flown by an outside command when no --controller name is given
OUTSIDE = "outside"


@dataclass(frozen=True)
class MissionSpec:
    """One mission, validated once (:meth:`build`) and passed whole to the graph: the trajectory (loaded and
    checked), the parameters (defaults and ``params_files``, validated), the scenario file, the controller (a
    registered one, or the name of the outside controller), the seed, the flags, the NUC side's process layout
    and the ``outside`` nodes: (role, command) pairs whose commands run in place of those built-in nodes; the
    ``vehicle`` (VEHICLES: the OMAV, or the FAST-Hex flown by its regulator: sim/fasthex.py)."""

    trajectory: Trajectory
    trajectory_file: Path
    params: Params
    controller: str = "lqri"
    seed: int = 0
    realtime: bool = False
    singularity: bool = True
    unwinding: bool = True
    params_files: tuple = ()
    scenario: Path | None = None
    viz: bool = True
    nuc_process: str = "one"
    outside: tuple = ()
    vehicle: str = "omav"

    @classmethod
    def build(cls, trajectory: str, controller: str | None = None, *, seed=0, realtime=False, singularity=True,
              unwinding=True, params_files=(), scenario: str | None = None, viz=True, nuc_process="one",
              nodes=None, vehicle: str = "omav") -> "MissionSpec":
        """The mission of these options, each checked before anything starts (ParameterError naming the option,
        file, waypoint or event and the problem). ``trajectory``: a name of params/trajectories/ or a waypoint
        file; ``scenario``: a name of params/scenarios/ or a scenario file; ``nodes``: {role: command} (a string,
        split as a shell would, or a list), each command run in place of that built-in node of ROLES; with an
        outside controller ``controller`` is its name (default "outside"), else a registered controller.
        ``vehicle``: one of VEHICLES; the FAST-Hex's file comes before ``params_files``, it flies with its regulator
        and without the visualisation (which draws the OMAV)."""
        from tiltrotor_ros import controllers
        from tiltrotor_ros.core.params import params_dir
        from tiltrotor_ros.runtime.errors import ParameterError

        if nuc_process not in NUC_PROCESS:
            raise ParameterError(f"--nuc-process {nuc_process!r}: one of {', '.join(NUC_PROCESS)}")
        if vehicle not in VEHICLES:
            raise ParameterError(f"--vehicle {vehicle!r}: no such vehicle; one of {', '.join(VEHICLES)}")
        outside = outside_nodes(nodes or {})
        if vehicle != "omav":
            roles = {"controller", "allocator"} & set(dict(outside))
            if roles:
                raise ParameterError(f"--node {sorted(roles)[0]}=...: the {vehicle} flies with its regulator, which "
                                     "is its controller and allocation in one; give --node estimator= or trajectory=")
            if controller not in (None, "regulator"):
                raise ParameterError(f"--controller {controller}: the {vehicle} flies with its regulator "
                                     "(core/regulator.py); leave --controller out")
            if scenario:
                raise ParameterError(f"--scenario {scenario}: scenarios are not offered for the {vehicle}")
            params_files = (params_dir() / VEHICLES[vehicle], *params_files)
            params, path, traj, _ = prepare(trajectory, params_files, None)
            if params["vehicle.type"] != vehicle:
                raise ParameterError(f"vehicle.type is {params['vehicle.type']!r} in {params.source('vehicle.type')}, "
                                     f"not {vehicle!r}: leave it out of your --params-file")
            return cls(traj, path, params, "regulator", int(seed), bool(realtime), True, True,
                       tuple(Path(f).resolve() for f in params_files), None, False, nuc_process, outside, vehicle)
        if "controller" in dict(outside):
            controller = controller or OUTSIDE
            if controller in controllers.names():
                raise ParameterError(f"--controller {controller}: the controller is the command of --node "
                                     "controller=; name it with a name that is not a built-in one "
                                     f"({', '.join(controllers.names())}), or leave --controller out")
        else:
            controller = controller or "lqri"
            if controller not in controllers.names():
                raise ParameterError(f"--controller {controller!r}: one of {', '.join(controllers.names())} "
                                     "(tiltrotor_ros/controllers/), or fly your own with --node controller=COMMAND")
        params, path, traj, scenario_path = prepare(trajectory, params_files, scenario)
        if params["vehicle.type"] != "omav":
            raise ParameterError(f"vehicle.type is {params['vehicle.type']!r} in {params.source('vehicle.type')}: fly "
                                 f"that vehicle with --vehicle {params['vehicle.type']}")
        return cls(traj, path, params, controller, int(seed), bool(realtime), bool(singularity), bool(unwinding),
                   tuple(Path(f).resolve() for f in params_files), scenario_path, bool(viz), nuc_process, outside)

    @property
    def outside_roles(self) -> tuple[str, ...]:
        """The roles (of ROLES) that outside nodes fill, in the order given."""
        return tuple(r for r, _ in self.outside)

    def composed(self, world=False) -> tuple[str, ...]:
        """The nodes of the NUC process (:func:`composed`; none on a world host), without the outside ones."""
        if world:
            return ()
        return tuple(n for n in composed(self.nuc_process, self.viz, self.realtime, self.vehicle)
                     if n not in self.outside_roles)

    def node_args(self, out: Path) -> tuple[list, dict]:
        """(arguments for every node, {node: its own arguments}) of the mission's graph: the plant starts at the
        trajectory's first pose, with the events of the scenario if there is one; every publisher waits for the
        recorder (start-up handshake). The outside nodes get the same arguments as the built-in ones they
        replace (docs/contract.md)."""
        from tiltrotor_ros import contract
        from tiltrotor_ros.nodes.topics import TOPICS, VIZ_TOPICS

        viz = self.viz
        common = [a for f in self.params_files for a in ("--params-file", str(f))]
        # every publisher (the plant's too) waits until the recorder's subscription is matched: nothing is lost
        nuc = VEHICLE_NUC_NODES[self.vehicle]
        peers = ["plant", *nuc, *(["viz"] if viz else [])]
        common += ["-p", "graph.await_readers:=recorder", "-p", "graph.peers:=" + ",".join(peers)]
        if viz:         # the visualisation runs in the recorder's process, fed by its takes (graph/run.py)
            common += ["-p", RECORDER_FEEDS_VIZ]
        common += ["-p", f"sim.seed:={self.seed}"]
        common += [a for k, v in self.trajectory.start().items() for a in ("-p", f"{k}:={_fmt(v)}")]
        common += ["-p", f"sim.lockstep:={'false' if self.realtime else 'true'}"]
        if self.scenario is not None:
            common += ["-p", f"sim.scenario:={self.scenario}"]
        # the recorder is ready once its subscription has matched every publisher of every topic of the graph (an
        # outside node's optional outputs aside: docs/contract.md)
        optional = {t for r in self.outside_roles for t in contract.optional(r)}
        # the regulator's graph has no jerk command and no allocation
        absent = optional | (set() if self.vehicle == "omav" else {"jerk_command", "allocation_status"})
        topics = [t for k, t in TOPICS.items() if (viz or k not in VIZ_TOPICS) and k not in absent]
        controller = self.controller if "controller" not in self.outside_roles else "lqri"
        nodes = {"recorder": ["-p", f"recorder.output:={out / 'bag'}", "-p", "recorder.wait_for:=" + ",".join(topics)],
                 "estimator": [],
                 "controller": ["-p", f"controller.type:={controller}", "-p", "controller.wait_for_reference:=true"],
                 "allocator": ["-p", f"allocation.singularity_bias:={'true' if self.singularity else 'false'}",
                               "-p", f"allocation.unwinding:={'true' if self.unwinding else 'false'}"],
                 "trajectory": ["-p", f"trajectory.file:={self.trajectory_file}"]}
        if self.vehicle != "omav":
            nodes = {k: nodes[k] for k in ("recorder", "estimator", "trajectory")}
            nodes["regulator"] = ["-p", "controller.wait_for_reference:=true"]
        if viz:
            nodes["viz"] = []
        return common, nodes

    def meta(self) -> dict:
        """What summary.json says of the mission (graph/judge.py)."""
        return {"trajectory": self.trajectory_file.stem, "trajectory_file": str(self.trajectory_file),
                "controller": self.controller, "seed": self.seed, "realtime": self.realtime,
                "singularity_handling": self.singularity, "unwinding": self.unwinding,
                "nuc_process": self.nuc_process, "scenario_file": str(self.scenario) if self.scenario else None,
                "viz": self.viz, "vehicle": self.vehicle,
                **({"tilt": self.tilt()} if self.vehicle == "fasthex" else {}),
                "outside_nodes": {r: {"command": list(c), "log": f"{r}.log"} for r, c in self.outside}}


    def tilt(self) -> dict:
        """The FAST-Hex's tilt of the flight: its constant angles (deg) or its profile file."""
        p = self.params
        f = p["vehicle.fasthex.tilt_profile"]
        return {"profile": str(Path(f).resolve())} if f else {"alpha_deg": p["vehicle.fasthex.alpha_deg"],
                                                             "beta_deg": p["vehicle.fasthex.beta_deg"]}


def outside_nodes(nodes) -> tuple:
    """((role, argv), ...) of ``nodes`` ({role: command}), in ROLES order; ParameterError naming a role that is
    not one of ROLES, an empty command, or a program that is not there or cannot be run."""
    import os
    import shlex
    import shutil

    from tiltrotor_ros.runtime.errors import ParameterError

    out = {}
    for role, command in dict(nodes).items():
        if role not in ROLES:
            raise ParameterError(f"--node {role}=...: no such role; one of {', '.join(ROLES)} (docs/contract.md)")
        try:
            argv = shlex.split(command) if isinstance(command, str) else [str(a) for a in command]
        except ValueError as exc:
            raise ParameterError(f"--node {role}={command}: cannot split the command ({exc})") from None
        if not argv:
            raise ParameterError(f"--node {role}=: give the command that starts your {role}")
        prog = argv[0]
        if os.sep in prog:                       # a path: from here, wherever the node is started
            prog = argv[0] = os.path.abspath(prog)
        found = shutil.which(prog) if os.sep not in prog else (prog if os.access(prog, os.X_OK) and
                                                               os.path.isfile(prog) else None)
        if found is None:
            why = "is not an executable file" if os.sep in prog else "is not on PATH"
            raise ParameterError(f"--node {role}={command}: {prog} {why}; give a program that can be run (a path, "
                                 "or a command on PATH such as python3)")
        out[role] = tuple(argv)
    return tuple((r, out[r]) for r in ROLES if r in out)


def prepare(trajectory: str, params_files, scenario):
    """(params, trajectory path, trajectory, scenario path or None), each validated before anything starts
    (ParameterError naming the file, the waypoint or event and the problem)."""
    from tiltrotor_ros.core import params as P
    from tiltrotor_ros.core.trajectory import check_endurance, check_feasible, flight_volume, load_trajectory
    from tiltrotor_ros.core.vehicle import Vehicle
    from tiltrotor_ros.nodes.trajectory import resolve

    from tiltrotor_ros.core.trajectory import library
    from tiltrotor_ros.runtime.errors import ParameterError

    params = P.load(extra_files=params_files)
    path = resolve(trajectory, params["vehicle.type"])
    if not path.is_file() and params["vehicle.type"] != "omav":
        raise ParameterError(f"{trajectory}: no such trajectory of the {params['vehicle.type']} nor a file; give a "
                             f"waypoint YAML file or one of {', '.join(library(params['vehicle.type']))} "
                             f"(params/{params['vehicle.type']}/trajectories/)")
    traj = load_trajectory(path, flight_volume(params))
    if params["vehicle.type"] == "fasthex":
        from tiltrotor_ros.sim.fasthex import check_flight

        check_flight(traj, params)
        return params, path, traj, None
    vehicle = Vehicle.from_params(params)
    check_feasible(traj, vehicle, params["trajectory.max_rotor_speed_fraction"])
    if params["sim.battery.limit_speed"]:
        check_endurance(traj, vehicle, params["sim.battery.initial_soc"])
    scenario_path = None
    if scenario:
        from tiltrotor_ros.sim import scenario as S

        scenario_path = S.resolve(scenario)
        S.load_scenario(scenario_path)
    return params, path, traj, scenario_path


def fly_mission(spec: MissionSpec, *, out: Path | None = None, progress=True, host_role="all", peers=(),
                peer_timeout=60.0, link: dict | None = None) -> dict:
    """Fly the mission ``spec`` with the whole graph; the summary (also written to out/summary.json).
    The NUC side's layout (``spec.nuc_process``): "one" runs the NUC nodes (estimator, controller, allocator,
    trajectory publisher), the recorder and the visualisation in one process (:func:`composed`,
    graph/compose.py; in real time the recorder and the visualisation share one of their own), "per-node" each
    in its own (the visualisation in the recorder's); the plant always has its own, and so has each outside node.
    ``host_role`` "world": only the world side runs here, the NUC nodes on the host of ``peers``
    (graph/hosts.py: the environment must be set by hosts.enter_role first); ``link``, the link profile
    between the two (graph/link.py), goes into the summary."""
    if host_role not in ("all", "world"):
        raise ValueError(f"host_role {host_role!r}: fly_mission runs all or the world side (serve_nuc: the NUC side)")
    from tiltrotor_ros.runtime.errors import ParameterError
    from tiltrotor_ros.graph.processes import Interruptions

    if host_role == "world" and spec.outside:
        raise ParameterError("--node runs a node of the NUC side: give it on the NUC host (--host-role nuc)")
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    out = Path(out) if out else ROOT / "bags" / f"{stamp}_{spec.trajectory_file.stem}_{spec.controller}"
    if (out / "bag").exists():
        raise FileExistsError(f"{out / 'bag'} exists; choose another --out (nothing was overwritten)")
    hosts = {"role": host_role, "peers": list(peers), "peer_timeout": peer_timeout, "link": link}
    # from here on a SIGINT / SIGTERM stops the graph in order (or, before it starts, right away), and no
    # later one can cut the bag or the summary short (Interruptions)
    with Interruptions("run") as intr:
        return _fly(intr, out, spec, progress, hosts)


def serve_nuc_side(spec: MissionSpec, *, progress=True, peers=(), peer_timeout=60.0) -> dict:
    """The NUC side of a mission whose world side runs on the host of ``peers`` (graph/hosts.py): the same
    mission as the world side's (the visualisation flag must be the world side's: with it the NUC nodes also
    wait for the visualisation node's subscriptions before they announce themselves), the NUC nodes only,
    until the world's plant has gone."""
    from tiltrotor_ros.runtime.errors import ParameterError
    from tiltrotor_ros.graph.hosts import serve_nuc

    if spec.outside:
        raise ParameterError("--node with --host-role nuc: not supported yet; run the whole graph on one host "
                             "(--host-role all) to fly an outside node")
    common, nodes = spec.node_args(Path("on-the-world-host"))
    return serve_nuc(spec.trajectory.duration, common, nodes, list(peers), peer_timeout=peer_timeout,
                     compose=spec.nuc_process == "one", progress=progress)


def _fly(intr, out, spec: MissionSpec, progress, hosts) -> dict:
    from tiltrotor_ros.runtime.errors import ParameterError
    from tiltrotor_ros.graph.judge import Flight, JudgeError, judge_run, summarise
    from tiltrotor_ros.graph.processes import GraphStopped
    from tiltrotor_ros.graph.run import run_graph

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"--out {out}: cannot create the run directory ({exc.strerror}); choose a writable "
                             "directory") from None
    duration = spec.trajectory.duration
    common, nodes = spec.node_args(out)
    meta = {**spec.meta(), "host_role": hosts["role"], "peers": hosts["peers"], "link": hosts["link"],
            "bag": str(Path("bag") / "bag.mcap")}
    world = hosts["role"] == "world"        # the NUC nodes run on the other host (graph/hosts.py)
    compose = spec.composed(world)
    # how every node was started (``composed``: the nodes of the NUC process), for a replay of the NUC side
    # with the same parameters (graph/replay.py), and what the judge of its bag needs to know of the run
    # (graph/judge.py; also when judged later)
    write_json(out / "run.json", {"node_args": common, "nodes": nodes, "nuc_process": spec.nuc_process,
                                  "composed": list(compose), "duration_s": duration, "meta": meta})

    def label(msgs):
        status = msgs["/sim/plant_status"][-1]
        extra = f", RTF {status.real_time_factor:.2f}" if status.real_time_factor > 0 else ""
        return extra + (f", failsafe {status.failsafe}" if status.failsafe != "off" else "")

    stop = None
    try:
        local = {n: a for n, a in nodes.items() if not (world and n in VEHICLE_NUC_NODES[spec.vehicle])}
        msgs, wall = run_graph(duration, local, node_args=common, progress=progress,
                               min_subscribers=min_subscribers(compose), label=label, interruptions=intr,
                               compose=compose,
                               remote=(*VEHICLE_NUC_NODES[spec.vehicle], NUC_LISTENER) if world else (),
                               remote_readers={"/clock": [NUC_LISTENER]} if world else None,
                               peer_timeout=hosts["peer_timeout"], peers=",".join(hosts["peers"]),
                               outside=dict(spec.outside), logs=out,
                               announce_timeout=spec.params["graph.outside_announce_timeout"])
    except GraphStopped as exc:
        stop, msgs, wall = exc, exc.msgs, exc.wall
    bag = bag_state(out / "bag", stop)
    facts = {"wall_time_s": wall, "plant_exit_code": msgs.get("plant_exit_code"),
             "stopped": None if stop is None else {
                 "kind": stop.kind, "reason": str(stop), "node": stop.node, "exit_code": stop.exit_code,
                 "signal": signal.Signals(stop.signum).name if stop.signum else None,
                 "node_exit_codes": stop.exit_codes, "nodes_killed": stop.killed},
             "bag_complete": bag["complete"]}
    # the verdict is the bag's: judged once the recorder has closed it (graph/judge.py)
    try:
        summary = judge_run(out, meta=meta, duration=duration, params=spec.params, facts=facts)
    except JudgeError as exc:              # no bag, or one without a flight in it: the judge's empty summary
        summary = {**summarise(Flight(out / "bag"), meta, duration, wall=wall)[0], **facts,
                   "judged_note": str(exc)}
        write_json(out / "summary.json", summary)
    summary["out"] = str(out)
    summary["bag_note"] = bag["note"]
    summary["exit_code"] = _exit_code(summary, stop)
    return summary


def bag_state(bag_dir: Path, stop=None) -> dict:
    """Whether the run's bag was finished (footer, summary, metadata.yaml) and, if not, what to do."""
    from tiltrotor_ros.bagio.bag import has_footer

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
            + (f"eta_f {s['eta_f_mean']:.3f}; " if np.isfinite(s["eta_f_mean"]) else "")
            + (f"energy {s['energy_j'] / 1e3:.3f} kJ; " if s.get("energy_j") is not None else "")
            + f"output in {s['out']}")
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
        # what summary.json says: a stop that came after the last tick leaves a completed flight
        lines.append(f"STOPPED: {s['stopped']['reason']} (exit {s['exit_code']}); summary.json says "
                     f"completed: {'true' if s['completed'] else 'false'}")
    else:
        lines.append(verdict)
    return "\n".join(lines)
