"""The link between the two hosts of a split graph (graph/link.py, docs/hosts.md).

    python -m tiltrotor_ros.tools.link profiles
    python -m tiltrotor_ros.tools.link netem apply --profile wifi --dev eth1     (as root, on each host)
    python -m tiltrotor_ros.tools.link netem clear --dev eth1
    python -m tiltrotor_ros.tools.link relay --profile wifi --between vA,vB      (in a namespace in the middle)
    python -m tiltrotor_ros.tools.link study [--out DIR] [--profiles one-host,direct,wired,wifi,bad-wifi]
                                             [--trajectory a_figure_eight]              (as root; scripts/link.sh)

netem: the profile as Linux tc netem on the outgoing side of DEV (each host delays what it sends; run it on both).
relay: the user-space link where the kernel has no netem: it bridges two (or more: a learning switch) interfaces of
this network namespace, each way through the profile, until SIGINT/SIGTERM, then prints its counts as one JSON line.
study: the mission flown on two hosts of this machine (network namespaces, graph/testbed.py) over each profile,
in lockstep and in real time: report.md, summary.json and links.png in DIR (default bags/links_<date-time>/),
each run's directory under runs/.
Exit codes: 0 done, 1 tc failed, 2 bad input (an unknown profile or field, no netem in this kernel, a missing
interface).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

from tiltrotor_ros.runtime.errors import ParameterError
from tiltrotor_ros.graph.link import Relay, library, load_link, netem_command


def main(argv=None) -> int:
    """The ``link`` command (usage and exit codes: module docstring)."""
    ap = argparse.ArgumentParser(prog="link", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    sub.add_parser("profiles", help="the shipped link profiles")
    ne = sub.add_parser("netem", help="put a profile on an interface with tc netem, or take it off")
    ne.add_argument("action", choices=("apply", "clear"))
    ne.add_argument("--profile", help="apply: a name of params/links/ or a profile file")
    ne.add_argument("--dev", required=True, help="the interface towards the other host")
    re_ = sub.add_parser("relay", help="bridge two or more interfaces of this namespace through a profile (user "
                         "space; with more than two, a learning switch)")
    re_.add_argument("--profile", required=True, help="a name of params/links/ or a profile file")
    re_.add_argument("--between", required=True, help="IF_A,IF_B[,...]: the interfaces to bridge")
    re_.add_argument("--seed", type=int, default=0, help="seed of the delays and losses")
    st = sub.add_parser("study", help="fly the mission over each profile, lockstep and real time (as root)")
    st.add_argument("--out", type=Path, help="output directory (default bags/links_<date-time>/)")
    st.add_argument("--profiles", default="one-host,direct,wired,wifi,bad-wifi",
                    help="link profiles, comma-separated; one-host (no split) and direct (a veth pair, no relay) "
                    "are the baselines")
    st.add_argument("--modes", default="lockstep,realtime", help="lockstep and/or realtime")
    st.add_argument("--trajectory", default="a_figure_eight", help="the mission's trajectory")
    args = ap.parse_args(argv)
    try:
        if args.command == "profiles":
            for name in library():
                p = load_link(name)
                print(f"{name}: {p.description}: {p.latency_ms:g} ms +- {p.jitter_ms:g} ms one way, "
                      f"{p.loss_percent:g} % lost, {p.bandwidth_mbit:g} Mbit/s")
            return 0
        if args.command == "netem":
            return _netem(args)
        if args.command == "study":
            return _study(args)
        return _relay(args)
    except ParameterError as exc:
        print(f"link: {exc}", file=sys.stderr)
        return 2


def _netem(args) -> int:
    if args.action == "apply":
        if not args.profile:
            raise ParameterError("netem apply needs --profile NAME")
        cmd = netem_command(load_link(args.profile), args.dev)
    else:
        cmd = ["tc", "qdisc", "del", "dev", args.dev, "root"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        err = r.stderr.strip()
        if "qdisc kind is unknown" in err:
            raise ParameterError(f"{' '.join(cmd)}: this kernel has no netem (sch_netem): load it (modprobe "
                                 "sch_netem) or put the link in user space with `link relay` between the hosts")
        if "Cannot find device" in err:
            raise ParameterError(f"--dev {args.dev}: no such interface here")
        print(f"link: {' '.join(cmd)} failed: {err}", file=sys.stderr)
        return 1
    print(f"link: {' '.join(cmd)}")
    return 0


def _relay(args) -> int:
    names = [x.strip() for x in args.between.split(",") if x.strip()]
    if len(names) < 2 or len(set(names)) != len(names):
        raise ParameterError(f"--between {args.between}: give two or more different interfaces, IF_A,IF_B[,...]")
    profile = load_link(args.profile)
    try:
        relay = Relay(names, profile, seed=args.seed)
    except OSError as exc:
        raise ParameterError(f"--between {args.between}: cannot open the interfaces ({exc.strerror}); they must "
                             "exist in this network namespace, and raw sockets need root") from None
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda s, f: stop.append(s))
    print(f"link: relaying {' <-> '.join(names)} as {profile.name}", file=sys.stderr, flush=True)
    stats = relay.run(until=lambda: bool(stop))
    print(json.dumps({"profile": profile.as_dict(), "forwarded_dropped": stats}), flush=True)
    return 0


#: the study's reference rows: the whole graph on one host, and the two hosts on a plain veth pair (no relay)
BASELINES = ("one-host", "direct")


def _study(args) -> int:
    from tiltrotor_ros.graph.mission import ROOT
    from tiltrotor_ros.runtime.output import write_json
    from tiltrotor_ros.runtime.rosenv import ensure_local_ros_env

    names = [p.strip() for p in args.profiles.split(",") if p.strip()]
    profiles = [(n, None if n in BASELINES else load_link(n)) for n in names]
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    if not profiles or not modes or set(modes) - {"lockstep", "realtime"}:
        raise ParameterError(f"--profiles {args.profiles} --modes {args.modes}: give profiles and lockstep|realtime")
    if os.geteuid() != 0:
        raise ParameterError("study makes network namespaces: run it as root")
    ensure_local_ros_env()                                     # a domain of this machine's pool for the runs
    out = args.out or ROOT / "bags" / f"links_{datetime.datetime.now():%Y%m%d-%H%M%S}"
    taken = [f"{n}_{m}" for n, _ in profiles for m in modes if (out / "runs" / f"{n}_{m}").exists()]
    if taken:
        raise ParameterError(f"--out {out}: runs {', '.join(taken)} are there from an earlier study; choose another "
                             "--out (nothing was overwritten)")
    out.mkdir(parents=True, exist_ok=True)
    # SIGTERM as Ctrl-C: the testbed's namespaces are removed on the way out
    signal.signal(signal.SIGTERM, _as_interrupt)
    rows = []
    try:
        for name, prof in profiles:
            for mode in modes:
                print(f"link study: {args.trajectory} over {name}, {mode} ...", flush=True)
                rows.append(_study_run(args, out, name, prof, mode))
    except KeyboardInterrupt:
        print(f"link study: interrupted; {len(rows)} runs done, the testbed removed; report of those in {out}",
              file=sys.stderr)
    write_json(out / "summary.json", {"trajectory": args.trajectory, "runs": rows})
    (out / "report.md").write_text(_report(args.trajectory, rows))
    _plot(out / "links.png", rows)
    print(f"link study: report in {out / 'report.md'}")
    return 0 if len(rows) == len(profiles) * len(modes) else 130


def _as_interrupt(signum, frame):
    raise KeyboardInterrupt


def _study_run(args, out, name, prof, mode) -> dict:
    """One row of the study: the mission over ``prof`` (None: a baseline) in ``mode``."""
    from tiltrotor_ros.graph.testbed import linked_hosts

    run = out / "runs" / f"{name}_{mode}"
    mission = [sys.executable, "-m", "tiltrotor_ros.tools.mission", "--trajectory", args.trajectory, "--seed", "0",
               # two cores: the visualisation's CPU would be measured, not the link
               "--viz", "off", *(["--realtime"] if mode == "realtime" else [])]
    if name == "one-host":
        world = subprocess.run([*mission, "--out", str(run)], capture_output=True, text=True)
        nuc_code, relay = None, {}
    else:
        common = ["--domain", os.environ["ROS_DOMAIN_ID"], *(["--link", prof.name] if prof else [])]
        with linked_hosts(prof.name if prof else None) as tb, open(out / f"{name}_{mode}_nuc.log", "w") as log:
            nuc = subprocess.Popen(["ip", "netns", "exec", tb.nuc, *mission, *common, "--host-role", "nuc", "--peers",
                                    tb.world_addr], stdout=log, stderr=subprocess.STDOUT)
            try:
                world = subprocess.run(["ip", "netns", "exec", tb.world, *mission, *common, "--host-role", "world",
                                        "--peers", tb.nuc_addr, "--out", str(run)], capture_output=True, text=True)
                nuc_code = nuc.wait(timeout=120)
            finally:
                if nuc.poll() is None:
                    nuc.terminate()
                    nuc.wait(timeout=30)
        relay = tb.relay
    (out / f"{name}_{mode}_world.log").write_text(world.stdout + world.stderr)
    print(f"  {world.stdout.strip().splitlines()[-1] if world.stdout.strip() else world.stderr[-300:]}", flush=True)
    return _row(name, prof, mode, run, world.returncode, nuc_code, relay)


def _row(name, prof, mode, run, world_code, nuc_code, relay) -> dict:
    import numpy as np

    try:
        s = json.loads((run / "summary.json").read_text())
    except (OSError, ValueError):
        s = {}
    rmse = s.get("position_rmse_m")
    return {"profile": name, "mode": mode, "link": prof.as_dict() if prof else None, "world_exit": world_code,
            "nuc_exit": nuc_code,
            "completed": s.get("completed"), "verdict": s.get("verdict"),
            "position_rmse_m": float(np.linalg.norm(list(rmse.values()))) if rmse else None,
            "position_max_error_m": s.get("position_max_error_m"), "commands_late": s.get("commands_late"),
            "commands_missing": s.get("commands_missing"), "failsafe_episodes": len(s.get("failsafe_episodes") or []),
            "wall_time_s": s.get("wall_time_s"), "real_time_factor": s.get("real_time_factor"),
            "tick_lag_s": s.get("tick_lag_s"), "relay": relay.get("forwarded_dropped"), "run": str(run)}


def _report(trajectory, rows) -> str:
    def f(v, fmt):
        return "-" if v is None else format(v, fmt)

    lines = [f"# {trajectory} on two hosts over each link profile", "",
             "World side and NUC side in two network namespaces of this machine, joined through the user-space "
             "relay (graph/link.py) with the profile; one-host: the whole graph on one host; direct: the two "
             "namespaces on a veth pair, no relay. Seed 0, visualisation off. Late and missing commands are the "
             "plant's (real time only: a command that came after its tick, a tick without a new command).", "",
             "| link | mode | verdict | position RMSE | max error | late | missing | failsafe | RTF | tick lag p99 "
             "| relay dropped |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lag = (r["tick_lag_s"] or {}).get("p99")
        dropped = sum(v[1] for v in (r["relay"] or {}).values()) if r["relay"] else None
        sent = sum(v[0] + v[1] for v in (r["relay"] or {}).values()) if r["relay"] else None
        lines.append(f"| {r['profile']} | {r['mode']} | {r['verdict']} | "
                     f"{f(r['position_rmse_m'] and r['position_rmse_m'] * 1e3, '.1f')} mm | "
                     f"{f(r['position_max_error_m'] and r['position_max_error_m'] * 1e3, '.1f')} mm | "
                     f"{f(r['commands_late'], 'd')} | {f(r['commands_missing'], 'd')} | {r['failsafe_episodes']} | "
                     f"{f(r['real_time_factor'], '.2f')} | {f(lag and lag * 1e3, '.1f')} ms | "
                     f"{dropped if dropped is not None else '-'} of {sent if sent is not None else '-'} frames |")
    return "\n".join(lines) + "\n"


def _plot(path, rows):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for k, (key, label, scale) in enumerate((("position_rmse_m", "position RMSE [mm]", 1e3),
                                             ("commands_late", "late commands (real time)", 1))):
        names = [f"{r['profile']}\n{r['mode']}" for r in rows]
        vals = [(r[key] or 0) * scale for r in rows]
        ax[k].bar(names, vals, color=["tab:blue" if r["mode"] == "lockstep" else "tab:orange" for r in rows])
        ax[k].set_ylabel(label)
        ax[k].tick_params(axis="x", labelsize=8)
    fig.suptitle("the mission on two hosts over each link profile (blue: lockstep, orange: real time)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
