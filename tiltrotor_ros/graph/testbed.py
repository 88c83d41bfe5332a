"""Two hosts on one machine, with a link between them: network namespaces "world" and "nuc" (192.0.2.1 and
192.0.2.2, addresses of the documentation range), each joined by a veth pair to a namespace in the middle where
the user-space relay of graph/link.py bridges the two with a link profile. Nothing touches the machine's own
interfaces. Needs root and iproute2 (RuntimeError saying so). Used by the link study (tools/link_study.py) and
its test."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from contextlib import contextmanager
from dataclasses import dataclass, field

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
        for dev in ("vRw", "vRn"):
            _ip("-n", r, "link", "set", dev, "up", "promisc", "on")
        relay = subprocess.Popen(["ip", "netns", "exec", r, sys.executable, "-m", "tiltrotor_ros.tools.link", "relay",
                                  "--profile", profile, "--between", "vRw,vRn", "--seed", str(seed)],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        line = relay.stderr.readline()
        if "relaying" not in line:
            relay.wait(timeout=10)
            raise RuntimeError(f"the relay did not start: {line.strip()} {relay.stderr.read().strip()}")
        yield tb
    finally:
        if relay is not None and relay.poll() is None:
            relay.send_signal(signal.SIGTERM)
            try:
                out, _ = relay.communicate(timeout=10)
                tb.relay = json.loads(out.strip().splitlines()[-1]) if out.strip() else {}
            except (subprocess.TimeoutExpired, ValueError):
                relay.kill()
        for ns in made:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
