"""A recorded run as the tools read it: the bag of a run directory (scripts/run.sh: bag/, run.json), a bag
directory or an .mcap file, with every message's serialized bytes in log-time order. Used by the replay,
the bag tool and the experiments.

A bag recorded before one of its message types changed is read with the definitions it stores: each such
message is decoded with the bag's definition and re-encoded in the installed one, field by field by name
(wire.Migration; a field added since gets its default), so the replay, the snapshot and every reader of the
installed classes take it as a bag of today."""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path


class RecordingError(Exception):
    """Not a readable recording: the message names the file and what to give instead (exit 2)."""


@dataclass
class Recording:
    """A loaded recording (see load): its .mcap file, the run directory and its run.json (None unless the bag is a
    run's), each topic's message type, and every message as (log_time_ns, topic, serialized bytes) in log-time order;
    ``complete`` is False for a bag cut short."""
    path: Path                       # the .mcap file
    run_dir: Path | None             # the scripts/run.sh directory, if BAG is one (run.json, summary.json)
    types: dict[str, str]            # topic -> pkg/msg/Type
    messages: list                   # (log_time_ns, topic, data) in log-time order (stable)
    complete: bool
    run: dict | None = field(default=None)

    def by_topic(self, topic):
        """(log_time_ns, serialized bytes) of every message of ``topic``, in log-time order (empty for a topic the bag
        lacks)."""
        return [(t, d) for t, tp, d in self.messages if tp == topic]

    def decoded(self, topics) -> dict:
        """topic -> its messages (deserialized, log-time order) for each of ``topics`` (a topic the bag lacks
        gets an empty list), one per header stamp: bags of versions that re-sent lockstep ticks hold some
        twice."""
        from rclpy.serialization import deserialize_message

        from tiltrotor_ros.bagio.bag import message_class

        msgs = {t: [] for t in topics}
        seen = {t: set() for t in topics}
        classes = {t: message_class(self.types[t]) for t in topics if t in self.types}
        for _, topic, data in self.messages:
            if topic in classes:
                m = deserialize_message(data, classes[topic])
                st = (m.header.stamp.sec, m.header.stamp.nanosec)
                if st not in seen[topic]:
                    seen[topic].add(st)
                    msgs[topic].append(m)
        return msgs


def locate(path) -> tuple[Path, Path | None]:
    """(the .mcap file, the run directory or None) of a run directory, a bag directory or an .mcap file."""
    p = Path(path)
    if not p.exists():
        raise RecordingError(f"{p}: no such file or directory; give a run directory of scripts/run.sh, its bag/ "
                          "directory or the .mcap file")
    if p.is_dir():
        run_dir = p if (p / "bag").is_dir() else (p.parent if (p.parent / "run.json").is_file() else None)
        d = p / "bag" if (p / "bag").is_dir() else p
        files = sorted(d.glob("*.mcap"))
        if len(files) != 1:
            raise RecordingError(f"{d}: {'no' if not files else len(files)} .mcap file(s) in it; give the .mcap file "
                              "itself")
        return files[0], run_dir
    run_dir = p.parent.parent if (p.parent.parent / "run.json").is_file() else None
    return p, run_dir


def load(path, warn_as="recording") -> Recording:
    """Read a bag (see locate); RecordingError on anything that is not a readable ROS 2 bag. An incomplete
    bag is read as far as its complete chunks go, with a warning that starts with ``warn_as``."""
    from tiltrotor_ros.bagio.bag import read_records

    mcap, run_dir = locate(path)
    try:
        schemas, channels, messages, complete = read_records(mcap)
    except ValueError as exc:
        raise RecordingError(f"{exc}; only the MCAP bags scripts/run.sh writes (ROS 2, cdr) are read") from None
    except OSError as exc:
        raise RecordingError(f"{mcap}: cannot read it ({exc})") from None
    foreign = sorted({f"{c.topic} ({c.message_encoding}"
                      + (f", schema {schemas[c.schema_id].encoding})" if c.schema_id in schemas else ")")
                      for c in channels.values()
                      if c.message_encoding != "cdr" or (c.schema_id in schemas
                                                          and schemas[c.schema_id].encoding != "ros2msg")})
    if foreign:
        raise RecordingError(f"{mcap}: not a ROS 2 bag: channel(s) {', '.join(foreign)}; a recording needs message "
                             "encoding cdr with ros2msg schemas (MCAP profile ros2)")
    if not channels:
        raise RecordingError(f"{mcap}: the bag holds no channel (a recorder stopped before the first message?)")
    types = {c.topic: schemas[c.schema_id].name for c in channels.values() if c.schema_id in schemas}
    topic_of = {cid: c.topic for cid, c in channels.items()}
    migrate = _migrations(mcap, schemas, channels, warn_as)
    msgs = []
    for m in messages:
        if m.channel_id in topic_of:
            data = bytes(m.data)
            if m.channel_id in migrate:
                data = migrate[m.channel_id](data)
                if data is None:
                    continue
            msgs.append((m.log_time, topic_of[m.channel_id], data))
    msgs.sort(key=lambda r: r[0])
    if not complete:
        end = msgs[-1][0] * 1e-9 if msgs else 0.0
        print(f"{warn_as}: warning: {mcap} is incomplete (its recorder was killed?): using the {len(msgs)} "
              f"messages of its complete chunks, up to t = {end:.2f} s", file=sys.stderr, flush=True)
    run = None
    if run_dir is not None and (run_dir / "run.json").is_file():
        run = json.loads((run_dir / "run.json").read_text())
    return Recording(mcap, run_dir, types, msgs, complete, run)


def recorded_params(rec: Recording, extra_files=()):
    """The parameters a recorded run's nodes ran with: the defaults, the run's parameter files and ``-p``
    overrides (run.json ``node_args``), then ``extra_files``; with the node arguments that give them again."""
    import yaml

    from tiltrotor_ros.core import params as P

    common = list((rec.run or {}).get("node_args", []))
    extra = [a for f in extra_files for a in ("--params-file", str(Path(f).resolve()))]
    params = P.load(extra_files=P.files_from_argv(["--ros-args", *common, *extra]))
    overrides, it = {}, iter(common)
    for a in it:
        if a == "-p":
            key, _, value = next(it, "").partition(":=")
            if key in P.SCHEMA:
                overrides[key] = yaml.safe_load(value)
    params = params.with_overrides(overrides, source="run.json") if overrides else params
    return params, common + extra


def _migrations(mcap, schemas, channels, warn_as) -> dict:
    """{channel id: bytes -> installed bytes or None} for the channels whose schema differs from the installed
    definition of their type (wire.Migration), said once per type; a type that is not installed is left as
    recorded."""
    from tiltrotor_ros.bagio.wire import Migration, Schema, WireError

    out, said = {}, set()
    for cid, c in channels.items():
        sc = schemas.get(c.schema_id)
        if sc is None or sc.encoding != "ros2msg":
            continue
        try:
            m = Migration(Schema(sc.name, sc.data.decode()))
        except (ImportError, AttributeError, WireError, NotImplementedError, UnicodeDecodeError, ValueError):
            continue
        if m.identical:
            continue
        if sc.name not in said:
            said.add(sc.name)
            print(f"{warn_as}: {mcap.name} was recorded with an older definition of {sc.name}: read field by field"
                  + (f"; {', '.join(m.added)} added since (defaults)" if m.added else "")
                  + (f"; {', '.join(m.dropped)} dropped since" if m.dropped else ""), file=sys.stderr, flush=True)

        def convert(data, m=m):
            try:
                return m(data)
            except (WireError, ValueError):
                return None

        out[cid] = convert
    return out
