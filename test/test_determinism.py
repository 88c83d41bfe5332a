"""The recording does not depend on timing: the same seed and arguments give the same bag, message by
message, whether the NUC nodes share one process or each has its own, and with a CPU hog running beside
one of the two runs. Topics compared payload by payload (bytes), in recorded order; /sim/plant_status
field by field except its wall-clock real_time_factor; summary.json except its wall-time fields."""

import json
import subprocess
import sys

import yaml
from rclpy.serialization import deserialize_message

from tiltrotor_ros.bag import read_records
from tiltrotor_msgs.msg import PlantStatus

HOP = {"name": "hop", "description": "test: a 0.3 m hop with a 20 deg roll",
       "waypoints": [{"t": 0.0, "position": [0.0, 0.0, 1.0], "rpy_deg": [0, 0, 0]},
                     {"t": 2.0, "position": [0.3, 0.0, 1.1], "rpy_deg": [20, 0, 0]},
                     {"t": 3.0, "position": [0.3, 0.0, 1.1]}]}

#: summary.json fields that report the wall clock (documented in docs/runs.md)
WALL_FIELDS = {"wall_time_s", "real_time_factor", "tick_lag_s", "nuc_process"}


def _fly(wp, out, layout, hog=False):
    hogp = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if hog else None
    try:
        r = subprocess.run([sys.executable, "-m", "tiltrotor_ros.tools.mission", "--trajectory", str(wp), "--seed", "7",
                            "--out", str(out), "--nuc-process", layout], capture_output=True, text=True, timeout=400)
    finally:
        if hogp is not None:
            hogp.kill()
            hogp.wait()
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    _, channels, messages, complete = read_records(out / "bag" / "bag.mcap")
    assert complete
    by_topic: dict[str, list[bytes]] = {}
    for m in messages:
        by_topic.setdefault(channels[m.channel_id].topic, []).append(bytes(m.data))
    return by_topic, json.loads((out / "summary.json").read_text())


def _status_fields(data: bytes) -> dict:
    m = deserialize_message(data, PlantStatus)
    return {f: getattr(m, f) for f in m.get_fields_and_field_types() if f != "real_time_factor"}


def test_same_seed_same_recording_in_either_layout_and_under_load(tmp_path):
    wp = tmp_path / "hop.yaml"
    wp.write_text(yaml.safe_dump(HOP))
    a, sa = _fly(wp, tmp_path / "one", "one")
    b, sb = _fly(wp, tmp_path / "per_node_loaded", "per-node", hog=True)
    assert sorted(a) == sorted(b)
    assert len(a["/clock"]) == 301 and len(set(a["/clock"])) == 301          # every tick once, none twice
    for topic in sorted(a):
        if topic == "/sim/plant_status":
            assert [_status_fields(d) for d in a[topic]] == [_status_fields(d) for d in b[topic]]
            continue
        assert len(a[topic]) == len(b[topic]), topic
        differ = [i for i, (x, y) in enumerate(zip(a[topic], b[topic])) if x != y]
        assert not differ, f"{topic}: {len(differ)} of {len(a[topic])} payloads differ, first at {differ[0]}"
    assert sa["nuc_process"] == "one" and sb["nuc_process"] == "per-node"
    assert {k: v for k, v in sa.items() if k not in WALL_FIELDS | {"out"}} == \
        {k: v for k, v in sb.items() if k not in WALL_FIELDS | {"out"}}
