"""Bag maintenance and pictures (scripts/bag.sh); docs/bags.md says what a bag holds.

    scripts/bag.sh repair BAG [--dry-run]
    scripts/bag.sh snapshot BAG [--t SECONDS] [--out PNG]
    scripts/bag.sh judge RUN [--no-plots]

judge: the run's summary.json (figures, verdict, scenario events) and its plots made anew from its bag
(graph/judge.py), as the main job makes them when a run ends; also for runs recorded by earlier versions (the
bag's own message definitions decode it). RUN is a run directory of scripts/run.sh (or its bag/ or .mcap);
what the bag does not hold (how the run was started, its wall time, how it stopped) is kept from its run.json
and the summary.json it replaces. A bag cut short is judged on its complete chunks, and the summary says so
("bag_read_complete": false, "judged_note"). Exit 0 judged, 2 bad input (not a run directory, not a bag, a
bag without ground truth, reference or plant status, a directory that cannot be written; nothing written).

snapshot: the vehicle at one instant drawn from the bag's /tf, /tf_static and markers (tiltrotor_ros/views/snapshot.py),
at the visualisation frame nearest --t (default: mid-run), into --out (default: snapshot_<t>.png in the run
directory, or beside the bag). Exit 0 drawn, 2 bad input (no such bag, no visualisation in it, --t outside it).

BAG is a run directory of scripts/run.sh, a bag directory or its .mcap file.

repair: a bag whose recorder was killed (SIGKILL, a crash, power lost) has no footer, no summary and no
metadata.yaml, and only a streaming reader can read it. repair reads it front to back and writes every
message of its complete chunks (bytes, log and publish times, sequence numbers, the channels' schemas
and QoS metadata as recorded) into a complete file: data, the ``rosbag2`` metadata record, a summary with
statistics, chunk and message indexes, a footer; then metadata.yaml beside it. The original is kept:

    <name>.mcap            the repaired file (written first as <name>.mcap.repairing, then renamed)
    <name>.mcap.truncated  the original, byte for byte
    metadata.yaml          new; one that was there is kept as metadata.yaml.truncated

It reports how many messages it recovered, up to which log time, per topic, and what is lost: a chunk cut
by the end of the file (its messages are compressed together: all of them), a chunk that fails its CRC;
what the recorder had not yet written (its chunk in progress, up to 256 KiB of messages) was never in the
file. --dry-run reports the same and writes nothing.

A finished file is left as it is ("already complete", exit 0); if its metadata.yaml is missing, repair
writes it from the file. Exit codes: 0 repaired or nothing to do, 1 writing failed (the original is left
untouched), 2 bad input (no such path, not an MCAP file, nothing to recover, a name repair needs taken).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from tiltrotor_ros.bagio import recording
from tiltrotor_ros.bagio.bag import ROSBAG2_METADATA, BagWriter, bag_info, has_footer, scan, write_metadata_yaml

KEPT = ".truncated"
PARTIAL = ".repairing"


class BagToolError(recording.RecordingError):
    """Bad input: the message names the thing and the fix (exit 2)."""


def locate(path) -> Path:
    """The .mcap file of a run directory, a bag directory or an .mcap file (recording.locate), or the
    reason a repair cannot start from it."""
    p = Path(path)
    d = p / "bag" if (p / "bag").is_dir() else p
    if p.is_dir() and not sorted(d.glob("*.mcap")) and sorted(d.glob(f"*.mcap{PARTIAL}")):
        raise BagToolError(f"{d}: no .mcap file but {sorted(d.glob(f'*.mcap{PARTIAL}'))[0].name}: a repair was "
                           f"interrupted; the original is the *.mcap{KEPT} file: rename it to *.mcap, delete the "
                           f"*{PARTIAL} file and repair again")
    if p.is_file() and p.suffix != ".mcap":
        raise BagToolError(f"{p}: not an .mcap file; give the bag's .mcap file (a kept original, *.mcap{KEPT}, is "
                           "repaired by copying it to a name ending in .mcap)")
    return recording.locate(p)[0]


def _topic(ch, schema) -> dict:
    return {"name": ch.topic, "type": schema.name if schema else "",
            "serialization_format": ch.message_encoding,
            "offered_qos_profiles": ch.metadata.get("offered_qos_profiles", "")}


def _info_of(s, file_name: str) -> dict:
    """The rosbag2 metadata of a scanned file (its topics in the order of their channels)."""
    ids = [cid for cid in s.channels if s.counts.get(cid)]
    t0 = min((m.log_time for m in s.messages), default=0)
    t1 = max((m.log_time for m in s.messages), default=0)
    return bag_info([_topic(s.channels[c], s.schemas.get(s.channels[c].schema_id)) for c in ids],
                    [s.counts[c] for c in ids], t0, t1, file_name)


def _lost_lines(s) -> list[str]:
    out = []
    for lost in s.lost:
        when = (f" logged t = {lost['start_ns'] * 1e-9:.3f} .. {lost['end_ns'] * 1e-9:.3f} s"
                if "start_ns" in lost else "")
        if lost["reason"] == "cut" and lost["length"] is None:
            out.append(f"the chunk at byte {lost['offset']}, cut inside its record length (all its messages)")
        elif lost["reason"] == "cut":
            out.append(f"the chunk at byte {lost['offset']}, cut after {lost['bytes_on_disk']} of its {lost['length']} "
                       f"bytes (all its messages{':' + when if when else ''})")
        else:
            out.append(f"the chunk at byte {lost['offset']} ({lost['length']} bytes, messages{when}): {lost['reason']}")
    if s.orphans:
        out.append(f"{s.orphans} message(s) of a channel the file does not define")
    return out


def repair(path, dry_run: bool = False, out=print) -> dict:
    """Repair a truncated bag (see the module's doc); the figures of what was recovered."""
    mcap = locate(path)
    name = mcap.name[:-len(".mcap")]
    kept, partial = mcap.with_name(mcap.name + KEPT), mcap.with_name(mcap.name + PARTIAL)
    meta = mcap.parent / "metadata.yaml"
    if mcap.stat().st_size == 0:
        raise BagToolError(f"{mcap}: empty (0 bytes): its recorder was killed before it wrote anything; there is "
                           "nothing to recover")
    if has_footer(mcap):
        if meta.exists():
            out(f"repair: {mcap} is already complete (footer and summary) and has its metadata.yaml; nothing to do")
            return {"mcap": str(mcap), "repaired": False, "complete": True}
        s = _scan(mcap)
        if not dry_run:
            write_metadata_yaml(mcap.parent, _info_of(s, mcap.name))
        out(f"repair: {mcap} is already complete (footer and summary); its metadata.yaml was missing: "
            + ("would write it" if dry_run else f"wrote {meta}") + f" ({s.message_count} messages)")
        return {"mcap": str(mcap), "repaired": False, "complete": True, "metadata_yaml_written": not dry_run}
    taken = [p for p in (kept, partial) + ((meta.with_name(meta.name + KEPT),) if meta.exists() else ()) if p.exists()]
    if taken:
        raise BagToolError(f"{taken[0]} exists (from an earlier repair?); repair keeps the original under that name "
                           "and never overwrites: move it away and repair again")

    bag = None
    types: dict[str, tuple] = {}

    def keep(m, ch, schema):
        kind = (schema.name, schema.encoding, schema.data) if schema else ("", "", b"")
        if types.setdefault(ch.topic, kind) != kind:
            raise BagToolError(f"{mcap}: two channels of topic {ch.topic} with different schemas; a rosbag2 bag has "
                               "one type per topic, and repair writes one channel per topic")
        if not bag.has_topic(ch.topic):
            bag.add_channel(ch.topic, *kind, ch.message_encoding, ch.metadata)
        bag.write(ch.topic, m.data, m.log_time, m.publish_time, m.sequence)

    try:
        if dry_run:
            s = _scan(mcap)
        else:
            try:
                bag = BagWriter(mcap.parent, name, suffix=PARTIAL, profile=_profile(mcap),
                                library="tiltrotor_ros bag repair")
            except OSError as exc:
                raise BagToolError(f"{mcap.parent}: cannot write the repaired file there ({exc}); repair a copy "
                                   "of the bag in a writable directory") from None
            s = _scan(mcap, keep)
            for a in s.attachments:
                bag.add_attachment(a)
            for md in s.metadata:
                if md.name != ROSBAG2_METADATA[0]:
                    bag.add_metadata(md.name, md.metadata)
        if s.message_count == 0:
            raise BagToolError(f"{mcap}: nothing to recover: no complete chunk holds a message ({s.stop}); the file "
                               "is left as it is")
        if not dry_run:
            bag.close(metadata_yaml=False)
            _fsync(partial)
            _keep_original(mcap, kept)
            os.replace(partial, mcap)        # atomic: <name>.mcap is the original or the repaired file, always
            _fsync(mcap.parent)
            if meta.exists():
                os.rename(meta, meta.with_name(meta.name + KEPT))
            bag.write_metadata_yaml()
    except BaseException:
        if bag is not None and partial.exists():       # not renamed yet: <name>.mcap is still the original
            bag.discard()                              # (only this repair's own output is removed)
            if kept.exists() and os.path.samefile(kept, mcap):
                kept.unlink()                          # the link this repair made to the original
        raise
    return _report(mcap, s, kept, dry_run, out)


def _profile(mcap: Path) -> str:
    """The MCAP profile in the file's Header (ros2 when it cannot be read: scan then says why)."""
    from mcap.stream_reader import StreamReader

    with open(mcap, "rb") as f:
        try:
            return next(iter(StreamReader(f).records)).profile
        except Exception:  # noqa: BLE001
            return "ros2"


def _keep_original(mcap: Path, kept: Path) -> None:
    """``kept`` becomes a name of the original file (a hard link; a copy where links are not supported),
    never overwriting anything."""
    try:
        os.link(mcap, kept)
    except FileExistsError:
        raise BagToolError(f"{kept} exists; move it away and repair again") from None
    except OSError:
        import shutil

        with open(mcap, "rb") as src, open(kept, "xb") as dst:
            shutil.copyfileobj(src, dst)


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _scan(mcap: Path, on_message=None):
    try:
        return scan(mcap, on_message)
    except ValueError as exc:
        raise BagToolError(f"{exc}; repair reads the MCAP bags scripts/run.sh writes") from None


def _report(mcap: Path, s, kept: Path, dry_run: bool, out) -> dict:
    topics = {}
    for cid, ch in s.channels.items():
        if s.counts.get(cid):
            t = topics.setdefault(ch.topic, {"messages": 0, "last_s": 0.0})
            t["messages"] += s.counts[cid]
            t["last_s"] = max(t["last_s"], s.last_time[cid] * 1e-9)
    last = max((t["last_s"] for t in topics.values()), default=0.0)
    lost = _lost_lines(s)
    out(f"repair: {mcap} is truncated ({s.size} bytes, no footer): {s.stop}")
    out(f"repair: recovered {s.message_count} messages of {len(topics)} topics from {s.chunks} complete chunks, "
        f"up to log time t = {last:.3f} s:")
    width = max((len(t) for t in topics), default=0)
    for t, v in topics.items():
        out(f"  {t:<{width}}  {v['messages']:>7}  up to t = {v['last_s']:.3f} s")
    out("repair: lost: " + ("; ".join(lost) if lost else "nothing that reached the file")
        + "; messages the recorder had not yet written (its chunk in progress) were never in the file")
    if dry_run:
        out("repair: --dry-run: nothing written")
    else:
        out(f"repair: wrote {mcap} (footer, summary with statistics and indexes, rosbag2 metadata record) and "
            f"{mcap.parent / 'metadata.yaml'}; the original is kept as {kept}")
    return {"mcap": str(mcap), "repaired": not dry_run, "complete": False, "kept": None if dry_run else str(kept),
            "messages": s.message_count, "chunks": s.chunks, "last_log_time_s": last, "topics": topics,
            "lost": s.lost, "stop": s.stop}


def snapshot(bag, t, out) -> int:
    """``snapshot``: draw the vehicle of ``bag`` at sim time ``t`` (s; None: mid-run) into the PNG ``out`` (None:
    snapshot_<t>.png in the run directory or beside the bag); 0. BagToolError for a bad --t."""
    from tiltrotor_ros.views.snapshot import draw

    rec = recording.load(bag, warn_as="bag")
    if t is not None and not (np.isfinite(t) and t >= 0):
        raise BagToolError(f"--t {t}: give a sim time in seconds, >= 0")
    if t is not None:
        end = max((lt for lt, tp, _ in rec.messages if tp == "/clock"), default=0) * 1e-9
        if t > end + 1e-9:
            raise BagToolError(f"--t {t:g}: the run ends at {end:.2f} s; give a time within it")
    if out is None:
        where = rec.run_dir if rec.run_dir is not None else rec.path.parent
        out = where / f"snapshot_{'mid' if t is None else f'{t:g}s'}.png"
    r = draw(rec, out, t)
    print(f"bag: drew t = {r['t_s']:.2f} s into {r['out']}")
    return 0


def judge(path, plots=True) -> int:
    """``judge``: rewrite the summary.json (and with ``plots`` the plots) of the run directory of ``path`` from its bag;
    0. BagToolError when it is not a writable run directory or cannot be judged."""
    from tiltrotor_ros.graph.judge import JudgeError, judge_run

    mcap, run_dir = recording.locate(path)
    if run_dir is None:
        raise BagToolError(f"{path}: not in a run directory of scripts/run.sh (no run.json beside its bag/); "
                           "judge gives a run directory, whose summary.json it rewrites")
    if not os.access(run_dir, os.W_OK):
        raise BagToolError(f"{run_dir}: not writable; judge a copy of the run directory (cp -r) in a writable place")
    try:
        s = judge_run(run_dir, bag=mcap, plots=plots)
    except JudgeError as exc:
        raise BagToolError(str(exc)) from None
    if s.get("judged_note"):
        print(f"bag: {s['judged_note']}", file=sys.stderr)
    rmse = s.get("position_rmse_m")
    print(f"bag: judged {run_dir}: {s['ticks_compared']} of {s['ticks_flown']} ticks compared"
          + (f", position RMSE {np.linalg.norm(list(rmse.values())) * 1e3:.1f} mm" if rmse else "")
          + f"; {(s['verdict'] or 'not judged').upper()}"
          + (f": {'; '.join(s['verdict_reasons'])}" if s["verdict_reasons"] else ""))
    return 0


def main(argv=None) -> int:
    """The ``scripts/bag.sh`` command (usage and exit codes: module docstring)."""
    ap = argparse.ArgumentParser(prog="scripts/bag.sh", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    rp = sub.add_parser("repair", help="rewrite a truncated bag into a complete one (the original is kept)")
    rp.add_argument("bag", help="run directory, bag directory or .mcap file")
    rp.add_argument("--dry-run", action="store_true", help="report what would be recovered; write nothing")
    sp = sub.add_parser("snapshot", help="draw the vehicle at one instant from the bag's /tf and markers (PNG)")
    sp.add_argument("bag", help="run directory, bag directory or .mcap file")
    sp.add_argument("--t", type=float, help="sim time, s (default: the middle of the run)")
    sp.add_argument("--out", type=Path, help="PNG file (default: snapshot_<t>.png in the run directory)")
    jp = sub.add_parser("judge", help="rewrite a run's summary.json and plots from its bag")
    jp.add_argument("bag", metavar="run", help="run directory (or its bag/ directory or .mcap file)")
    jp.add_argument("--no-plots", action="store_true", help="write summary.json only")
    args = ap.parse_args(argv)
    try:
        if args.command == "judge":
            return judge(args.bag, not args.no_plots)
        if args.command == "snapshot":
            return snapshot(args.bag, args.t, args.out)
        repair(args.bag, args.dry_run)
    except recording.RecordingError as exc:
        print(f"bag: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"bag: repair failed while writing ({exc}); the original bag is untouched", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("bag: interrupted; the original bag is untouched", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
