"""MCAP bags in the rosbag2 layout, written from serialized (CDR) messages; no rclpy.

A bag is a directory holding ``<name>.mcap`` (profile ``ros2``, message encoding ``cdr``, schema
encoding ``ros2msg`` with the full concatenated definition, ``offered_qos_profiles`` in each channel's
metadata) and a rosbag2 ``metadata.yaml`` beside it, so that ``ros2 bag info/play``, Foxglove and
independent readers (mcap_ros2, rosbags) open it. Chunks are compressed (zstd) and written as they
fill: a recorder killed without finishing leaves a file readable up to its last complete chunk, which
``scripts/bag.sh repair`` (tools/bag_tool.py) rewrites into a complete one (docs/bags.md).

A finished file also holds what rosbag2's own MCAP storage writes: a metadata record named ``rosbag2``
whose ``serialized_metadata`` is the YAML of the bag's metadata (metadata.yaml without its
``rosbag2_bagfile_information`` key), so the file alone describes the bag; and its summary has a summary
offset only for the groups it holds (the mcap Writer also writes ones for empty groups, which MCAP
validators report as errors).
"""

from __future__ import annotations

import os
import re
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.exceptions import EndOfFile, InvalidMagic
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import MCAP0_MAGIC, CompressionType, Writer

from tiltrotor_ros.bagio.wire import message_class  # noqa: F401  (part of this module's interface)

__all__ = ["BagWriter", "message_definition", "read_records", "scan", "Scan", "has_footer", "bag_info",
           "write_metadata_yaml", "cdr_stamp_ns", "message_class", "PRIMITIVES", "ROSBAG2_METADATA"]

#: name of the metadata record rosbag2's MCAP storage writes, and its key (rosbag2_storage_mcap)
ROSBAG2_METADATA = ("rosbag2", "serialized_metadata")

PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
              "uint32", "int64", "uint64", "string", "wstring"}
_SEP = "=" * 80


def cdr_stamp_ns(data: bytes) -> int:
    """The time (ns) at the start of a CDR-encoded message that begins with a builtin_interfaces/Time:
    a std_msgs/Header's stamp, or a rosgraph_msgs/Clock. Read in place, nothing is deserialised."""
    order = "<" if data[1] == 1 else ">"          # CDR encapsulation header: 0x0001 little endian
    sec, nsec = struct.unpack_from(order + "iI", data, 4)
    return sec * 1_000_000_000 + nsec


def _msg_file(pkg: str, name: str) -> Path:
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        f = Path(prefix) / "share" / pkg / "msg" / f"{name}.msg"
        if f.is_file():
            return f
    raise FileNotFoundError(f"no definition of {pkg}/msg/{name} under AMENT_PREFIX_PATH "
                            f"({os.environ.get('AMENT_PREFIX_PATH', '')!r}); source scripts/env.sh")


def _dependencies(pkg: str, text: str) -> list[tuple[str, str]]:
    deps = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        token = line.split()[0]
        if "=" in line[len(token):]:
            continue                                  # a constant: primitive by definition
        base = re.sub(r"\[.*\]$", "", token)          # arrays: T[], T[3], T[<=3]
        base = re.sub(r"<=\d+$", "", base)             # bounded strings: string<=5
        if base in PRIMITIVES:
            continue
        if "/" in base:
            parts = base.split("/")
            deps.append((parts[0], parts[-1]))
        else:
            deps.append((pkg, base))
    return deps


def message_definition(type_name: str) -> str:
    """The rosbag2 ``ros2msg`` text of ``pkg/msg/Type``: its .msg file, then every type it uses (depth
    first, once each) after a line of '=' and ``MSG: pkg/msg/Type``."""
    pkg, _, name = type_name.split("/")
    out, seen = [], set()

    def visit(p, n, top):
        key = f"{p}/msg/{n}"
        if key in seen:
            return
        seen.add(key)
        text = _msg_file(p, n).read_text()
        out.append(text if top else f"{_SEP}\nMSG: {key}\n{text}")
        for dp, dn in _dependencies(p, text):
            visit(dp, dn, False)

    visit(pkg, name, True)
    return "\n".join(s.rstrip("\n") for s in out) + "\n"


def qos_yaml(profiles: list[dict]) -> str:
    """rosbag2's ``offered_qos_profiles`` text for a list of QoS dicts."""
    return yaml.safe_dump(profiles, sort_keys=False)


def bag_info(topics: list[dict], counts: list[int], t0: int, t1: int, file_name: str) -> dict:
    """The rosbag2 metadata (metadata.yaml's ``rosbag2_bagfile_information``, version 5) of a one-file bag:
    ``topics`` are rosbag2 topic dicts (name, type, serialization_format, offered_qos_profiles),
    ``counts`` their message counts, t0/t1 the first and last log times (ns)."""
    n = sum(counts)
    return {"version": 5, "storage_identifier": "mcap",
            "duration": {"nanoseconds": t1 - t0}, "starting_time": {"nanoseconds_since_epoch": t0},
            "message_count": n,
            "topics_with_message_count": [{"topic_metadata": t, "message_count": c} for t, c in zip(topics, counts)],
            "compression_format": "", "compression_mode": "",
            "relative_file_paths": [file_name],
            "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": t0},
                       "duration": {"nanoseconds": t1 - t0}, "message_count": n}]}


def write_metadata_yaml(directory, info: dict) -> Path:
    """Write ``info`` (see bag_info) to ``directory``/metadata.yaml, under the key ``rosbag2_bagfile_information``;
    returns the file's path."""
    path = Path(directory) / "metadata.yaml"
    path.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False))
    return path


class BagWriter:
    """Writes one bag directory; call ``close()`` (idempotent) to finish the file and metadata.yaml.

    A topic's schema and channel go into the file with its first message (add_topic only declares it),
    so the file never holds a channel without a message after it; a topic that never got one is in
    neither the file nor metadata.yaml. ``suffix`` writes the file under a temporary name
    (``<name>.mcap<suffix>``) while metadata names ``<name>.mcap`` (bag repair renames it)."""

    def __init__(self, directory, name: str | None = None, chunk_size: int = 256 * 1024, *, suffix: str = "",
                 profile: str = "ros2", library: str = "tiltrotor_ros"):
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.name = name or self.dir.name
        self.path = self.dir / f"{self.name}.mcap"
        self.file = self.path.with_name(self.path.name + suffix)
        if self.file.exists():
            raise FileExistsError(f"{self.file} exists; choose another output directory (nothing was overwritten)")
        self._f = open(self.file, "x+b")
        self._w = Writer(self._f, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._w.start(profile=profile, library=library)
        self._schema_ids: dict[tuple, int] = {}
        self._declared: dict[str, tuple] = {}          # topic -> (schema key, message encoding, channel metadata)
        self._channels: dict[str, int] = {}            # topic -> channel id, once in the file
        self._topics: dict[str, dict] = {}
        self._count: dict[str, int] = {}
        self._t0 = self._t1 = None
        self.closed = False

    def add_topic(self, topic: str, type_name: str, qos_profiles: list[dict]) -> None:
        """Declare a ROS 2 topic (cdr messages, its ros2msg definition from AMENT_PREFIX_PATH)."""
        if topic in self._declared:
            return
        self.add_channel(topic, type_name, "ros2msg", message_definition(type_name).encode(), "cdr",
                         {"offered_qos_profiles": qos_yaml(qos_profiles)})

    def add_channel(self, topic: str, schema_name: str, schema_encoding: str, schema_data: bytes,
                    message_encoding: str, metadata: dict[str, str]) -> None:
        """Declare a topic with its schema and channel given as they are to be written (a copy of another
        file's)."""
        if topic in self._declared:
            return
        self._declared[topic] = ((schema_name, schema_encoding, bytes(schema_data)), message_encoding, dict(metadata))

    def has_topic(self, topic: str) -> bool:
        """Whether ``topic`` has been declared (add_topic or add_channel), with or without a message written."""
        return topic in self._declared

    def _register(self, topic: str) -> int:
        schema, encoding, metadata = self._declared[topic]
        if schema == ("", "", b""):
            self._schema_ids[schema] = 0                 # a channel without a schema
        elif schema not in self._schema_ids:
            self._schema_ids[schema] = self._w.register_schema(name=schema[0], encoding=schema[1], data=schema[2])
        self._channels[topic] = self._w.register_channel(topic=topic, message_encoding=encoding,
                                                         schema_id=self._schema_ids[schema], metadata=metadata)
        self._topics[topic] = {"name": topic, "type": schema[0], "serialization_format": encoding,
                               "offered_qos_profiles": metadata.get("offered_qos_profiles", "")}
        self._count[topic] = 0
        return self._channels[topic]

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None,
              sequence: int | None = None) -> None:
        """Write one message of a declared topic: ``data`` its serialized bytes, logged at ``log_time_ns`` (ns); the
        publish time defaults to the log time and ``sequence`` to the topic's number of messages so far. The topic's
        schema and channel go into the file with its first message; a topic never declared raises KeyError."""
        ch = self._channels.get(topic) or self._register(topic)
        self._w.add_message(channel_id=ch, log_time=int(log_time_ns),
                            publish_time=int(log_time_ns if publish_time_ns is None else publish_time_ns),
                            data=bytes(data), sequence=self._count[topic] if sequence is None else int(sequence))
        self._count[topic] += 1
        t = int(log_time_ns)
        self._t0 = t if self._t0 is None else min(self._t0, t)
        self._t1 = t if self._t1 is None else max(self._t1, t)

    def flush(self) -> None:
        """Write the chunk in progress and everything buffered to the file (it then survives a kill of this
        process: read_records and ``scripts/bag.sh repair`` recover it)."""
        if not self.closed:
            self._w.flush()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record (the ``rosbag2`` one is written by close())."""
        self._w.add_metadata(name, data)

    def add_attachment(self, a: Attachment) -> None:
        """Write an Attachment record (e.g. one read from another file) with its create and log times, name, media type
        and data."""
        self._w.add_attachment(create_time=a.create_time, log_time=a.log_time, name=a.name,
                               media_type=a.media_type, data=a.data)

    @property
    def message_count(self) -> int:
        """The number of messages written so far, all topics."""
        return sum(self._count.values())

    @property
    def topic_counts(self) -> dict[str, int]:
        """{topic: messages written so far} of each topic that has one."""
        return dict(self._count)

    def info(self) -> dict:
        """The bag's rosbag2 metadata (see bag_info) as of now."""
        return bag_info(list(self._topics.values()), list(self._count.values()), self._t0 or 0, self._t1 or 0,
                        self.path.name)

    def close(self, metadata_yaml: bool = True) -> None:
        """Finish the file (the rosbag2 metadata record, summary, footer) and write metadata.yaml (unless
        ``metadata_yaml`` is false: then ``write_metadata_yaml()`` does it)."""
        if self.closed:
            return
        try:
            self._w.add_metadata(ROSBAG2_METADATA[0],
                                 {ROSBAG2_METADATA[1]: yaml.safe_dump(self.info(), sort_keys=False)})
            self._w.finish()
            _drop_empty_summary_offsets(self._f)
        finally:
            self._f.close()
            self.closed = True
        if metadata_yaml:
            self.write_metadata_yaml()

    def write_metadata_yaml(self) -> Path:
        """Write the bag's metadata.yaml as of now (see info) into its directory, as ``close(metadata_yaml=False)``
        leaves to the caller; returns the file's path."""
        return write_metadata_yaml(self.dir, self.info())

    def discard(self) -> None:
        """Close without finishing and delete this writer's file (nothing else)."""
        if not self._f.closed:
            self._f.close()
        self.closed = True
        self.file.unlink(missing_ok=True)


_FOOTER = struct.Struct("<BQQQI")                       # opcode, length 20, summary_start, summary_offset_start, crc


def _drop_empty_summary_offsets(f) -> None:
    """Remove the summary offset records of empty groups from a just finished MCAP file (open for reading
    and writing) and re-write its footer (summary CRC). The mcap 1.6 Writer writes an offset for every
    group it knows (attachment and metadata indexes, and with no message the schema, channel and chunk
    index groups), empty or not; the MCAP spec's validators flag those as pointing to no group."""
    f.flush()
    end = f.seek(0, os.SEEK_END)
    footer_at = end - len(MCAP0_MAGIC) - _FOOTER.size
    f.seek(footer_at)
    opcode, length, summary_start, offsets_start, crc = _FOOTER.unpack(f.read(_FOOTER.size))
    if opcode != Opcode.FOOTER or length != 20 or not offsets_start:
        raise RuntimeError(f"{f.name}: unexpected footer written by the mcap Writer")
    f.seek(offsets_start)
    raw = f.read(footer_at - offsets_start)
    kept, i = [], 0
    while i < len(raw):                                 # SummaryOffset: opcode, length, group opcode, start, length
        op, n = struct.unpack_from("<BQ", raw, i)
        rec = raw[i:i + 9 + n]
        if op != Opcode.SUMMARY_OFFSET:
            raise RuntimeError(f"{f.name}: unexpected record {op:#x} among the summary offsets")
        if struct.unpack_from("<Q", rec, 18)[0] > 0:
            kept.append(rec)
        i += 9 + n
    if len(kept) * 26 == len(raw):
        return
    offsets = b"".join(kept)
    new_offsets_start = offsets_start if offsets else 0
    f.seek(summary_start)
    summary = f.read(offsets_start - summary_start)
    prefix = struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, new_offsets_start)
    new_crc = zlib.crc32(prefix, zlib.crc32(offsets, zlib.crc32(summary))) if crc else 0
    f.seek(offsets_start)
    f.write(offsets + prefix + struct.pack("<I", new_crc) + MCAP0_MAGIC)
    f.truncate()
    f.flush()


def has_footer(path) -> bool:
    """Whether an MCAP file ends with a Footer record and the closing magic (a finished file)."""
    with open(path, "rb") as f:
        size = f.seek(0, os.SEEK_END)
        if size < 2 * len(MCAP0_MAGIC) + _FOOTER.size:
            return False
        f.seek(size - len(MCAP0_MAGIC) - _FOOTER.size)
        tail = f.read()
    return tail[-8:] == MCAP0_MAGIC and tail[0] == Opcode.FOOTER and struct.unpack_from("<Q", tail, 1)[0] == 20


class _Exact:
    """A file whose reads give every byte asked for or raise EndOfFile. (The mcap reader's own stream
    passes a short read on: a file cut inside a record's length or time fields then fails in struct.)"""

    def __init__(self, f):
        self._f = f
        self.pos = 0

    def read(self, n: int = -1) -> bytes:
        data = self._f.read(n)
        if n is not None and 0 <= n != len(data):
            raise EndOfFile()
        self.pos += len(data)
        return data


@dataclass
class Scan:
    """What an MCAP file holds, read front to back (see scan)."""
    path: Path
    size: int
    header: Header | None = None
    schemas: dict = field(default_factory=dict)      # id -> Schema
    channels: dict = field(default_factory=dict)     # id -> Channel, in the order met
    messages: list = field(default_factory=list)     # Message, in file order (unless scan() got on_message)
    counts: dict = field(default_factory=dict)       # channel id -> messages read
    last_time: dict = field(default_factory=dict)    # channel id -> largest log time read
    metadata: list = field(default_factory=list)     # Metadata records
    attachments: list = field(default_factory=list)  # Attachment records
    chunks: int = 0                                  # complete chunks read
    data_end: bool = False                           # the data section's end was read
    footer: bool = False                             # the footer was read
    complete: bool = False                           # through the footer and the closing magic
    end: int = 0                                     # bytes read as complete records
    stop: str = ""                                   # why the reading stopped before the footer
    lost: list = field(default_factory=list)         # chunks on disk whose messages are not readable
    orphans: int = 0                                 # messages of a channel the file does not define

    @property
    def message_count(self) -> int:
        """The number of messages read, all channels (orphans not counted)."""
        return sum(self.counts.values())


class _NotMcap(ValueError):
    pass


def _lost_record(f, at: int, size: int, exc: Exception) -> tuple[str, dict | None]:
    """What the unreadable bytes from ``at`` on are: (description, lost chunk or None)."""
    f.seek(at)
    head = f.read(9 + 24)
    try:
        name = Opcode(head[0]).name
    except ValueError:
        name = f"unknown (opcode {head[0]:#x})"
    if len(head) < 9:
        what = f"the file ends {len(head)} byte(s) into a {name} record at byte {at}, inside its length"
        return what, ({"offset": at, "length": None, "bytes_on_disk": 0, "reason": "cut"}
                      if head[0] == Opcode.CHUNK else None)
    opcode, length = struct.unpack_from("<BQ", head)
    on_disk = size - at - 9
    if on_disk >= length:
        return (f"the {name} record at byte {at} is unreadable ({type(exc).__name__}: {exc})", None)
    what = f"the file ends inside a {name} record at byte {at} ({on_disk} of its {length} bytes on disk)"
    if opcode != Opcode.CHUNK:
        return what, None
    lost = {"offset": at, "length": length, "bytes_on_disk": max(on_disk, 0), "reason": "cut"}
    if len(head) >= 9 + 24:
        lost["start_ns"], lost["end_ns"], lost["uncompressed_size"] = struct.unpack_from("<QQQ", head, 9)
    return what, lost


def scan(path, on_message=None) -> Scan:
    """Read an MCAP file front to back with the mcap library's streaming reader, as far as it holds
    complete records: a file without a footer (a killed recorder) or cut anywhere gives what its complete
    records hold. Each chunk is checked (CRC of its uncompressed data) and decompressed on its own: one
    that fails is listed in ``lost`` and the reading goes on; a chunk cut by the end of the file is lost
    whole (its messages are compressed together). ``on_message(message, channel, schema)`` is called for
    every readable message instead of keeping them in ``messages``. A file that does not start with the
    MCAP magic and a Header record raises ValueError naming it."""
    path = Path(path)
    s = Scan(path=path, size=path.stat().st_size)

    def message(m: Message):
        ch = s.channels.get(m.channel_id)
        if ch is None:
            s.orphans += 1
            return
        s.counts[m.channel_id] = s.counts.get(m.channel_id, 0) + 1
        s.last_time[m.channel_id] = max(s.last_time.get(m.channel_id, m.log_time), m.log_time)
        if on_message is None:
            s.messages.append(m)
        else:
            on_message(m, ch, s.schemas.get(ch.schema_id))

    def inner(r):
        if isinstance(r, Schema):
            s.schemas.setdefault(r.id, r)
        elif isinstance(r, Channel):
            s.channels.setdefault(r.id, r)
        elif isinstance(r, Message):
            message(r)

    with open(path, "rb") as f:
        src = _Exact(f)
        reader = StreamReader(src, skip_magic=False, emit_chunks=True, record_size_limit=max(s.size, 1))
        try:
            for r in reader.records:
                if s.header is None:
                    if not isinstance(r, Header):
                        raise _NotMcap(f"{path}: not a readable MCAP file (its first record is "
                                         f"{type(r).__name__}, not a Header)")
                    s.header = r
                elif isinstance(r, Chunk):
                    try:
                        records = breakup_chunk(r, validate_crc=True)
                    except Exception as exc:  # noqa: BLE001 - a damaged chunk: its messages are lost, go on
                        s.lost.append({"offset": s.end, "length": src.pos - s.end - 9, "reason": str(exc),
                                       "start_ns": r.message_start_time, "end_ns": r.message_end_time})
                    else:
                        for rr in records:
                            inner(rr)
                        s.chunks += 1
                elif isinstance(r, Metadata):
                    s.metadata.append(r)
                elif isinstance(r, Attachment):
                    s.attachments.append(r)
                elif isinstance(r, DataEnd):
                    s.data_end = True
                elif isinstance(r, Footer):
                    s.footer = True
                elif not s.data_end:
                    inner(r)                     # (the summary repeats the schemas and channels)
                s.end = src.pos
            s.complete = True
        except _NotMcap:
            raise
        except Exception as exc:  # noqa: BLE001 - EndOfFile, or garbage where a record should be
            if s.header is None:
                why = ("it does not start with the MCAP magic" if isinstance(exc, InvalidMagic) else
                       "shorter than the MCAP magic" if s.size < len(MCAP0_MAGIC) else
                       "no complete Header record after the magic")
                raise _NotMcap(f"{path}: not a readable MCAP file ({s.size} bytes: {why})") from None
            if s.footer:
                s.stop = f"the file does not end with the MCAP magic after its footer (byte {s.end})"
            elif s.end >= s.size:
                s.stop = f"the file ends after its last complete record (byte {s.end}), without a footer"
            else:
                s.stop, lost = _lost_record(f, s.end, s.size, exc)
                if lost:
                    s.lost.append(lost)
    return s


def read_records(path):
    """(schemas {id: Schema}, channels {id: Channel}, messages [Message], complete) of an MCAP file, read
    front to back (see scan). A file cut short (a killed recorder) gives what its complete chunks hold and
    ``complete`` False; a file that is not MCAP at all raises ValueError naming it."""
    s = scan(path)
    return s.schemas, s.channels, s.messages, s.complete
