"""Bags that independent tools accept, and scripts/bag.sh repair: bags written by the recorder's own
writing code (tiltrotor_ros.bagio.bag.BagWriter) are cut at seeded random byte offsets and repaired; what is
checked is read with readers that share no code with the repair: mcap's indexed (summary) reader, rosbags,
the chunk records parsed from the uncut file, and the summary section parsed here with struct."""

import random
import struct
import subprocess
from collections import Counter
from io import BytesIO
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import breakup_chunk
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from std_msgs.msg import String

from tiltrotor_ros.bagio.bag import BagWriter
from tiltrotor_ros.tools.bag_tool import main

ROOT = Path(__file__).resolve().parents[1]
MAGIC = b"\x89MCAP0\r\n"
QOS = [{"history": 1, "depth": 100, "reliability": 1, "durability": 2, "deadline": {"sec": 0, "nsec": 0},
        "lifespan": {"sec": 0, "nsec": 0}, "liveliness": 1, "liveliness_lease_duration": {"sec": 0, "nsec": 0},
        "avoid_ros_namespace_conventions": False}]


def build_bag(directory, n=400, seed=0, close=True):
    """Three topics at different rates, messages of varying sizes (random text), small chunks."""
    rng = np.random.default_rng(seed)
    bag = BagWriter(directory, chunk_size=3000)
    bag.add_topic("/nuc/odometry", "nav_msgs/msg/Odometry", QOS)
    bag.add_topic("/log", "std_msgs/msg/String", QOS)
    bag.add_topic("/late", "std_msgs/msg/String", QOS)
    for k in range(n):
        t = k * 10_000_000
        o = Odometry()
        o.header.stamp.sec, o.header.stamp.nanosec = divmod(t, 1_000_000_000)
        o.pose.pose.position.x = float(rng.normal())
        bag.write("/nuc/odometry", serialize_message(o), t + 7, t, sequence=1000 + 2 * k)   # published before logged
        if k % 3 == 0:
            bag.write("/log", serialize_message(String(data="x" * int(rng.integers(0, 900)))), t + 1)
        if k > n // 2 and k % 7 == 0:                  # a topic whose channel first appears late in the file
            bag.write("/late", serialize_message(String(data=str(k))), t + 2)
    if close:
        bag.close()
    return bag


def chunks_of(path):
    """[(start, end, [(topic, log_time, publish_time, sequence, data)])] of a finished file, from its chunk
    indexes, each chunk record parsed on its own with the mcap library's record code."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        topics = {c.id: c.topic for c in summary.channels.values()}
        out = []
        for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            f.seek(ci.chunk_start_offset + 9)
            body = f.read(ci.chunk_length - 9)
            recs = breakup_chunk(Chunk.read(ReadDataStream(BytesIO(body))), validate_crc=True)
            out.append((ci.chunk_start_offset, ci.chunk_start_offset + ci.chunk_length,
                        [(topics[m.channel_id], m.log_time, m.publish_time, m.sequence, m.data)
                         for m in recs if hasattr(m, "log_time")]))
    return out


def summary_groups(path):
    """(groups {opcode: (start, length)}, summary offsets [(opcode, start, length)]) of a finished file,
    parsed from its footer and summary section with struct (the MCAP spec's layout)."""
    data = Path(path).read_bytes()
    assert data[-8:] == MAGIC
    opcode, length, summary_start, offsets_start, _ = struct.unpack_from("<BQQQI", data, len(data) - 8 - 29)
    assert opcode == 0x02 and length == 20 and summary_start and offsets_start
    groups, runs, i = {}, [], summary_start
    while i < offsets_start:
        op, n = struct.unpack_from("<BQ", data, i)
        if runs and runs[-1][0] == op:
            runs[-1][2] = i + 9 + n
        else:
            assert op not in groups, f"summary records of opcode {op:#x} are not grouped"
            runs.append([op, i, i + 9 + n])
            groups[op] = None
        i += 9 + n
    assert i == offsets_start
    groups = {op: (start, end - start) for op, start, end in runs}
    offsets = []
    while i < len(data) - 8 - 29:
        op, n = struct.unpack_from("<BQ", data, i)
        assert op == 0x0E
        offsets.append(struct.unpack_from("<BQQ", data, i + 9))
        i += 9 + n
    return groups, offsets


def check_validator_clean(path):
    """What `pymcap-cli doctor` checks about summary offsets: one for each summary group, each pointing at
    exactly its group (none for an empty one); and the rosbag2 metadata record, parseable."""
    groups, offsets = summary_groups(path)
    assert sorted((op, s, n) for op, s, n in offsets) == sorted((op, s, n) for op, (s, n) in groups.items())
    assert all(n > 0 for _, _, n in offsets)
    assert 0x0B in groups and 0x0D in groups and 0x0A not in groups      # statistics, metadata index, no attachment
    with open(path, "rb") as f:
        md = [m for m in make_reader(f).iter_metadata()]
    assert [m.name for m in md] == ["rosbag2"] and list(md[0].metadata) == ["serialized_metadata"]
    return yaml.safe_load(md[0].metadata["serialized_metadata"])


def check_complete_bag(bag_dir, expected):
    """A complete bag directory holding exactly ``expected`` (topic, log, publish, sequence, data), read by
    mcap's indexed reader and by rosbags; its statistics, metadata.yaml and rosbag2 record agree."""
    mcap = bag_dir / f"{bag_dir.name}.mcap"
    with open(mcap, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and len(summary.chunk_indexes) > 0     # read through the indexes
        got = [(c.topic, m.log_time, m.publish_time, m.sequence, m.data) for _, c, m in reader.iter_messages()]
    key = lambda r: (r[1], r[0], r[3])                                  # noqa: E731
    assert sorted(got, key=key) == sorted(expected, key=key)
    counts = Counter(r[0] for r in expected)
    st = summary.statistics
    assert st.message_count == len(expected)
    assert {summary.channels[c].topic: n for c, n in st.channel_message_counts.items()} == counts
    assert (st.message_start_time, st.message_end_time) == (min(r[1] for r in expected), max(r[1] for r in expected))
    assert st.chunk_count == len(summary.chunk_indexes) and st.channel_count == len(summary.channels) == len(counts)
    assert st.metadata_count == 1 and st.attachment_count == 0
    meta = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == len(expected) and meta["relative_file_paths"] == [mcap.name]
    assert {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]} == counts
    assert meta["starting_time"]["nanoseconds_since_epoch"] == st.message_start_time
    assert meta["duration"]["nanoseconds"] == st.message_end_time - st.message_start_time
    assert check_validator_clean(mcap) == meta                       # the file alone describes the bag
    with AnyReader([bag_dir]) as r:
        by_topic = {}
        for conn, t, raw in r.messages():
            by_topic.setdefault(conn.topic, []).append((t, bytes(raw)))
    assert by_topic == {tp: sorted((r[1], r[4]) for r in expected if r[0] == tp) for tp in counts}


def test_a_finished_bag_has_no_summary_offset_for_an_empty_group_and_its_rosbag2_record(tmp_path):
    bag = build_bag(tmp_path / "bag")
    expected = [r for _, _, msgs in chunks_of(tmp_path / "bag" / "bag.mcap") for r in msgs]
    assert len(expected) == bag.message_count == 400 + 134 + 29
    check_complete_bag(tmp_path / "bag", expected)
    # the record is enough to rebuild metadata.yaml: rosbags reads the bag with that one
    (tmp_path / "bag" / "metadata.yaml").unlink()
    with open(tmp_path / "bag" / "bag.mcap", "rb") as f:
        text = next(make_reader(f).iter_metadata()).metadata["serialized_metadata"]
    info = {"rosbag2_bagfile_information": yaml.safe_load(text)}
    (tmp_path / "bag" / "metadata.yaml").write_text(yaml.safe_dump(info))
    with AnyReader([tmp_path / "bag"]) as r:
        assert sum(1 for _ in r.messages()) == len(expected)
    # a bag that got no message (a topic declared, none written): still no offset of an empty group, no
    # channel in the summary that the data section lacks
    bag = BagWriter(tmp_path / "empty")
    bag.add_topic("/x", "std_msgs/msg/String", QOS)
    bag.close()
    groups, offsets = summary_groups(tmp_path / "empty" / "empty.mcap")
    assert set(groups) == {0x0B, 0x0D} and sorted(op for op, _, _ in offsets) == [0x0B, 0x0D]
    with open(tmp_path / "empty" / "empty.mcap", "rb") as f:
        s = make_reader(f).get_summary()
    assert s.statistics.message_count == 0 and not s.channels and not s.schemas


def test_repair_recovers_every_complete_chunk_of_a_bag_cut_anywhere(tmp_path, capsys):
    build_bag(tmp_path / "full")
    full = (tmp_path / "full" / "full.mcap").read_bytes()
    chunks = chunks_of(tmp_path / "full" / "full.mcap")
    assert len(chunks) > 30
    _, offsets = summary_groups(tmp_path / "full" / "full.mcap")
    summary_start = min(s for _, s, _ in offsets)
    rng = random.Random(15)
    cuts = sorted(rng.randrange(chunks[0][1], len(full)) for _ in range(8))
    cuts += [chunks[5][1], chunks[5][1] + 5, chunks[9][0] + 30, summary_start + 11, len(full) - 3]
    for k, cut in enumerate(cuts):
        d = tmp_path / f"cut{k}" / "bag"
        d.mkdir(parents=True)
        (d / "bag.mcap").write_bytes(full[:cut])
        capsys.readouterr()
        assert main(["repair", str(d.parent)]) == 0, (cut, capsys.readouterr())
        out = capsys.readouterr().out
        expected = [r for _, end, msgs in chunks if end <= cut for r in msgs]
        assert f"recovered {len(expected)} messages" in out, (cut, out)
        inside = [c for c in chunks if c[0] < cut < c[1]]
        if inside:                                     # the cut chunk is reported, with what it held
            start = inside[0][0]
            assert (f"the chunk at byte {start}, cut after {cut - start - 9} of its" if cut - start >= 9 else
                    f"the chunk at byte {start}, cut inside its record length") in out, out
        assert (d / "bag.mcap.truncated").read_bytes() == full[:cut]      # the original, kept as it was
        assert not (d / "bag.mcap.repairing").exists()
        check_complete_bag(d, expected)
        assert main(["repair", str(d / "bag.mcap")]) == 0
        assert "already complete" in capsys.readouterr().out
    # a damaged chunk in the middle: one byte of its compressed data flipped such that zstd still decodes
    # it (into other bytes): only its CRC tells; it is reported, and the chunks after it are recovered
    start, end, _ = chunks[12]
    bad = bytearray(full[:chunks[-3][1] + 100])
    data_at = start + 9 + 8 + 8 + 8 + 4 + 8 + 8                        # chunk record: times, size, crc, "zstd", length

    def decoded(record):                               # the chunk's messages, its CRC not checked
        try:
            recs = breakup_chunk(Chunk.read(ReadDataStream(BytesIO(bytes(record[9:])))), validate_crc=False)
        except Exception:                              # noqa: BLE001 - zstd or the records noticed
            return None
        return [m.data for m in recs if hasattr(m, "log_time")]

    good = decoded(bad[start:end])
    for at in range(data_at, end):
        bad[at] ^= 0x01
        got = decoded(bad[start:end])
        if got is not None and len(got) == len(good) and got != good:
            break
        bad[at] ^= 0x01
    else:
        pytest.fail("no byte of the chunk can be flipped without zstd or the record framing noticing")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "bad.mcap").write_bytes(bad)
    assert main(["repair", str(tmp_path / "bad")]) == 0
    out = capsys.readouterr().out
    assert f"the chunk at byte {start} ({end - start - 9} bytes, messages logged t = " in out, out
    check_complete_bag(tmp_path / "bad", [r for k, (_, e, msgs) in enumerate(chunks)
                                          if e <= len(bad) and k != 12 for r in msgs])


def test_repair_of_a_bag_whose_writer_was_killed(tmp_path, capsys):
    """The file a killed recorder leaves: the writer's bytes so far (its chunk in progress never reached
    the file). Its complete chunks are all recovered; the lost tail is what the writer still held."""
    bag = build_bag(tmp_path / "run" / "bag", close=False)
    bag._f.flush()
    killed = bag.file.read_bytes()
    bag.close()                                        # the same writer, finished: the reference
    chunks = chunks_of(bag.file)
    expected = [r for _, end, msgs in chunks if end <= len(killed) for r in msgs]
    assert 0 < len(expected) < bag.message_count
    (tmp_path / "run" / "bag" / "bag.mcap").write_bytes(killed)
    (tmp_path / "run" / "bag" / "metadata.yaml").unlink()
    assert main(["repair", "--dry-run", str(tmp_path / "run")]) == 0
    assert sorted(p.name for p in (tmp_path / "run" / "bag").iterdir()) == ["bag.mcap"]
    assert main(["repair", str(tmp_path / "run")]) == 0
    out = capsys.readouterr().out
    last = max(r[1] for r in expected) * 1e-9
    assert f"recovered {len(expected)} messages of 3 topics" in out and f"up to log time t = {last:.3f} s" in out
    for topic, n in Counter(r[0] for r in expected).items():
        assert f"  {topic} " in out and f" {n}  up to t = " in out
    check_complete_bag(tmp_path / "run" / "bag", expected)


def test_bad_input_is_refused_in_one_line(tmp_path, capsys, monkeypatch):
    def refused(*argv, code=2):
        capsys.readouterr()
        assert main(["repair", *map(str, argv)]) == code
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("bag: ") and "Traceback" not in err, err
        return err

    assert "nothing_here: no such file or directory" in refused(tmp_path / "nothing_here")
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file at all")
    assert "junk.mcap: not a readable MCAP file" in refused(tmp_path / "junk.mcap")
    (tmp_path / "magic.mcap").write_bytes(MAGIC + b" but not really")
    assert "magic.mcap: not a readable MCAP file" in refused(tmp_path / "magic.mcap")
    (tmp_path / "zero.mcap").write_bytes(b"")
    assert "zero.mcap: empty (0 bytes)" in refused(tmp_path / "zero.mcap")
    (tmp_path / "notes.txt").write_text("hello")
    assert "not an .mcap file" in refused(tmp_path / "notes.txt")
    (tmp_path / "two").mkdir()
    (tmp_path / "two" / "a.mcap").write_bytes(b"")
    (tmp_path / "two" / "b.mcap").write_bytes(b"")
    assert "2 .mcap file(s)" in refused(tmp_path / "two")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["junk.mcap", "magic.mcap", "notes.txt", "two", "zero.mcap"]
    # cut inside the first chunk: nothing to recover; the file is left as it is
    build_bag(tmp_path / "b")
    data = (tmp_path / "b" / "b.mcap").read_bytes()
    first = chunks_of(tmp_path / "b" / "b.mcap")[0]
    (tmp_path / "early" / "bag").mkdir(parents=True)
    (tmp_path / "early" / "bag" / "bag.mcap").write_bytes(data[:first[1] - 1])
    assert "nothing to recover" in refused(tmp_path / "early")
    assert sorted(p.name for p in (tmp_path / "early" / "bag").iterdir()) == ["bag.mcap"]
    # a name repair needs is taken: refused, nothing changed
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "taken.mcap").write_bytes(data[:len(data) // 2])
    (tmp_path / "taken" / "taken.mcap.truncated").write_bytes(b"keep me")
    assert "taken.mcap.truncated exists" in refused(tmp_path / "taken")
    assert (tmp_path / "taken" / "taken.mcap").read_bytes() == data[:len(data) // 2]
    assert (tmp_path / "taken" / "taken.mcap.truncated").read_bytes() == b"keep me"
    # writing fails at the last step (the rename): exit 1, the original untouched, nothing of the repair left
    import tiltrotor_ros.tools.bag_tool as bag_tool

    def refuse(*_):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(bag_tool.os, "replace", refuse)
    (tmp_path / "taken" / "taken.mcap.truncated").unlink()
    err = refused(tmp_path / "taken", code=1)
    assert "repair failed while writing ([Errno 28] No space left on device); the original bag is untouched" in err
    assert sorted(p.name for p in (tmp_path / "taken").iterdir()) == ["taken.mcap"]
    assert (tmp_path / "taken" / "taken.mcap").read_bytes() == data[:len(data) // 2]
    monkeypatch.undo()
    # a complete bag is left alone; one whose metadata.yaml is missing gets it back
    before = (tmp_path / "b" / "metadata.yaml").read_text()
    assert main(["repair", str(tmp_path / "b")]) == 0 and "already complete" in capsys.readouterr().out
    (tmp_path / "b" / "metadata.yaml").unlink()
    assert main(["repair", str(tmp_path / "b")]) == 0 and "metadata.yaml was missing" in capsys.readouterr().out
    assert (tmp_path / "b" / "metadata.yaml").read_text() == before
    assert (tmp_path / "b" / "b.mcap").read_bytes() == data


def test_bag_sh_repair(tmp_path):
    build_bag(tmp_path / "bag", close=False)._f.flush()
    r = subprocess.run([str(ROOT / "scripts" / "bag.sh"), "repair", str(tmp_path / "bag")], capture_output=True,
                       text=True, timeout=120)
    # (stderr may hold env.sh's note that this test's ROS domain is taken: by this test run)
    assert r.returncode == 0 and "recovered" in r.stdout and "bag:" not in r.stderr, (r.stdout, r.stderr)
    assert "Traceback" not in r.stderr
    assert (tmp_path / "bag" / "metadata.yaml").is_file() and (tmp_path / "bag" / "bag.mcap.truncated").is_file()
    r = subprocess.run([str(ROOT / "scripts" / "bag.sh"), "repair", str(tmp_path / "none")], capture_output=True,
                       text=True, timeout=120)
    # (beside env.sh's note, setup.sh says a step it ran for long: the kernels' check on a loaded machine)
    err = [line for line in r.stderr.splitlines() if not line.startswith(("env.sh: warning", "setup.sh: "))]
    assert r.returncode == 2 and len(err) == 1 and "none: no such file" in err[0], r.stderr
