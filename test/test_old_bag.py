"""A run recorded by an earlier version (bags/reference/old_run: its /pixhawk/actuator_state has two fields
fewer than today's ActuatorState) is judged, replayed and drawn: every reader decodes it with the definitions
the bag stores, not with the installed classes."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tiltrotor_ros.bagio import wire
from tiltrotor_ros.bagio.bag import read_records
from tiltrotor_ros.bagio.recording import load

FIXTURE = Path(__file__).resolve().parents[1] / "bags" / "reference" / "old_run"


def tool(module, *args, timeout=300):
    return subprocess.run([sys.executable, "-m", f"tiltrotor_ros.tools.{module}", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def old_run(tmp_path):
    d = tmp_path / "old_run"
    shutil.copytree(FIXTURE, d)
    return d


def test_the_fixture_is_an_older_layout():
    """The premise: the installed codec cannot read the fixture's actuator states, the bag's own schema can."""
    schemas, channels, messages, complete = read_records(FIXTURE / "bag" / "bag.mcap")
    assert complete and (FIXTURE / "bag" / "bag.mcap").stat().st_size < 2_000_000
    ch = next(c for c in channels.values() if c.topic == "/pixhawk/actuator_state")
    data = next(bytes(m.data) for m in messages if m.channel_id == ch.id)
    with pytest.raises(wire.WireError):
        wire.codec("tiltrotor_msgs/msg/ActuatorState").decode(data)
    sc = schemas[ch.schema_id]
    m = wire.Migration(wire.Schema(sc.name, sc.data.decode()))
    assert not m.identical and m.added == ["command_stamp", "command_flown"] and m.dropped == []
    old = m.schema.codec.decode(data)
    new = wire.codec("tiltrotor_msgs/msg/ActuatorState").decode(m(data))
    assert new.header == old.header and (new.rotor_speed == old.rotor_speed).all()
    assert (new.tilt_angle == old.tilt_angle).all() and (new.tilt_rate == old.tilt_rate).all()
    assert new.command_stamp == 0 and new.command_flown is False


def test_an_old_run_is_judged(old_run):
    before = json.loads((old_run / "summary.json").read_text())
    r = tool("bag_tool", "judge", old_run)
    assert r.returncode == 0, r.stderr
    s = json.loads((old_run / "summary.json").read_text())
    assert s["ticks_compared"] == s["ticks_flown"] == before["ticks_compared"]
    assert s["verdict"] == before["verdict"] == "tracked" and s["completed"]
    for c in "xyz":
        assert s["position_rmse_m"][c] == pytest.approx(before["position_rmse_m"][c], rel=1e-9)
    assert s["attitude_max_error_rad"] == pytest.approx(before["attitude_max_error_rad"], rel=1e-9)
    assert (old_run / "tracking.png").stat().st_size > 10_000


def test_an_old_run_is_read_with_its_definitions_and_replayed(old_run, tmp_path):
    rec = load(old_run)
    states = rec.decoded(["/pixhawk/actuator_state"])["/pixhawk/actuator_state"]
    assert len(states) == json.loads((old_run / "summary.json").read_text())["ticks_compared"]
    assert all(not m.command_flown for m in states) and max(max(m.rotor_speed) for m in states) > 100
    r = tool("replay", old_run, "--nuc", "--out", tmp_path / "replay")
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    assert "older definition of tiltrotor_msgs/msg/ActuatorState" in r.stderr
    c = json.loads((tmp_path / "replay" / "compare.json").read_text())
    o = c["outputs"]["/pixhawk/actuator_command"]
    assert c["ticks"] == len(states) and o["compared"] >= len(states) - 5


def test_an_old_run_is_drawn(old_run):
    r = tool("bag_tool", "snapshot", old_run, "--out", old_run / "snap.png")
    assert r.returncode == 0, r.stderr
    assert (old_run / "snap.png").stat().st_size > 10_000


def test_a_migration_moves_fields_by_name_converts_numbers_and_drops_what_went():
    """An older ControllerStatus: strings first, a float32 error, a field since removed, none of today's
    counters: re-encoded, each field keeps its value under its name, the new ones get their defaults, and the
    installed codec reads the result."""
    old = ("std_msgs/Header header\nstring controller\nfloat32 position_error\nfloat64 attitude_error\n"
           "int32 retired_counter\nuint8 mode\n"
           "================================================================================\n"
           "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n")
    schema = wire.Schema("tiltrotor_msgs/msg/ControllerStatus", old)
    m = wire.Migration(schema)
    assert set(m.added) == {"states_rejected", "references_rejected", "integrators_saturated", "reason"}
    assert m.dropped == ["retired_counter"]
    header = wire.codec("std_msgs/msg/Header").view(7_250_000_000, "world")
    data = schema.codec.encode(schema.codec.view(header, "pid", 0.5, 0.25, 9, 1))
    v = wire.codec("tiltrotor_msgs/msg/ControllerStatus").decode(m(data))
    assert (v.header, v.controller, v.position_error, v.attitude_error, v.mode) == (header, "pid", 0.5, 0.25, 1)
    assert (v.states_rejected, v.references_rejected, v.integrators_saturated, v.reason) == (0, 0, False, "")
