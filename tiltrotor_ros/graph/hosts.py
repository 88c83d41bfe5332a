"""A graph that spans two hosts, as on the vehicle: the world side (the plant, i.e. world, Pixhawk and Vicon; the
recorder, the visualisation and the run's summary) on one computer, the NUC side (estimator, controller,
allocator, trajectory publisher) on another, over DDS. One command per host, the same mission options on both:

    world host:  scripts/run.sh --host-role world --peers NUC_ADDR   --domain 42 [mission options]
    NUC host:    scripts/run.sh --host-role nuc   --peers WORLD_ADDR --domain 42 [the same mission options]

Discovery stays LOCALHOST and reaches the other host only through ROS_STATIC_PEERS (unicast to the named
addresses, nothing multicast on any network), over UDP (params/fastdds_hosts.xml); both sides use the domain
given. The start-up handshake works across the two: the NUC nodes announce themselves once the world's
recorder matched them, and the world's plant starts only once it heard all of them (or ends the run after
--peer-timeout s naming who never came). The lockstep is the same protocol, so the recording equals a one-host
run's. The world side writes everything (bag, summary, plots); the NUC side stops its nodes when the plant
has gone and says how many ticks it answered.
"""

from __future__ import annotations

import fcntl
import ipaddress
import os
import re
import signal
import socket
import struct
import time

from tiltrotor_ros.runtime.errors import ParameterError
from tiltrotor_ros.graph.compose import module_of

ROLES = ("all", "world", "nuc")
#: the NUC side's listener (it counts the world's ticks): a peer of the start-up handshake across the hosts
NUC_LISTENER = "nuc_listener"
_HOSTNAME = re.compile(r"^(?=.{1,253}$)[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}"
                       r"[A-Za-z0-9])?)*$")


def check_role(role: str, peers: str | None, domain: int | None) -> list[str]:
    """The peer addresses of ``role`` (ParameterError naming the option and the fix for a bad combination)."""
    if role not in ROLES:
        raise ParameterError(f"--host-role {role}: one of {', '.join(ROLES)}")
    if role == "all":
        if peers or domain is not None:
            raise ParameterError("--peers and --domain are for a graph that spans hosts: give them with "
                                 "--host-role world or --host-role nuc (the default, all, runs on this machine only)")
        return []
    if not peers:
        raise ParameterError(f"--host-role {role} needs --peers ADDR[,ADDR]: the address of the "
                             f"{'NUC' if role == 'world' else 'world'} host")
    if domain is None or not 0 <= domain <= 101:
        raise ParameterError(f"--host-role {role} needs --domain N (0..101), the same on both hosts: without it each "
                             "side would take a free domain of its own and they would never meet")
    out = []
    for p in (x.strip() for x in peers.split(",")):
        try:
            addr = ipaddress.ip_address(p)
        except ValueError:
            if not _HOSTNAME.match(p):
                raise ParameterError(f"--peers: {p!r} is neither an IP address nor a host name") from None
        else:
            if addr.version != 4:
                raise ParameterError(f"--peers: {p} is an IPv6 address; the two hosts talk UDP over IPv4 "
                                     "(params/fastdds_hosts.xml): give the peer's IPv4 address")
        out.append(p)
    return out


_SIOCGIFFLAGS, _SIOCGIFADDR = 0x8913, 0x8915
_IFF_UP, _IFF_RUNNING = 0x1, 0x40


def _interfaces() -> dict[str, tuple[str | None, int]]:
    """{interface name: (its IPv4 address or None, its flags)} of this host (network namespace)."""
    out = {}
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for _, name in socket.if_nameindex():
            req = struct.pack("256s", name.encode()[:15])
            flags = struct.unpack("H", fcntl.ioctl(s.fileno(), _SIOCGIFFLAGS, req)[16:18])[0]
            try:
                addr = socket.inet_ntoa(fcntl.ioctl(s.fileno(), _SIOCGIFADDR, req)[20:24])
            except OSError:                                    # no IPv4 address on it
                addr = None
            out[name] = (addr, flags)
    return out


def network_toward(peer: str) -> tuple[str | None, str]:
    """(the interface this host reaches ``peer`` through, None when it cannot now, and what was found). No packet
    is sent: the kernel's route lookup (a UDP socket's connect) gives the local address, whose interface must be
    up and running (carrier). Fast DDS lists only running interfaces when a participant is created and never
    looks again: a node started while its link was down announces no address the other host can reach, and
    stays unreachable after the link came up (measured here: the NUC side started 4 s before its link, then
    nothing was discovered either way in 40 s)."""
    try:
        addr = socket.getaddrinfo(peer, 7400, socket.AF_INET, socket.SOCK_DGRAM)[0][4][0]
    except socket.gaierror as exc:
        return None, f"{peer} does not resolve to an IPv4 address ({exc.strerror})"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect((addr, 7400))
        except OSError as exc:
            return None, f"no route toward {peer} ({exc.strerror}: is the interface toward it up?)"
        local = s.getsockname()[0]
    for name, (a, flags) in _interfaces().items():
        if a == local:
            if not flags & _IFF_UP:
                return None, f"the interface toward {peer}, {name} ({local}), is down"
            if not flags & _IFF_RUNNING:
                return None, f"the interface toward {peer}, {name} ({local}), is up but not running (no carrier)"
            return name, f"{peer} through {name} ({local})"
    return None, f"no interface holds {local}, the address toward {peer}"


def await_network(peers: list[str], timeout: float, progress=True) -> list[str]:
    """Wait until every peer is reachable through a running interface (:func:`network_toward`), before anything
    on this side creates a DDS participant. Returns the interfaces; raises GraphStopped ("peer_missing", saying what is
    wrong) after ``timeout`` s."""
    from tiltrotor_ros.graph.processes import GraphStopped

    t0 = time.monotonic()
    next_report = t0 + 2.0
    while True:
        found = [network_toward(p) for p in peers]
        if all(name for name, _ in found):
            return [name for name, _ in found]
        why = "; ".join(what for name, what in found if not name)
        if time.monotonic() - t0 > timeout:
            raise GraphStopped(f"no network toward the other host within {timeout:g} s: {why}; bring the link up "
                               "(or give the address this host reaches it by) and start again", "peer_missing")
        if progress and time.monotonic() >= next_report:
            print(f"  waiting for the network: {why} ...", flush=True)
            next_report += 2.0
        time.sleep(0.1)


def enter_role(role: str, peers: list[str], domain: int) -> None:
    """Set this process's environment (inherited by its nodes) for its side of a graph that spans hosts. Must run
    before anything initialises ROS (rosenv.apply_discovery reads it)."""
    from tiltrotor_ros.runtime.rosenv import HOST_ROLE_ENV

    os.environ[HOST_ROLE_ENV] = role
    os.environ["ROS_STATIC_PEERS"] = ";".join(peers)
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    # the profile goes with the role (rosenv.use_dds_profile): not the one a shell of this machine left
    os.environ.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)


def serve_nuc(duration: float, common: list, nodes: dict, peers: list[str], *, peer_timeout=60.0,
              stall_timeout=60.0, compose=True, progress=True) -> dict:
    """Run the NUC side: its nodes (one process, or each its own) with ``common`` and their ``nodes`` arguments,
    until the world host's plant has gone. Returns {"ticks", "sim_time_s", "completed", "wall_time_s"} (ticks:
    the /clock messages heard); raises GraphStopped: "peer_missing" if no plant appears within ``peer_timeout``
    s of the start, "stalled" without a tick for ``stall_timeout`` s, "node_died", "interrupted"."""
    from tiltrotor_ros.graph.compose import VEHICLE_NUC_NODES
    from tiltrotor_ros.graph.processes import GraphStopped, Interrupted, Interruptions, Processes, listener
    from tiltrotor_ros.runtime.rosenv import ensure_local_ros_env

    ensure_local_ros_env()
    from rosgraph_msgs.msg import Clock

    from tiltrotor_ros.nodes.base import stamp_to_ns
    from tiltrotor_ros.nodes.handshake import ReadyGate
    from tiltrotor_ros.nodes.topics import RELIABLE, TOPICS

    procs = Processes()
    clocks: list[int] = []
    stop = None
    t0 = time.monotonic()
    with Interruptions("run") as intr, listener(NUC_LISTENER) as (node, ex):
        sub = node.create_subscription(Clock, TOPICS["clock"], lambda m: clocks.append(stamp_to_ns(m.clock)),
                                       RELIABLE)
        # the world's plant starts only once this subscription matched its /clock publisher (this gate's
        # announcement) and the publisher matched it (graph.await_topic_readers there): every tick is counted
        _ready_gate = ReadyGate(node, "", subscriptions=[sub], peers="", topic_readers="")
        try:
            intr.armed = True
            every = dict.fromkeys(n for chain in VEHICLE_NUC_NODES.values() for n in chain)
            names = [n for n in every if n in nodes]
            if compose:
                procs.start("nuc", ["tiltrotor_ros.graph.compose", ",".join(names)],
                            ["--ros-args", *common, *[a for n in names for a in nodes[n]]])
            else:
                for n in names:
                    procs.start(n, [module_of(n)], ["--ros-args", *common, *nodes[n]])
            seen_plant, last_count, last_tick, next_report = False, 0, time.monotonic(), time.monotonic() + 2.0
            while True:
                intr.check()
                dead = procs.dead()
                if dead:
                    stop = GraphStopped(f"node {dead[0]} exited with {dead[1]}", "node_died", node=dead[0],
                                        exit_code=dead[1])
                    break
                ex.spin_once(timeout_sec=0.05)
                plant_there = node.count_publishers(TOPICS["clock"]) > 0
                if plant_there and not seen_plant:
                    seen_plant = True
                    if progress:
                        print(f"  the world host's plant is there ({', '.join(peers)})", flush=True)
                if not seen_plant and time.monotonic() - t0 > peer_timeout:
                    stop = GraphStopped(f"the world host never appeared: no plant within {peer_timeout:g} s (peers "
                                        f"{', '.join(peers)}); start its side there (scripts/run.sh --host-role "
                                        "world --peers <this host's address> with the same --domain and mission "
                                        "options: trajectory, seed, --viz), check that each host can reach the "
                                        "other's address",
                                        "peer_missing")
                    break
                if seen_plant and not plant_there:
                    break                                  # the plant has ended (or its host went away)
                if len(clocks) != last_count:
                    last_count, last_tick = len(clocks), time.monotonic()
                elif seen_plant and clocks and time.monotonic() - last_tick > stall_timeout:
                    stop = GraphStopped(f"no tick from the world host for {stall_timeout:g} s", "stalled")
                    break
                if progress and clocks and time.monotonic() > next_report:
                    print(f"  sim {clocks[-1] * 1e-9:6.2f} / {duration:g} s (answered on this host)", flush=True)
                    next_report += 2.0
            intr.armed = False
        except Interrupted as exc:
            stop = GraphStopped(f"interrupted by {signal.Signals(exc.signum).name}", "interrupted", signum=exc.signum)
        finally:
            intr.armed = False
            intr.stage = "stopping"
            killed = procs.stop(recorder=None)
    sim = clocks[-1] * 1e-9 if clocks else 0.0
    if stop is not None:
        stop.wall, stop.killed, stop.exit_codes = time.monotonic() - t0, killed, procs.exit_codes()
        stop.msgs = {"ticks": len(clocks), "sim_time_s": sim}
        raise stop
    return {"ticks": len(clocks), "sim_time_s": sim, "completed": sim >= duration - 1e-9,
            "wall_time_s": time.monotonic() - t0}
