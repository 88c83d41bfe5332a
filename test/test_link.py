"""The link between two hosts (graph/link.py, graph/testbed.py): profiles are validated; the user-space relay
gives the delay, serialisation time and loss its profile asks for, measured by UDP echoes between two network
namespaces of this test; and the graph split over two hosts records, in lockstep across a lossy, jittery link,
exactly what one host records (reliable delivery and the lockstep protocol make timing irrelevant)."""

import json
import os
import statistics
import subprocess
import sys
import textwrap

import pytest
import yaml

from netns import NEEDS_ROOT
from recorded import WALL_FIELDS, recorded, status_fields
from tiltrotor_ros.runtime.errors import ParameterError
from tiltrotor_ros.graph.link import library, load_link, netem_command

ECHO = textwrap.dedent("""
    import socket
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("0.0.0.0", 9999))
    s.settimeout(30)
    while True:
        d, a = s.recvfrom(4096)
        s.sendto(d, a)
""")
PING = textwrap.dedent("""
    import json, socket, sys, time
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.settimeout(float(sys.argv[4]))
    rtt, lost = [], 0
    for i in range(int(sys.argv[2])):
        t = time.monotonic()
        s.sendto(i.to_bytes(4, "big") + b"x" * (int(sys.argv[3]) - 4), (sys.argv[1], 9999))
        try:
            while int.from_bytes(s.recvfrom(4096)[0][:4], "big") != i:
                pass
            rtt.append((time.monotonic() - t) * 1e3)
        except socket.timeout:
            lost += 1
    print(json.dumps({"rtt_ms": rtt, "lost": lost}))
""")


def _profile(tmp_path, **kw):
    doc = {"name": "t", "latency_ms": 0.0, "jitter_ms": 0.0, "loss_percent": 0.0, "bandwidth_mbit": 1000.0, **kw}
    p = tmp_path / f"link_{len(list(tmp_path.iterdir()))}.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


def test_profiles_are_validated_naming_the_file_and_field(tmp_path):
    assert {"wired", "wifi", "bad-wifi"} <= set(library())
    assert load_link("wifi").latency_ms == 3.0
    for bad, fragment in (({"loss_percent": 120.0}, "loss_percent = 120.0"), ({"latency_ms": "fast"}, "latency_ms"),
                          ({"colour": 1}, "unknown field(s) colour")):
        p = _profile(tmp_path, **bad)
        with pytest.raises(ParameterError) as e:
            load_link(p)
        assert fragment in str(e.value) and str(p) in str(e.value)
    p = tmp_path / "short.yaml"
    p.write_text("latency_ms: 1.0\n")
    with pytest.raises(ParameterError, match="missing field"):
        load_link(p)
    with pytest.raises(ParameterError, match="no such file"):
        load_link("no-such-profile")
    assert netem_command(load_link("wifi"), "eth1") == [
        "tc", "qdisc", "replace", "dev", "eth1", "root", "netem", "delay", "3ms", "1.5ms", "distribution", "normal",
        "loss", "0.5%", "rate", "50mbit"]


def _echo(profile, n, size, timeout):
    from tiltrotor_ros.graph.testbed import linked_hosts

    with linked_hosts(str(profile), prefix="trrelay") as tb:
        echo = subprocess.Popen(["ip", "netns", "exec", tb.nuc, sys.executable, "-c", ECHO])
        try:
            r = subprocess.run(["ip", "netns", "exec", tb.world, sys.executable, "-c", PING, tb.nuc_addr, str(n),
                                str(size), str(timeout)], capture_output=True, text=True, timeout=120)
        finally:
            echo.kill()
            echo.wait()
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout), tb.relay


@pytest.mark.exclusive
@NEEDS_ROOT
def test_the_relay_delays_serialises_and_drops_as_its_profile_says(tmp_path):
    # 10 ms each way and 1 Mbit/s: a 1000-byte datagram (1042 bytes on the wire) takes 8.3 ms to send each way
    got, relay = _echo(_profile(tmp_path, latency_ms=10.0, bandwidth_mbit=1.0), 60, 1000, 0.5)
    assert got["lost"] == 0 and relay["forwarded_dropped"]["vRw>vRn"][1] == 0
    wire = 2 * 1042 * 8 / 1e6 * 1e3
    median = statistics.median(got["rtt_ms"])
    assert 20.0 + wire <= median < 20.0 + wire + 4.0, median
    # 20 % lost each way: 36 % of the round trips (binomial, 200 tries: 3.4 % standard deviation)
    got, relay = _echo(_profile(tmp_path, latency_ms=1.0, loss_percent=20.0), 200, 64, 0.05)
    assert 0.26 < got["lost"] / 200 < 0.46, got["lost"]
    dropped = sum(d for _, d in relay["forwarded_dropped"].values())
    total = sum(f + d for f, d in relay["forwarded_dropped"].values())
    assert 0.14 < dropped / total < 0.26


@NEEDS_ROOT
def test_over_wifi_two_hosts_still_record_what_one_host_records(tmp_path, hop_file, hop_seed7):
    """Lockstep over the wifi profile (3 +- 1.5 ms, 0.5 % lost): slower, but every payload the same."""
    from tiltrotor_ros.graph.testbed import linked_hosts

    one, r = hop_seed7
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    args = [sys.executable, "-m", "tiltrotor_ros.tools.mission", "--trajectory", str(hop_file), "--seed", "7",
            "--domain", os.environ["ROS_DOMAIN_ID"], "--link", "wifi"]
    with linked_hosts("wifi", prefix="trwifi") as tb:
        nuc = subprocess.Popen(["ip", "netns", "exec", tb.nuc, *args, "--host-role", "nuc", "--peers", tb.world_addr],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        world = subprocess.run(["ip", "netns", "exec", tb.world, *args, "--host-role", "world", "--peers",
                                tb.nuc_addr, "--out", str(tmp_path / "wifi")], capture_output=True, text=True,
                               timeout=300)
        nout, nerr = nuc.communicate(timeout=120)
    assert world.returncode == 0, world.stdout[-2000:] + world.stderr[-3000:]
    assert nuc.returncode == 0, nout[-2000:] + nerr[-3000:]
    assert sum(d for _, d in tb.relay["forwarded_dropped"].values()) > 0      # frames were lost on the way
    a, sa = recorded(one)
    b, sb = recorded(tmp_path / "wifi")
    assert sorted(a) == sorted(b)
    for topic in sorted(a):
        if topic == "/sim/plant_status":
            assert [status_fields(d) for d in a[topic]] == [status_fields(d) for d in b[topic]]
        else:
            assert a[topic] == b[topic], topic
    assert sb["link"] == load_link("wifi").as_dict() and sa["link"] is None
    host = {"host_role", "peers", "out", "link"}
    assert {k: v for k, v in sa.items() if k not in WALL_FIELDS | host} == \
        {k: v for k, v in sb.items() if k not in WALL_FIELDS | host}
