"""Two private network namespaces joined by a veth pair and nothing else, for tests that need hosts of their own
(addresses from the 192.0.2.0/24 documentation range; nothing touches the machine's own interfaces). Needs root
and iproute2; :func:`veth_pair` skips the test with the reason where they cannot be made."""

import os
import shutil
import subprocess
import textwrap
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


#: counts, on every interface of this (the root) namespace, UDP frames carrying RTPS (loopback apart from the rest),
#: frames on the other interfaces, and IPv4 frames there from or to the network whose first three bytes argv[1]
#: gives (e.g. 198.18.0: the cluster testbed's; none without it)
CAPTURE = textwrap.dedent("""
    import select, socket, struct, sys
    s = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(0x0003))
    print("ready", flush=True)
    net = bytes(int(x) for x in sys.argv[1].split(".")) if len(sys.argv) > 1 else None
    lo = other = frames = testbed = 0
    while True:
        r, _, _ = select.select([s, sys.stdin], [], [], 60.0)
        if sys.stdin in r:
            break
        if not r:
            continue
        frame, addr = s.recvfrom(65535)
        if addr[0] != "lo":
            frames += 1
        eth = struct.unpack("!H", frame[12:14])[0]
        if net and addr[0] != "lo" and eth == 0x0800 and net in (frame[26:29], frame[30:33]):
            testbed += 1
        if eth == 0x0800 and frame[23] == 17:
            payload = frame[14 + (frame[14] & 0x0F) * 4 + 8:]
        elif eth == 0x86DD and frame[20] == 17:
            payload = frame[14 + 40 + 8:]
        else:
            continue
        if payload[:4] == b"RTPS":
            if addr[0] == "lo":
                lo += 1
            else:
                other += 1
    print(lo, other, frames, testbed, flush=True)
""")


#: a second of ROS traffic on this machine (LOCALHOST): its discovery on loopback proves the capture sees RTPS
TALKER = textwrap.dedent("""
    import time, rclpy
    from std_msgs.msg import String
    rclpy.init()
    node = rclpy.create_node("capture_check")
    pub = node.create_publisher(String, "capture_check", 10)
    end = time.monotonic() + 1.5
    while time.monotonic() < end:
        pub.publish(String(data="x"))
        rclpy.spin_once(node, timeout_sec=0.05)
    rclpy.try_shutdown()
""")


@contextmanager
def captured(net: str | None = None):
    """Count frames on the machine's own interfaces while the block runs (CAPTURE; a TALKER's second of DDS on
    loopback first, which the capture must see): a dict filled on exit with lo (RTPS frames on loopback), rtps (on
    the other interfaces), testbed (frames from or to ``net``, three bytes such as "198.18.0", there) and frames
    (all frames there)."""
    import sys

    counts = {}
    cap = subprocess.Popen([sys.executable, "-c", CAPTURE] + ([net] if net else []), stdin=subprocess.PIPE,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert cap.stdout.readline().strip() == "ready", cap.stderr.read()
        subprocess.run([sys.executable, "-c", TALKER], check=True, capture_output=True, timeout=60)
        yield counts
        cap.stdin.close()
        lo, rtps, frames, testbed = map(int, cap.stdout.readline().split())
        counts.update(lo=lo, rtps=rtps, frames=frames, testbed=testbed)
    finally:
        cap.kill()
        cap.wait(timeout=10)
