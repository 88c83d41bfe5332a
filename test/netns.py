"""Two private network namespaces joined by a veth pair and nothing else, for tests that need hosts of their own
(addresses from the 192.0.2.0/24 documentation range; nothing touches the machine's own interfaces). Needs root
and iproute2; :func:`veth_pair` skips the test with the reason where they cannot be made."""

import os
import shutil
import subprocess
from contextlib import contextmanager

import pytest

NEEDS_ROOT = pytest.mark.skipif(os.geteuid() != 0 or shutil.which("ip") is None,
                                reason="needs root and iproute2 to create network namespaces")


def sh(*args):
    subprocess.run(args, check=True, capture_output=True, timeout=30)


@contextmanager
def veth_pair(prefix: str, addresses=("192.0.2.1", "192.0.2.2"), default_route_a=False):
    """(namespace A, namespace B, address A, address B): each with lo up and its end of the veth (vA, vB,
    multicast on), removed afterwards."""
    tag = f"{os.getpid() % 100000}"
    a, b = f"{prefix}-a{tag}", f"{prefix}-b{tag}"
    try:
        sh("ip", "netns", "add", a)
        sh("ip", "netns", "add", b)
        sh("ip", "link", "add", "vA", "netns", a, "type", "veth", "peer", "name", "vB", "netns", b)
        for ns, dev, addr in ((a, "vA", addresses[0]), (b, "vB", addresses[1])):
            sh("ip", "-n", ns, "link", "set", "lo", "up")
            sh("ip", "-n", ns, "addr", "add", f"{addr}/24", "dev", dev)
            sh("ip", "-n", ns, "link", "set", dev, "up", "multicast", "on")
        if default_route_a:
            sh("ip", "-n", a, "route", "add", "default", "dev", "vA")   # A looks like a host on a network
    except subprocess.CalledProcessError as e:
        subprocess.run(["ip", "netns", "del", a], capture_output=True)
        subprocess.run(["ip", "netns", "del", b], capture_output=True)
        pytest.skip(f"cannot create network namespaces here: {e.stderr.decode().strip()}")
    try:
        yield a, b, addresses[0], addresses[1]
    finally:
        subprocess.run(["ip", "netns", "del", a], capture_output=True)
        subprocess.run(["ip", "netns", "del", b], capture_output=True)
