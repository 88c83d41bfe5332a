"""A run judged from its bag (graph/judge.py, scripts/bag.sh judge): the judge reproduces the main job's
summary.json, its figures agree with an independent reading of the bag (rosbags' decoder, scipy's rotations),
a bag decodes with the definitions it stores (not the installed ones), and bad input is refused."""

import json
import os
import shutil
import struct
import subprocess
import sys

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader
from scipy.spatial.transform import Rotation

from recorded import WALL_FIELDS
from tiltrotor_ros.graph.judge import FACTS, aligned_quaternions, read
from tiltrotor_ros.bagio.wire import Schema


def bag_tool(*args):
    return subprocess.run([sys.executable, "-m", "tiltrotor_ros.tools.bag_tool", *map(str, args)],
                          capture_output=True, text=True, timeout=120)


@pytest.fixture
def run_copy(short_run, tmp_path):
    out, r = short_run
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    copy = tmp_path / "run"
    shutil.copytree(out, copy)
    return out, copy


def test_judge_reproduces_the_main_jobs_summary(run_copy):
    out, copy = run_copy
    before = json.loads((out / "summary.json").read_text())
    for png in ("tracking.png", "errors.png", "actuators.png"):
        (copy / png).unlink()
    r = bag_tool("judge", copy)
    assert r.returncode == 0, r.stderr
    assert json.loads((copy / "summary.json").read_text()) == before
    assert all((copy / png).stat().st_size > 10_000 for png in ("tracking.png", "errors.png", "actuators.png"))
    assert "501 of 501 ticks compared" in r.stdout and r.stdout.strip().endswith("TRACKED")
    # without the summary it replaces, the facts the bag does not hold are unknown; every figure stays
    (copy / "summary.json").unlink()
    assert bag_tool("judge", copy / "bag" / "bag.mcap", "--no-plots").returncode == 0
    again = json.loads((copy / "summary.json").read_text())
    skip = WALL_FIELDS | set(FACTS)
    assert {k: v for k, v in again.items() if k not in skip} == {k: v for k, v in before.items() if k not in skip}
    assert again["wall_time_s"] is None and again["stopped"] is None


def test_the_judges_figures_agree_with_an_independent_reading_of_the_bag(short_run):
    out, _ = short_run
    s = json.loads((out / "summary.json").read_text())
    truth, ref = {}, {}
    with AnyReader([out / "bag"]) as reader:
        conns = [c for c in reader.connections if c.topic in ("/sim/ground_truth", "/nuc/reference")]
        for c, _, raw in reader.messages(connections=conns):
            m = reader.deserialize(raw, c.msgtype)
            t = m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec
            if c.topic == "/sim/ground_truth":
                p, q = m.pose.pose.position, m.pose.pose.orientation
                truth[t] = ([p.x, p.y, p.z], [q.x, q.y, q.z, q.w])
            else:
                p, q = m.position, m.orientation
                ref[t] = ([p.x, p.y, p.z], [q.x, q.y, q.z, q.w])
    both = sorted(set(truth) & set(ref))
    assert s["ticks_compared"] == s["ticks_flown"] == len(both) == len(truth) == 501
    e = np.array([np.subtract(truth[t][0], ref[t][0]) for t in both])
    assert [s["position_rmse_m"][c] for c in "xyz"] == pytest.approx(np.sqrt((e ** 2).mean(0)), rel=1e-12)
    # the attitude error as an angle of the relative rotation, from rotation matrices
    Rt = Rotation.from_quat([truth[t][1] for t in both]).as_matrix()
    Rr = Rotation.from_quat([ref[t][1] for t in both]).as_matrix()
    cos = (np.einsum("nij,nij->n", Rr, Rt) - 1) / 2
    angle = np.arccos(np.clip(cos, -1, 1))
    assert s["attitude_max_error_rad"] == pytest.approx(angle.max(), rel=1e-6, abs=1e-9)


def test_a_bag_decodes_with_the_definitions_it_stores(tmp_path):
    """A message whose fields were reordered since: decoded with the bag's definition, the fields keep their
    values; with the installed one they would not."""
    old = ("std_msgs/Header header\nstring failsafe\nfloat64 real_time_factor\nuint32 commands_accepted\n"
           "uint8 MODE_LOCKSTEP = 0\nuint8 mode\n"
           "================================================================================\n"
           "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
           "================================================================================\n"
           "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n")
    schema = Schema("tiltrotor_msgs/msg/PlantStatus", old)
    # the CDR bytes of that old layout, written by hand: header (stamp 3.5 s, frame "world"), "off", 2.5, 7, 0
    b = bytearray(b"\x00\x01\x00\x00") + struct.pack("<iI", 3, 500_000_000)
    b += struct.pack("<I", 6) + b"world\x00"
    b += b"\x00" * 2 + struct.pack("<I", 4) + b"off\x00"
    b += b"\x00" * 4 + struct.pack("<d", 2.5) + struct.pack("<I", 7) + b"\x00"
    v = schema.codec.decode(bytes(b))
    assert (v.header.stamp, v.header.frame_id, v.failsafe, v.real_time_factor, v.commands_accepted, v.mode) == \
        (3_500_000_000, "world", "off", 2.5, 7, 0)
    assert schema.constants["tiltrotor_msgs/msg/PlantStatus"] == {"MODE_LOCKSTEP": 0}
    assert schema.codec.encode(v) == bytes(b)


def test_a_cut_bag_is_judged_on_its_complete_chunks_and_says_so(run_copy):
    _, copy = run_copy
    mcap = copy / "bag" / "bag.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) * 2 // 3])
    r = bag_tool("judge", copy, "--no-plots")
    assert r.returncode == 0, r.stderr
    s = json.loads((copy / "summary.json").read_text())
    assert not s["bag_read_complete"] and not s["bag_complete"] and "incomplete" in s["judged_note"]
    # the cut can fall between a tick's ground truth and its reference, which the NUC publishes after it
    assert 0 < s["ticks_compared"] <= s["ticks_flown"] <= s["ticks_compared"] + 3 < 501 and not s["completed"]
    assert "did not reach its end" in s["verdict_reasons"][-1] and "incomplete" in r.stderr


def test_bad_input_is_refused_and_nothing_is_written(run_copy, tmp_path):
    _, copy = run_copy
    before = (copy / "summary.json").read_bytes()
    not_bag = tmp_path / "notabag" / "bag"
    not_bag.mkdir(parents=True)
    (not_bag / "bag.mcap").write_bytes(b"not an mcap file at all")
    (not_bag.parent / "run.json").write_text("{}")
    cases = {tmp_path / "missing": "no such file",
             not_bag.parent: "not a readable MCAP file",
             copy / "bag" / "metadata.yaml": "not a readable MCAP file"}
    for path, fragment in cases.items():
        r = bag_tool("judge", path)
        assert r.returncode == 2 and fragment in r.stderr and "Traceback" not in r.stderr, (path, r.stderr)
    assert not (not_bag.parent / "summary.json").exists()
    # a bag without the topics a verdict needs: the NUC's reference left out
    from tiltrotor_ros.bagio.bag import BagWriter, read_records

    schemas, channels, messages, _ = read_records(copy / "bag" / "bag.mcap")
    d = tmp_path / "noref"
    shutil.copytree(copy, d)
    shutil.rmtree(d / "bag")
    w = BagWriter(d / "bag", "bag")
    for c in channels.values():
        if c.topic != "/nuc/reference":
            w.add_channel(c.topic, schemas[c.schema_id].name, "ros2msg", schemas[c.schema_id].data, "cdr",
                          c.metadata)
    for m in messages:
        if channels[m.channel_id].topic != "/nuc/reference":
            w.write(channels[m.channel_id].topic, bytes(m.data), m.log_time, m.publish_time)
    w.close()
    kept = (d / "summary.json").read_bytes()
    r = bag_tool("judge", d)
    assert r.returncode == 2 and "no /nuc/reference" in r.stderr, r.stderr
    assert (d / "summary.json").read_bytes() == kept
    # a run directory that cannot be written (root writes through permissions: there, a summary.json that is a
    # directory stands for it)
    if os.geteuid() == 0:
        blocked = tmp_path / "blocked"
        shutil.copytree(copy, blocked)
        (blocked / "summary.json").unlink()
        (blocked / "summary.json").mkdir()
        r = bag_tool("judge", blocked)
        assert r.returncode == 2 and "cannot write" in r.stderr and "Traceback" not in r.stderr, r.stderr
        assert not (blocked / "tracking.png").exists() or (blocked / "tracking.png").stat().st_mtime <= \
            (copy / "tracking.png").stat().st_mtime
    else:
        copy.chmod(0o555)
        try:
            r = bag_tool("judge", copy)
            assert r.returncode == 2 and "not writable" in r.stderr and "Traceback" not in r.stderr, r.stderr
        finally:
            copy.chmod(0o755)
    assert (copy / "summary.json").read_bytes() == before


def test_attitudes_through_a_flip_draw_equal_curves():
    """A pitch through 180 deg: scipy gives the flown and the reference quaternions with either sign; aligned,
    the reference is continuous and equal attitudes have equal components."""
    pitch = np.linspace(0, 2 * np.pi, 200)
    R = Rotation.from_euler("y", pitch[:, None])
    q = R.as_quat()
    q_ref = q.copy()
    q_ref[::3] *= -1                                     # the same attitudes, with the other sign at random ticks
    flown = -q                                           # and the flown ones all of the other sign
    a_ref, a = aligned_quaternions(q_ref, flown)
    assert np.allclose(a, a_ref)
    assert np.all(np.einsum("ij,ij->i", a_ref[1:], a_ref[:-1]) > 0)      # no jump between neighbouring ticks


def test_read_streams_only_what_it_keeps(short_run):
    """The judge's reading keeps a few numbers per tick, never the messages: its arrays are the flight's size."""
    out, _ = short_run
    f = read(out / "bag")
    assert f.ticks == 501 and len(f.truth_p) == 3 * 501 and len(f.cmd_speed) == 12 * 501 and f.complete
    assert f.status["commands_accepted"] == 501 and f.status["lockstep"]


@pytest.mark.exclusive
@pytest.mark.full
def test_every_tick_is_judged_in_runs_beside_two_cpu_hogs(tmp_path, runs=10):
    """Judged from the bag, a loaded machine cannot leave ticks unjudged (the live listener it replaced
    compared 491 of 501 ticks under two hogs)."""
    from conftest import SHORT, fly

    wp = tmp_path / "short.yaml"
    wp.write_text(yaml.safe_dump(SHORT))
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        for i in range(runs):
            out = tmp_path / f"run{i}"
            r = fly(wp, out, "--viz", "off")
            assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
            s = json.loads((out / "summary.json").read_text())
            assert s["ticks_compared"] == s["ticks_flown"] == s["commands_accepted"] == 501, (i, s)
    finally:
        for h in hogs:
            h.kill()
            h.wait()
