"""The main job: fly a trajectory with the whole graph, record every topic, write the summary and plots.

    python -m tiltrotor_ros.tools.mission [--trajectory a_figure_eight] [--controller lqri|pid|NAME] [--seed 0]
        [--out DIR] [--realtime] [--singularity on|off] [--unwinding on|off] [--params-file F ...]
        [--nuc-process one|per-node] [--scenario NAME|FILE] [--viz on|off] [--node ROLE=COMMAND ...]
        [--video [--video-fps 30] [--video-size 640x480]]

The graph: the plant (world, Pixhawk, Vicon) and the recorder, each a process of its own, and the NUC
nodes (estimator, controller, allocator, trajectory publisher), by default in one process with one
executor as on the vehicle's computer (--nuc-process one; per-node: each its own process, the same
recording). Lockstep unless --realtime. --node ROLE=COMMAND runs COMMAND, a node of the user's, in place of
the built-in estimator, controller, allocator or trajectory publisher (docs/contract.md: its topics, how it
announces itself; its output goes to ROLE.log in DIR; summary.json "outside_nodes"). The waypoint file is
validated before anything starts. Writes
into DIR (default bags/<date-time>_<trajectory>_<controller>/): bag/ (MCAP + metadata.yaml),
run.json (every node's arguments, for scripts/replay.sh), summary.json, tracking.png, errors.png,
actuators.png. summary.json has "verdict": tracked | degraded | lost and "verdict_reasons" (criteria:
params/verdict.yaml, core/verdict.py), the failsafe episodes and where the vehicle left the flight volume;
the last line printed is the verdict and why. --video: then video.mp4, rendered from the bag after the
summary and plots (tiltrotor_ros/views/video.py, docs/video.md); its options and the GL context are checked
before the flight (exit 2); a video that cannot be made is said, and the exit code stays the flight's.

Interruptions: Ctrl-C (SIGINT, once or more), SIGTERM (e.g. ``timeout``), a node that dies or a graph
that stalls stop every node in order, the recorder last, so the bag is finished (footer, summary,
metadata.yaml); summary.json is written with "completed": false and "stopped" (kind, reason, the node
that failed, every node's exit code), judged on what was flown; the last line starts with STOPPED. If
the bag could not be finished (a recorder that had to be killed), the run says so and how to repair it
(scripts/bag.sh repair). Every node runs in its own session: a terminal's Ctrl-C reaches only this
process, which does the stopping; a second one while it does is said and ignored.

Exit codes: 0 completed and tracked or degraded; 4 lost (the run reached its end, or the plant ended it,
e.g. diverged); 1 did not complete otherwise (a node died, the graph stalled, an outside node broke its contract
or answered too late); 130 / 143 interrupted by
SIGINT / SIGTERM; 2 bad input (nothing started, nothing written).
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from tiltrotor_ros import controllers
from tiltrotor_ros.graph.hosts import ROLES, await_network, check_role, enter_role
from tiltrotor_ros.graph.mission import NUC_PROCESS, MissionSpec, fly_mission, report, serve_nuc_side


def main(argv=None) -> int:
    """The main job's command, scripts/run.sh (usage and exit codes: module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trajectory", help="name in params/trajectories/ (--vehicle fasthex: params/fasthex/"
                    "trajectories/) or a waypoint file (default a_figure_eight; fasthex: boundary)")
    ap.add_argument("--controller", help=f"a built-in controller: {', '.join(controllers.names())} (default lqri; "
                    "tiltrotor_ros/controllers/); with --node controller=..., the name of yours (default outside)")
    ap.add_argument("--node", action="append", default=[], metavar="ROLE=COMMAND",
                    help="run COMMAND in place of the built-in node of ROLE (estimator, controller, allocator, "
                    "trajectory), in lockstep or real time, judged as ours (docs/contract.md; repeatable)")
    ap.add_argument("--vehicle", default="omav", help="omav (default) or fasthex: the FAST-Hex of the FAST-Hex paper, "
                    "flown by its regulator with params/fasthex/vehicle.yaml, trajectories from params/fasthex/"
                    "trajectories/ (docs/fasthex_flown.md)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, help="run directory (default bags/<date-time>_<trajectory>_<controller>/)")
    ap.add_argument("--realtime", action="store_true", help="pace to the wall clock instead of lockstep")
    ap.add_argument("--singularity", choices=("on", "off"), default="on", help="rank-reduction singularity handling")
    ap.add_argument("--unwinding", choices=("on", "off"), default="on", help="arm unwinding null-space task")
    ap.add_argument("--params-file", action="append", default=[], type=Path,
                    help="ROS 2 parameter file overriding params/*.yaml for every node (repeatable)")
    ap.add_argument("--scenario", help="off-nominal events: a name of params/scenarios/ or a scenario file "
                    "(faults, wind, sensor glitches; sim/scenario.py)")
    ap.add_argument("--nuc-process", choices=NUC_PROCESS, default="one",
                    help="the NUC nodes in one process (default) or each in its own (same recording)")
    ap.add_argument("--viz", choices=("on", "off"), default="on",
                    help="the visualisation node: /tf, /tf_static, /viz/vehicle and /viz/path in the bag, for "
                    "Foxglove or RViz (off: one process less)")
    ap.add_argument("--video", action="store_true", help="after the flight, render video.mp4 into the run "
                    "directory (docs/video.md)")
    ap.add_argument("--video-fps", type=float, default=30.0, help="--video: frames per second")
    ap.add_argument("--video-size", default="640x480", help="--video: WIDTHxHEIGHT of each of its two views")
    ap.add_argument("--host-role", choices=ROLES, default="all",
                    help="all: the whole graph on this machine (default); world: the plant, recorder and "
                    "visualisation here, the NUC nodes on the host of --peers; nuc: the NUC nodes here "
                    "(graph/hosts.py, docs/hosts.md)")
    ap.add_argument("--peers", help="--host-role world|nuc: the other host's address(es), comma-separated")
    ap.add_argument("--domain", type=int, help="--host-role world|nuc: the ROS domain ID, the same on both hosts")
    ap.add_argument("--peer-timeout", type=float, default=60.0,
                    help="--host-role world|nuc: how long to wait for the network toward the other host, then "
                    "for the other host itself, before giving up, s")
    ap.add_argument("--link", help="--host-role world|nuc: the link profile between the hosts (params/links/ or a "
                    "file), said in summary.json; it is put on the link by tools/link.py (netem or relay)")
    args = ap.parse_args(argv)
    from tiltrotor_ros.runtime.errors import ParameterError

    if not 0 <= args.seed <= 2 ** 32 - 1:
        print(f"run: --seed {args.seed}: the seed must be an integer in 0 .. {2 ** 32 - 1}", file=sys.stderr)
        return 2
    try:
        peers = check_role(args.host_role, args.peers, args.domain)
        if not args.peer_timeout > 0:
            raise ParameterError(f"--peer-timeout {args.peer_timeout:g}: give a positive number of seconds")
        link = None
        if args.link:
            if args.host_role == "all":
                raise ParameterError("--link names the link between two hosts: give it with --host-role world|nuc")
            from tiltrotor_ros.graph.link import load_link

            link = load_link(args.link).as_dict()
        if args.host_role == "nuc" and (args.video or args.out):
            raise ParameterError("--host-role nuc records nothing (the bag, summary and video are made on the world "
                                 "host): give --out and --video there")
    except ParameterError as exc:
        print(f"run: {exc}", file=sys.stderr)
        return 2
    if args.video and args.vehicle != "omav":
        print(f"run: --video draws the OMAV; leave it out with --vehicle {args.vehicle}", file=sys.stderr)
        return 2
    if args.video:                                 # checked first: bad input is said before any wait
        from tiltrotor_ros.views.video import VideoError, after_flight, video_options

        try:
            video_size = video_options(args.video_fps, args.video_size)
        except VideoError as exc:
            print(f"run: {exc}", file=sys.stderr)
            return 2
    if args.host_role != "all":
        enter_role(args.host_role, peers, args.domain)
        code = _await_network(peers, args.peer_timeout)
        if code is not None:
            return code
    if args.host_role == "nuc":
        return _nuc_side(args, peers)

    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))     # before the graph: nothing to stop yet
    try:
        s = fly_mission(_spec(args), out=args.out, host_role=args.host_role, peers=peers,
                        peer_timeout=args.peer_timeout, link=link)
    except (ParameterError, FileExistsError) as exc:
        print(f"run: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:                    # before the graph started: nothing was flown or written
        print("run: interrupted before the graph started; nothing was flown", file=sys.stderr)
        return 130
    if args.video:
        print(after_flight(s["out"], args.video_fps, video_size))
    print(report(s))
    return s["exit_code"]


def node_options(values) -> dict:
    """{role: command} of --node ROLE=COMMAND options (ParameterError for one without "=" or given twice)."""
    from tiltrotor_ros.runtime.errors import ParameterError

    out = {}
    for v in values:
        role, eq, command = v.partition("=")
        if not eq:
            raise ParameterError(f"--node {v}: give ROLE=COMMAND, e.g. --node controller='python3 my_controller.py'")
        if role.strip() in out:
            raise ParameterError(f"--node {role.strip()}: given twice; give each role once")
        out[role.strip()] = command
    return out


def _spec(args):
    """The mission of the command line (graph/mission.py MissionSpec; ParameterError for bad input)."""
    trajectory = args.trajectory or ("boundary" if args.vehicle == "fasthex" else "a_figure_eight")
    return MissionSpec.build(trajectory, args.controller, seed=args.seed, realtime=args.realtime,
                             singularity=args.singularity == "on", unwinding=args.unwinding == "on",
                             params_files=args.params_file, scenario=args.scenario, viz=args.viz == "on",
                             nuc_process=args.nuc_process, nodes=node_options(args.node), vehicle=args.vehicle)


def _await_network(peers, timeout) -> int | None:
    """Wait for a running interface toward every peer before any participant exists (hosts.await_network): None
    when there is one, else the exit code (1 no network within ``timeout`` s, 130 / 143 interrupted), said."""
    from tiltrotor_ros.graph.processes import GraphStopped

    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    try:
        await_network(peers, timeout)
    except GraphStopped as exc:
        print(f"STOPPED: {exc}; nothing was started", flush=True)
        return 1
    except KeyboardInterrupt:
        print("run: interrupted while waiting for the network; nothing was started", file=sys.stderr)
        return 130
    return None


def _nuc_side(args, peers) -> int:
    """--host-role nuc: the NUC nodes until the world host's plant has gone. Exit 0 when the plant reached the
    mission's end, 1 when it went away before (or never came: said), 130 / 143 interrupted, 2 bad input."""
    from tiltrotor_ros.runtime.errors import ParameterError
    from tiltrotor_ros.graph.processes import GraphStopped, exit_code

    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))     # before the nodes: nothing to stop yet
    try:
        r = serve_nuc_side(_spec(args), peers=peers, peer_timeout=args.peer_timeout)
    except ParameterError as exc:
        print(f"run: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("run: interrupted before the NUC nodes started", file=sys.stderr)
        return 130
    except GraphStopped as exc:
        print(f"STOPPED: {exc} (after {exc.msgs.get('ticks', 0)} ticks); the NUC nodes are stopped", flush=True)
        return exit_code(exc)
    how = "the world host's mission ended" if r["completed"] else "the world host's plant went away early"
    print(f"nuc: answered {r['ticks']} ticks up to t = {r['sim_time_s']:.2f} s in {r['wall_time_s']:.1f} s; {how}; "
          "the bag and summary.json are on the world host")
    return 0 if r["completed"] else 1


if __name__ == "__main__":
    sys.exit(main())
