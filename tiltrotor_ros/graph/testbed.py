"""Hosts on one machine, made of network namespaces (addresses that exist only inside them; nothing touches the
machine's own interfaces; needs root and iproute2, RuntimeError saying so).

- :func:`linked_hosts`: two hosts, "world" and "nuc" (192.0.2.1 and 192.0.2.2), each joined by a veth pair to a
  namespace in the middle where the user-space relay of graph/link.py bridges the two with a link profile. Used
  by the link study (tools/link_study.py) and its test.
- :func:`cluster_hosts` and :func:`start_ray`: a Ray cluster of a head and workers, for the campaign engine's
  cluster path (test/test_cluster.py)."""

from __future__ import annotations

import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

WORLD_ADDR, NUC_ADDR = "192.0.2.1", "192.0.2.2"


@dataclass
class Testbed:
    """The two-host testbed of :func:`linked_hosts`: the network namespaces of the world, NUC and relay sides, the
    hosts' addresses, and the relay's counts once it has stopped."""

    world: str                          # namespace names
    nuc: str
    relay_ns: str
    world_addr: str = WORLD_ADDR
    nuc_addr: str = NUC_ADDR
    relay: dict = field(default_factory=dict)      # the relay's counts, once it has stopped


def _ip(*args):
    r = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)
    if r.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {r.stderr.strip()}")


#: turns off transmit checksum offload on an interface (ethtool -K DEV tx off, through SIOCETHTOOL with
#: ETHTOOL_STXCSUM): run in the interface's namespace
_TX_CSUM_OFF = ("import array, fcntl, socket, struct, sys\n"
                "value = array.array('I', [0x17, 0])\n"
                "req = struct.pack('16sP', sys.argv[1].encode(), value.buffer_info()[0])\n"
                "sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n"
                "fcntl.ioctl(sock.fileno(), 0x8946, req)\n")


def _tx_checksum_off(ns: str, dev: str) -> None:
    """Make ``dev`` of ``ns`` send TCP and UDP with their checksums computed: a veth leaves them to the receiving
    hardware, which the user-space relay is not (it resends the frame as it read it)."""
    r = subprocess.run(["ip", "netns", "exec", ns, sys.executable, "-c", _TX_CSUM_OFF, dev], capture_output=True,
                       text=True, timeout=30)
    if r.returncode != 0:
        raise RuntimeError(f"cannot turn off checksum offload on {dev} in {ns}: {r.stderr.strip()[-300:]}")


def _start_relay(ns: str, ports: list[str], profile: str, seed: int) -> subprocess.Popen:
    """The user-space relay of graph/link.py between ``ports`` of namespace ``ns`` (set up and promiscuous)."""
    for dev in ports:
        _ip("-n", ns, "link", "set", dev, "up", "promisc", "on")
    relay = subprocess.Popen(["ip", "netns", "exec", ns, sys.executable, "-m", "tiltrotor_ros.tools.link", "relay",
                              "--profile", profile, "--between", ",".join(ports), "--seed", str(seed)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = relay.stderr.readline()
    if "relaying" not in line:
        relay.wait(timeout=10)
        raise RuntimeError(f"the relay did not start: {line.strip()} {relay.stderr.read().strip()}")
    return relay


def _stop_relay(relay: subprocess.Popen | None) -> dict:
    """Stop a relay of :func:`_start_relay`: its counts ({} when there are none)."""
    if relay is None or relay.poll() is not None:
        return {}
    relay.send_signal(signal.SIGTERM)
    try:
        out, _ = relay.communicate(timeout=10)
        return json.loads(out.strip().splitlines()[-1]) if out.strip() else {}
    except (subprocess.TimeoutExpired, ValueError):
        relay.kill()
        return {}


@contextmanager
def linked_hosts(profile: str | None, prefix: str = "trlink", seed: int = 0):
    """A :class:`Testbed` with the relay running ``profile`` (a name of params/links/ or a file) between the two
    hosts, or (None) the two joined by one veth pair, no relay; everything is removed afterwards."""
    if os.geteuid() != 0:
        raise RuntimeError("the two-host testbed makes network namespaces: run it as root")
    tag = os.getpid() % 100000
    w, r, n = f"{prefix}-w{tag}", f"{prefix}-r{tag}", f"{prefix}-n{tag}"
    made, relay = [], None
    tb = Testbed(w, n, r)
    try:
        for ns in (w, r, n):
            _ip("netns", "add", ns)
            made.append(ns)
            _ip("-n", ns, "link", "set", "lo", "up")
        if profile is None:
            _ip("link", "add", "vW", "netns", w, "type", "veth", "peer", "name", "vN", "netns", n)
        else:
            _ip("link", "add", "vW", "netns", w, "type", "veth", "peer", "name", "vRw", "netns", r)
            _ip("link", "add", "vN", "netns", n, "type", "veth", "peer", "name", "vRn", "netns", r)
        subprocess.run(["ip", "netns", "exec", r, "sysctl", "-qw", "net.ipv6.conf.all.disable_ipv6=1"],
                       capture_output=True)
        _ip("-n", w, "addr", "add", f"{WORLD_ADDR}/24", "dev", "vW")
        _ip("-n", n, "addr", "add", f"{NUC_ADDR}/24", "dev", "vN")
        for ns, dev in ((w, "vW"), (n, "vN")):
            _ip("-n", ns, "link", "set", dev, "up")
        if profile is None:
            yield tb
            return
        relay = _start_relay(r, ["vRw", "vRn"], profile, seed)
        yield tb
    finally:
        tb.relay = _stop_relay(relay)
        for ns in made:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)


#: the cluster testbed's addresses: the head, then the workers (198.18.0.0/15, the benchmarking range, inside the
#: namespaces only: a capture on the machine's own interfaces can tell them from the machine's own traffic)
CLUSTER_NET = "198.18.0"
HEAD_HOST = 10


@dataclass
class ClusterBed:
    """The namespaces of :func:`cluster_hosts`: the head's and each worker's, with their addresses, and the one in
    the middle that joins them (a kernel bridge, or the relay of a link profile); ``relay``: the relay's counts,
    once it has stopped."""

    head: str
    workers: list[str]
    middle: str
    head_addr: str
    worker_addrs: list[str]
    scratch: list = field(default_factory=list)     # directories removed with the testbed
    relay: dict = field(default_factory=dict)

    def cut(self, worker: int) -> None:
        """Take worker ``worker``'s (0-based) link down: the node stays up, nothing reaches it."""
        _ip("-n", self.workers[worker], "link", "set", "v0", "down")


@contextmanager
def cluster_hosts(n_workers: int, profile: str | None = None, prefix: str = "trray", seed: int = 0):
    """A :class:`ClusterBed`: a head and ``n_workers`` worker namespaces, each joined by a veth pair to a namespace
    in the middle (addresses CLUSTER_NET.10, .11, ...), where a kernel bridge joins them, or (``profile``: a name of
    params/links/ or a file) the relay of graph/link.py with that profile on every path; everything, and every
    process left in those namespaces, removed afterwards. Nothing touches the machine's own interfaces. Needs root
    and iproute2."""
    if os.geteuid() != 0:
        raise RuntimeError("the cluster testbed makes network namespaces: run it as root")
    tag = os.getpid() % 100000
    names = [f"{prefix}-h{tag}"] + [f"{prefix}-w{i}{tag}" for i in range(1, n_workers + 1)]
    addrs = [f"{CLUSTER_NET}.{HEAD_HOST + i}" for i in range(n_workers + 1)]
    middle = f"{prefix}-m{tag}"
    made, bed, relay = [], None, None
    try:
        for ns in (middle, *names):
            _ip("netns", "add", ns)
            made.append(ns)
            _ip("-n", ns, "link", "set", "lo", "up")
        if profile is None:
            _ip("-n", middle, "link", "add", "br0", "type", "bridge")
            _ip("-n", middle, "link", "set", "br0", "up")
        else:
            subprocess.run(["ip", "netns", "exec", middle, "sysctl", "-qw", "net.ipv6.conf.all.disable_ipv6=1"],
                           capture_output=True)
        ports = [f"p{i}" for i in range(len(names))]
        for ns, addr, port in zip(names, addrs, ports):
            _ip("link", "add", "v0", "netns", ns, "type", "veth", "peer", "name", port, "netns", middle)
            if profile is None:
                _ip("-n", middle, "link", "set", port, "master", "br0")
                _ip("-n", middle, "link", "set", port, "up")
            _ip("-n", ns, "addr", "add", f"{addr}/24", "dev", "v0")
            _ip("-n", ns, "link", "set", "v0", "up")
            if profile is not None:
                _tx_checksum_off(ns, "v0")
        if profile is not None:
            relay = _start_relay(middle, ports, profile, seed)
        bed = ClusterBed(names[0], names[1:], middle, addrs[0], addrs[1:])
        yield bed
    finally:
        counts = _stop_relay(relay)
        if bed is not None:
            bed.relay = counts
        for ns in made:
            kill_namespace(ns)
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        for d in bed.scratch if bed is not None else ():
            shutil.rmtree(d, ignore_errors=True)


def namespace_pids(ns: str) -> list[int]:
    """The processes whose network namespace is ``ns``."""
    r = subprocess.run(["ip", "netns", "pids", ns], capture_output=True, text=True, timeout=30)
    return [int(p) for p in r.stdout.split() if p.isdigit()]


def kill_namespace(ns: str) -> list[int]:
    """SIGKILL every process of namespace ``ns`` (a host lost at once): their PIDs."""
    pids = namespace_pids(ns)
    for p in pids:
        try:
            os.kill(p, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return pids


RAY_PORT = 6379


def _in_ns(ns: str, before: str, script: str, env: dict, mounts=(), timeout=120) -> subprocess.CompletedProcess:
    """Run bash ``before``, then ``script``, in namespace ``ns``; with ``mounts`` made between the two, in a mount
    namespace of its own ((None, path): an empty private tmpfs over path; (src, path): a bind mount)."""
    mnt = "".join(f"mount -t tmpfs tmpfs {shlex.quote(dst)} && " if src is None else
                  f"mount --bind {shlex.quote(src)} {shlex.quote(dst)} && " for src, dst in mounts)
    cmd = ["ip", "netns", "exec", ns] + (["unshare", "-m", "--propagation", "private"] if mounts else [])
    return subprocess.run(cmd + ["bash", "-c", f"{before} && {mnt}{script}"], env=env, capture_output=True,
                          text=True, timeout=timeout)


def start_ray(bed: ClusterBed, root, home, worker_cpus: int = 1, mounts: dict | None = None) -> dict:
    """Start Ray on the testbed as docs/campaigns.md tells users to: from the project's environment (scripts/env.sh),
    usage statistics off, token authentication with a token made on the head (``ray get-auth-token --generate``,
    ~/.ray/auth_token) and copied into every other node's ~/.ray/, no dashboard; the head with no CPU (it runs
    the campaign), each worker with ``worker_cpus``. The hosts of a real cluster have homes and temporary
    directories of their own: here each node gets ``home``/<node>/ as HOME and a --temp-dir of its own under
    /tmp (Ray's socket paths must stay short).
    ``mounts``: {worker index: [(src or None, path), ...]} for a worker that sees the file system otherwise
    (:func:`_in_ns`; made after env.sh, before ray start). The environment to run the campaign's driver with (in
    ``bed.head``)."""
    root, home = Path(root), Path(home)
    base = {k: v for k, v in os.environ.items() if not k.startswith("RAY_") and k not in (
        "ROS_DOMAIN_ID", "TILTROTOR_DOMAIN_LOCK_FD")}       # each node's env.sh reserves a domain of its own
    base.update(RAY_USAGE_STATS_ENABLED="0", RAY_AUTH_MODE="token")
    env_sh = f"source {shlex.quote(str(root / 'scripts' / 'env.sh'))} >/dev/null"
    nodes = [("head", bed.head, bed.head_addr)] + [(f"worker{i + 1}", ns, a)
                                                    for i, (ns, a) in enumerate(zip(bed.workers, bed.worker_addrs))]
    envs = {}
    scratch = Path(tempfile.mkdtemp(prefix="trray-", dir="/tmp"))
    bed.scratch.append(scratch)
    for name, _, _ in nodes:
        (home / name / ".ray").mkdir(parents=True, exist_ok=True)
        envs[name] = dict(base, HOME=str(home / name))
    r = subprocess.run(["bash", "-c", env_sh + " && ray get-auth-token --generate >/dev/null"], env=envs["head"],
                       capture_output=True, text=True, timeout=120)
    token = home / "head" / ".ray" / "auth_token"
    if r.returncode != 0 or not token.is_file():
        raise RuntimeError(f"ray get-auth-token --generate: {r.stderr.strip()[-500:]}")
    for i, (name, ns, addr) in enumerate(nodes):
        if name == "head":
            cmd = (f"ray start --head --node-ip-address {addr} --port {RAY_PORT} --include-dashboard false "
                   f"--num-cpus 0 --temp-dir {scratch / name}")
        else:
            shutil.copy(token, home / name / ".ray" / "auth_token")
            cmd = (f"ray start --address {bed.head_addr}:{RAY_PORT} --num-cpus {worker_cpus} "
                   f"--temp-dir {scratch / name}")
        r = _in_ns(ns, env_sh, cmd, envs[name], (mounts or {}).get(i - 1, ()) if i else ())
        if r.returncode != 0:
            raise RuntimeError(f"ray start on {name} ({ns}): {(r.stderr or r.stdout).strip()[-800:]}")
    return envs["head"]
