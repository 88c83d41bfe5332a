"""A graph that spans two hosts (graph/hosts.py), on two network namespaces this test makes (a veth pair with
addresses of its own, test/netns.py): the world side in one, the NUC side in the other. Its recording equals the
one-host run of the same seed (conftest hop_seed7), payload by payload (the plant status's wall-clock real-time
factor aside); not one DDS packet appears on the machine's own interfaces meanwhile (captured; the capture
proves itself on a LOCALHOST talker's loopback traffic); its NUC side starts before its link is up and waits for
the network; a side whose peer never comes, or that has no network toward it, ends with the reason, naming who
or what is missing."""

import json
import os
import subprocess
import sys
import time

import pytest

from netns import CAPTURE, NEEDS_ROOT, TALKER, veth_pair
from recorded import WALL_FIELDS, recorded, status_fields

pytestmark = NEEDS_ROOT

def _mission(*args, ns=None, timeout=300):
    cmd = [sys.executable, "-m", "tiltrotor_ros.tools.mission", *args]
    return subprocess.Popen((["ip", "netns", "exec", ns] if ns else []) + cmd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _finish(p, timeout=300):
    out, err = p.communicate(timeout=timeout)
    return p.returncode, out, err


def test_two_hosts_record_what_one_host_records_and_nothing_leaves_the_machine(tmp_path, hop_file, hop_seed7):
    one, r = hop_seed7
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    mission = ["--trajectory", str(hop_file), "--seed", "7"]
    domain = os.environ["ROS_DOMAIN_ID"]
    cap = subprocess.Popen([sys.executable, "-c", CAPTURE], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    try:
        assert cap.stdout.readline().strip() == "ready", cap.stderr.read()
        subprocess.run([sys.executable, "-c", TALKER], check=True, capture_output=True, timeout=60)
        with veth_pair("trhost") as (world_ns, nuc_ns, world_addr, nuc_addr):
            # the NUC side starts before its link is up: it waits for the network before any node exists
            # (hosts.await_network; a participant made without carrier would announce no reachable address
            # and never be found, even once the link is up)
            subprocess.run(["ip", "-n", nuc_ns, "link", "set", "vB", "down"], check=True)
            nuc = _mission(*mission, "--host-role", "nuc", "--peers", world_addr, "--domain", domain, ns=nuc_ns)
            line = nuc.stdout.readline()
            assert line.startswith(f"  waiting for the network: no route toward {world_addr}"), line
            subprocess.run(["ip", "-n", nuc_ns, "link", "set", "vB", "up"], check=True)
            world = _mission(*mission, "--host-role", "world", "--peers", nuc_addr, "--domain", domain,
                             "--out", str(tmp_path / "two"), ns=world_ns)
            wcode, wout, werr = _finish(world)
            ncode, nout, nerr = _finish(nuc)
        cap.stdin.close()
        lo, other, frames, _ = map(int, cap.stdout.readline().split())
    finally:
        cap.kill()
        cap.wait(timeout=10)
    assert wcode == 0, wout[-2000:] + werr[-3000:]
    assert ncode == 0, nout[-2000:] + nerr[-3000:]
    assert nout.strip().splitlines()[-1].startswith("nuc: answered 301 ticks up to t = 3.00 s")
    assert "FATAL" not in nerr + werr and "Traceback" not in nerr + werr
    # the capture saw the talker's discovery on loopback, and nothing of the two-host run anywhere else
    assert lo > 0, "the capture saw no RTPS on loopback: it would miss DDS traffic"
    assert other == 0, f"{other} RTPS packets on the machine's own interfaces ({frames} frames there in all)"
    a, sa = recorded(one)
    b, sb = recorded(tmp_path / "two")
    assert sorted(a) == sorted(b) and len(a["/clock"]) == 301
    for topic in sorted(a):
        if topic == "/sim/plant_status":
            assert [status_fields(d) for d in a[topic]] == [status_fields(d) for d in b[topic]]
        else:
            assert a[topic] == b[topic], topic
    assert (sa["host_role"], sb["host_role"], sb["peers"]) == ("all", "world", [nuc_addr])
    host = {"host_role", "peers", "out"}
    assert {k: v for k, v in sa.items() if k not in WALL_FIELDS | host} == \
        {k: v for k, v in sb.items() if k not in WALL_FIELDS | host}


@pytest.mark.parametrize("role", ["world", "nuc"])
def test_a_side_whose_peer_never_comes_says_who_is_missing(tmp_path, hop_file, role):
    with veth_pair("trlone") as (here, _, _, there):
        args = ["--trajectory", str(hop_file), "--host-role", role, "--peers", there, "--domain",
                os.environ["ROS_DOMAIN_ID"], "--peer-timeout", "4"]
        code, out, err = _finish(_mission(*args, *(["--out", str(tmp_path / "run")] if role == "world" else []),
                                          ns=here), timeout=120)
    last = out.strip().splitlines()[-1]
    assert code == 1 and "Traceback" not in err and "FATAL" not in err, out[-2000:] + err[-3000:]
    assert last.startswith("STOPPED: the other host never appeared" if role == "world" else
                           "STOPPED: the world host never appeared"), last
    assert there in last and "within 4 s" in last
    if role == "world":
        assert all(n in last for n in ("estimator", "controller", "allocator", "trajectory"))
        s = json.loads((tmp_path / "run" / "summary.json").read_text())
        assert s["completed"] is False and s["stopped"]["kind"] == "peer_missing" and s["bag_complete"]


def _toward(ns, peer, expect, timeout=10.0):
    """network_toward(peer) in ``ns`` once ``expect``(interface, what) holds (a link's carrier follows its
    state with a delay: right after veth_pair, vB was still without carrier), else the last answer."""
    end = time.monotonic() + timeout
    while True:
        r = subprocess.run(["ip", "netns", "exec", ns, sys.executable, "-c", "import sys; from tiltrotor_ros.graph."
                            "hosts import network_toward; print(*network_toward(sys.argv[1]), sep='|')", peer],
                           capture_output=True, text=True, timeout=60, check=True)
        name, what = r.stdout.strip().split("|")
        if expect(name, what) or time.monotonic() > end:
            return name, what
        time.sleep(0.2)


def test_the_network_toward_a_peer_is_judged_by_the_route_and_the_interface():
    """network_toward, on links this test sets: up, down at the other end only (this end up without carrier),
    down at this end (no route), and a peer that is not on any network here."""
    with veth_pair("trnet") as (a, b, addr_a, addr_b):
        assert _toward(b, addr_a, lambda n, w: n == "vB") == ("vB", f"{addr_a} through vB ({addr_b})")
        subprocess.run(["ip", "-n", a, "link", "set", "vA", "down"], check=True)
        name, what = _toward(b, addr_a, lambda n, w: n == "None")
        assert name == "None" and what == f"the interface toward {addr_a}, vB ({addr_b}), is up but not running " \
                                          "(no carrier)", what
        subprocess.run(["ip", "-n", b, "link", "set", "vB", "down"], check=True)
        name, what = _toward(b, addr_a, lambda n, w: w.startswith("no route"))
        assert name == "None" and what.startswith(f"no route toward {addr_a}"), what
        name, what = _toward(a, "198.51.100.7", lambda n, w: True)
        assert name == "None" and what.startswith("no route toward 198.51.100.7"), what


def test_a_side_without_a_network_says_so_and_starts_nothing(tmp_path, hop_file):
    with veth_pair("trnonet") as (_, nuc_ns, world_addr, _):
        subprocess.run(["ip", "-n", nuc_ns, "link", "set", "vB", "down"], check=True)
        code, out, err = _finish(_mission("--trajectory", str(hop_file), "--host-role", "nuc", "--peers", world_addr,
                                          "--domain", os.environ["ROS_DOMAIN_ID"], "--peer-timeout", "3",
                                          ns=nuc_ns), timeout=60)
    last = out.strip().splitlines()[-1]
    assert code == 1 and last.startswith("STOPPED: no network toward the other host within 3 s: no route toward "
                                         f"{world_addr}") and last.endswith("nothing was started"), out + err
    assert "[INFO]" not in out + err and "Traceback" not in err, out + err
