"""Replay a recorded run (scripts/replay.sh).

    scripts/replay.sh BAG [--rate 1.0] [--topics T,T]          every topic on its own timeline, /clock included
    scripts/replay.sh BAG --nuc [--nodes estimator,controller,allocator] [--out DIR] [--check]
    scripts/replay.sh BAG --video [--out FILE.mp4] [--fps 30] [--size 640x480]

BAG is a run directory of scripts/run.sh, a bag directory or its .mcap file.

Play (default): every recorded topic is published as recorded (the serialized bytes, never decoded) at
its log time (the run's sim time), paced by the wall clock at --rate times real time (0: as fast as
possible). It starts after --wait seconds of discovery, once its publishers have matched every
subscription the graph lists, and after the nodes named in --await-ready announced themselves on
/graph/ready (so they are discovered, and matched before the first message).

NUC (--nuc): only the Pixhawk/Vicon side (/clock, /sim/lockstep, /vicon/omav/pose, /pixhawk/imu,
/pixhawk/actuator_state; and /nuc/reference when the controller is live, standing in for the trajectory
publisher) is replayed,
tick by tick in lockstep, into live NUC nodes started as processes (--nodes, default all three) with the
run's own arguments (run.json beside the bag; --params-file adds files, e.g. other gains). Each tick
waits for the answer of the last live node of the chain before the next. The live outputs are compared
with the recorded ones stamp by stamp: identical messages (every field equal; byte-identical ones are
counted too: CDR alignment padding is not initialised, so equal messages can differ there) and the
largest difference of each numeric field; DIR (default <run>/replay_<date-time>/) gets compare.json,
replay.png and bag/ (the live outputs and the replayed inputs). With --check the exit code is 1 unless
every output is identical.

Video (--video): no ROS graph; the run is rendered from the bag to an MP4 (default <run>/video.mp4, or
beside a bare .mcap): the chase and the fixed camera side by side, each --size pixels (tiltrotor_ros/views/video.py,
docs/video.md). It needs an offscreen OpenGL context (MUJOCO_GL=egl by default; scripts/setup.sh --video).

A missing file, a file that is not MCAP or not a ROS 2 (cdr) bag, and a bag without the topics a mode
needs are refused with the reason (exit 2); a truncated bag (a killed recorder) replays what its
complete chunks hold (with --nuc: the ticks whose recorded answers it still holds), and says so. The live
nodes run in sessions of their own: Ctrl-C (SIGINT) or SIGTERM stops them, and the replayed part of the
bag is finished. Exit codes: 0 done, 1 not completed (or --check failed), 2 bad input, 130 / 143
interrupted by SIGINT / SIGTERM.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from tiltrotor_ros.graph.replay import CHAIN, play, replay_nuc
from tiltrotor_ros.bagio.recording import RecordingError, load


def main(argv=None) -> int:
    """The ``scripts/replay.sh`` command (usage and exit codes: module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bag", help="run directory, bag directory or .mcap file")
    ap.add_argument("--rate", type=float, default=1.0, help="play: times real time (0: as fast as possible)")
    ap.add_argument("--topics", help="play: comma-separated topics (default: every recorded topic)")
    ap.add_argument("--wait", type=float, default=1.0, help="play: seconds of discovery before the first message")
    ap.add_argument("--await-ready", default="", help="play: comma-separated nodes whose /graph/ready announcement "
                    "it waits for before the first message")
    ap.add_argument("--nuc", action="store_true", help="replay the Pixhawk/Vicon side into live NUC nodes")
    ap.add_argument("--nodes", help="--nuc: live nodes, a head of the run's chain (default all of it: "
                    f"{','.join(CHAIN)}; the FAST-Hex's estimator,regulator)")
    ap.add_argument("--out", type=Path, help="--nuc: output directory (default <run>/replay_<date-time>/); "
                    "--video: the MP4 file (default <run>/video.mp4)")
    ap.add_argument("--params-file", action="append", default=[], type=Path,
                    help="--nuc: a parameter file for the live nodes, over the run's (repeatable)")
    ap.add_argument("--check", action="store_true", help="--nuc: exit 1 unless every output is identical")
    ap.add_argument("--video", action="store_true", help="render the run to an MP4 (no ROS graph)")
    ap.add_argument("--fps", type=float, default=30.0, help="--video: frames per second")
    ap.add_argument("--size", default="640x480", help="--video: WIDTHxHEIGHT of each of the two views")
    args = ap.parse_args(argv)
    if args.rate < 0:
        ap.error("--rate must be >= 0")
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    if args.video:
        return _video(args)
    from tiltrotor_ros.runtime.errors import ParameterError
    from tiltrotor_ros.graph.processes import GraphStopped, exit_code

    try:
        rec = load(args.bag, warn_as="replay")
        if args.nuc:
            nodes = None if args.nodes is None else [n.strip() for n in args.nodes.split(",") if n.strip()]
            r = replay_nuc(rec, nodes, args.out, args.params_file)
        else:
            topics = [t.strip() for t in args.topics.split(",")] if args.topics else None
            r = play(rec, args.rate, topics, args.wait, [n.strip() for n in args.await_ready.split(",") if n.strip()])
    except (RecordingError, ParameterError) as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 2
    except GraphStopped as stop:
        print(f"replay: {stop}", file=sys.stderr)
        return exit_code(stop)
    except RuntimeError as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 1
    if args.nuc:
        for t, v in r["outputs"].items():
            print(f"  {t}: {v.get('identical', 0)}/{v.get('compared', 0)} identical"
                  + (f", largest differences {v['max_abs_difference']}" if v.get("max_abs_difference") else ""))
        print(f"done: {r['ticks']} ticks into {', '.join(r['nodes'])} in {r['wall_time_s']:.1f} s; "
              f"{'identical to the recording' if r['identical'] else 'NOT identical to the recording'}; "
              f"output in {r['out']}")
        return 1 if args.check and not r["identical"] else 0
    print(f"done: {r['messages']} messages on {len(r['topics'])} topics, {r['sim_span_s']:.2f} s of the run in "
          f"{r['wall_time_s']:.2f} s (rate {r['achieved_rate']:.2f})")
    return 0


def _video(args) -> int:
    from tiltrotor_ros.runtime.errors import ParameterError
    from tiltrotor_ros.views.video import VideoError, parse_size, render_video

    try:
        r = render_video(args.bag, args.out, args.fps, parse_size(args.size), warn_as="replay")
    except (RecordingError, VideoError, ParameterError) as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("replay: interrupted; no video was written", file=sys.stderr)
        return 130
    print(f"done: {r['frames']} frames ({r['duration_s']:.2f} s at {r['fps']:g} fps, {r['size'][0]}x{r['size'][1]}) "
          f"in {r['wall_s']:.1f} s ({r['frames_per_s']:.1f} frames/s); video in {r['out']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
