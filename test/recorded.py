"""Reading a run back for comparisons: every topic's payloads in recorded order, the summary, and the plant
status without its wall-clock field (test_determinism, test_two_hosts)."""

import json

from rclpy.serialization import deserialize_message

from tiltrotor_msgs.msg import PlantStatus
from tiltrotor_ros.bagio.bag import read_records

#: summary.json fields that report the wall clock (documented in docs/runs.md)
WALL_FIELDS = {"wall_time_s", "real_time_factor", "tick_lag_s", "nuc_process"}


def recorded(out):
    """({topic: [payload bytes in recorded order]}, summary.json) of run directory ``out`` (its bag complete)."""
    _, channels, messages, complete = read_records(out / "bag" / "bag.mcap")
    assert complete
    by_topic: dict[str, list[bytes]] = {}
    for m in messages:
        by_topic.setdefault(channels[m.channel_id].topic, []).append(bytes(m.data))
    return by_topic, json.loads((out / "summary.json").read_text())


def status_fields(data: bytes) -> dict:
    """A /sim/plant_status payload's fields, its wall-clock real_time_factor aside."""
    m = deserialize_message(data, PlantStatus)
    return {f: getattr(m, f) for f in m.get_fields_and_field_types() if f != "real_time_factor"}
