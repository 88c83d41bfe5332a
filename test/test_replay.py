"""Replay (scripts/replay.sh): a recorded run re-published on its timeline; the Pixhawk/Vicon side
replayed into live NUC nodes reproduces the recorded outputs exactly, and a changed parameter does
not; missing, foreign and truncated bags."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from mcap.writer import Writer
from rosgraph_msgs.msg import Clock

from graph import Listener
from tiltrotor_ros.bagio.bag import has_footer
from tiltrotor_ros.nodes.base import stamp_to_ns

HOP = {"name": "hop", "description": "test: a 0.2 m hop",
       "waypoints": [{"t": 0.0, "position": [0.0, 0.0, 1.0]}, {"t": 2.0, "position": [0.2, 0.0, 1.1]},
                     {"t": 3.0, "position": [0.2, 0.0, 1.1]}]}


def replay(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "tiltrotor_ros.tools.replay", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A 3 s mission of the whole graph (PID, so the controller status carries integrator state)."""
    tmp = tmp_path_factory.mktemp("replay")
    wp = tmp / "hop.yaml"
    wp.write_text(yaml.safe_dump(HOP))
    r = subprocess.run([sys.executable, "-m", "tiltrotor_ros.tools.mission", "--trajectory", str(wp), "--controller",
                        "pid", "--out", str(tmp / "run")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    return tmp / "run"


def test_nuc_replay_reproduces_the_recorded_outputs_exactly(run, tmp_path):
    r = replay(run, "--nuc", "--out", tmp_path / "all", "--check")
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    c = json.loads((tmp_path / "all" / "compare.json").read_text())
    assert c["identical"] and c["run_json"] and c["ticks"] == 301
    for topic in ("/nuc/odometry", "/nuc/acceleration", "/nuc/jerk_command", "/pixhawk/actuator_command",
                  "/nuc/allocation_status", "/nuc/controller_status", "/nuc/estimator_status"):
        o = c["outputs"][topic]
        assert o["compared"] >= 295 and o["identical"] == o["compared"], (topic, o)
    assert (tmp_path / "all" / "replay.png").stat().st_size > 10_000
    # the re-run's own bag: every replayed tick and every output
    meta = yaml.safe_load((tmp_path / "all" / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts["/pixhawk/imu"] >= 301 and counts["/pixhawk/actuator_command"] >= 301


def test_estimator_replay_with_another_parameter_differs_and_check_says_so(run, tmp_path):
    same = replay(run, "--nuc", "--nodes", "estimator", "--out", tmp_path / "same", "--check")
    assert same.returncode == 0, same.stderr[-3000:]
    other = tmp_path / "other.yaml"
    other.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"estimator": {"mocap_position_std": 2.0e-3}}}}))
    r = replay(run, "--nuc", "--nodes", "estimator", "--out", tmp_path / "other", "--params-file", other, "--check")
    assert r.returncode == 1 and "NOT identical" in r.stdout, r.stdout[-2000:] + r.stderr[-2000:]
    o = json.loads((tmp_path / "other" / "compare.json").read_text())["outputs"]["/nuc/odometry"]
    d = max(v for k, v in o["max_abs_difference"].items() if k.startswith("pose.pose.position."))
    assert o["identical"] < o["compared"] and 0 < d < 0.05, o


def test_play_republishes_every_tick_on_the_recorded_timeline(run):
    listener = Listener({"/clock": Clock}, name="replay_listener")
    try:
        listener.announce_when_matched()
        p = subprocess.Popen([sys.executable, "-m", "tiltrotor_ros.tools.replay", str(run / "bag"), "--rate", "2",
                              "--await-ready", "replay_listener"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             text=True)
        assert listener.follow(p, 120.0, "the replay to end") == 0, p.stdout.read()
    finally:
        listener.close()
    got = [stamp_to_ns(m.clock) for m in listener.msgs["/clock"]]
    assert got == sorted(got) and sorted(set(got)) == [k * 10_000_000 for k in range(301)]
    out = p.stdout.read()
    assert "done:" in out and "rate" in out


def test_bad_bags_are_refused_with_the_reason(tmp_path):
    r = replay(tmp_path / "nothing_here")
    assert r.returncode == 2 and "nothing_here: no such file or directory" in r.stderr
    (tmp_path / "junk.mcap").write_bytes(b"\x89MCAP0\r\n but not really")
    r = replay(tmp_path / "junk.mcap")
    assert r.returncode == 2 and "junk.mcap: not a readable MCAP" in r.stderr
    with open(tmp_path / "foreign.mcap", "wb") as f:           # an MCAP of JSON messages, not ROS 2
        w = Writer(f)
        w.start(profile="", library="test")
        sid = w.register_schema(name="Pose", encoding="jsonschema", data=b"{}")
        cid = w.register_channel(topic="/pose", message_encoding="json", schema_id=sid)
        w.add_message(channel_id=cid, log_time=0, data=b"{}", publish_time=0)
        w.finish()
    r = replay(tmp_path / "foreign.mcap")
    assert r.returncode == 2 and "not a ROS 2 bag" in r.stderr and "/pose (json" in r.stderr


def test_a_truncated_bag_replays_what_it_holds(run, tmp_path):
    mcap = next((run / "bag").glob("*.mcap"))
    cut = tmp_path / "cut" / "bag"
    cut.mkdir(parents=True)
    data = mcap.read_bytes()
    (cut / "bag.mcap").write_bytes(data[:len(data) // 2])       # what a killed recorder leaves
    shutil.copy(run / "run.json", cut.parent / "run.json")
    r = replay(cut.parent, "--nuc", "--nodes", "estimator", "--out", tmp_path / "out", "--check")
    assert r.returncode == 0 and "is incomplete" in r.stderr, r.stdout[-2000:] + r.stderr[-2000:]
    c = json.loads((tmp_path / "out" / "compare.json").read_text())
    assert not c["complete_bag"] and 50 < c["ticks"] < 301 and c["identical"]
    # the replayed answers cover exactly the ticks the bag still holds: compared against the recording
    assert c["outputs"]["/nuc/estimator_status"]["compared"] == c["ticks"]


def _children(pid: int) -> list[int]:
    """The live processes whose parent is ``pid`` (from /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(stat[1]) == pid:
                out.append(int(d.name))
    return out


def test_ctrl_c_stops_the_live_nodes_and_finishes_the_replayed_bag(run, tmp_path):
    """SIGINT to the terminal's process group: only the replay gets it (its nodes run in sessions of their
    own), stops them, finishes its bag and exits 130."""
    out = tmp_path / "int"
    p = subprocess.Popen([sys.executable, "-m", "tiltrotor_ros.tools.replay", str(run), "--nuc", "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 120
    nodes = []
    while len(nodes) < 3 and time.monotonic() < deadline and p.poll() is None:
        nodes = _children(p.pid)                          # the three live nodes have started
        time.sleep(0.05)
    assert len(nodes) == 3, (nodes, p.poll())
    time.sleep(1.0)
    os.killpg(p.pid, signal.SIGINT)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 130, stdout[-2000:] + stderr[-3000:]
    assert "replay: interrupted by SIGINT" in stderr and "Traceback" not in stderr, stderr[-3000:]
    for pid in nodes:                                     # stopped (and reaped), not left behind
        assert not Path(f"/proc/{pid}").exists() or "Z" in Path(f"/proc/{pid}/stat").read_text().split()[2]
    assert has_footer(out / "bag" / "bag.mcap")
