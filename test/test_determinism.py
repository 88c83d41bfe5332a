"""The recording does not depend on timing: the same seed and arguments give the same bag, message by
message, whether the NUC nodes share one process or each has its own, and with a CPU hog running beside
one of the two runs. Topics compared payload by payload (bytes), in recorded order; /sim/plant_status
field by field except its wall-clock real_time_factor; summary.json except its wall-time fields."""

import subprocess
import sys

import pytest

from conftest import fly
from recorded import WALL_FIELDS, recorded, status_fields


@pytest.mark.exclusive
def test_same_seed_same_recording_in_either_layout_and_under_load(tmp_path, hop_file, hop_seed7):
    out, r = hop_seed7
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    a, sa = recorded(out)
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        r = fly(hop_file, tmp_path / "per_node_loaded", "--seed", "7", "--nuc-process", "per-node")
    finally:
        hog.kill()
        hog.wait()
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    b, sb = recorded(tmp_path / "per_node_loaded")
    assert sorted(a) == sorted(b)
    assert len(a["/clock"]) == 301 and len(set(a["/clock"])) == 301          # every tick once, none twice
    for topic in sorted(a):
        if topic == "/sim/plant_status":
            assert [status_fields(d) for d in a[topic]] == [status_fields(d) for d in b[topic]]
            continue
        assert len(a[topic]) == len(b[topic]), topic
        differ = [i for i, (x, y) in enumerate(zip(a[topic], b[topic])) if x != y]
        assert not differ, f"{topic}: {len(differ)} of {len(a[topic])} payloads differ, first at {differ[0]}"
    assert sa["nuc_process"] == "one" and sb["nuc_process"] == "per-node"
    assert {k: v for k, v in sa.items() if k not in WALL_FIELDS | {"out"}} == \
        {k: v for k, v in sb.items() if k not in WALL_FIELDS | {"out"}}
