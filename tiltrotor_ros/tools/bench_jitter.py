"""How late this machine wakes a sleeping process (scripts/bench.sh jitter): the floor under every real-time run.

    python -m tiltrotor_ros.tools.bench_jitter [--seconds 30] [--period-ms 1] [--out FILE.json]

One process sleeps ``--period-ms`` again and again, as the plant waits for a tick's slot, and notes how late
each wake-up came. Nothing of the project runs: a wake-up that comes milliseconds late here is the machine's
own (another process, or on a virtual machine the host not running this one), and a real-time flight
meets it too. A command the plant waits for is missing once a stall of the plant or of the NUC process and
the tick's own work exceed the 10 ms tick, so stalls over 5 ms in this figure mean missing commands in a
long real-time flight, whatever the graph does. Prints the lateness percentiles and counts; writes JSON.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from tiltrotor_ros.runtime.output import write_json

THRESHOLDS_MS = (1.0, 2.0, 5.0)


def measure(seconds: float, period: float) -> dict:
    """Lateness of every wake-up of a ``period``-second sleep over ``seconds`` s."""
    late = []
    end = time.perf_counter() + seconds
    now = time.perf_counter()
    while now < end:
        due = now + period
        time.sleep(period)
        now = time.perf_counter()
        late.append(now - due)
    ms = np.asarray(late) * 1e3
    p50, p99, p999 = np.percentile(ms, [50, 99, 99.9])
    return {"seconds": seconds, "period_ms": period * 1e3, "wakeups": int(ms.size),
            "late_ms": {"p50": float(p50), "p99": float(p99), "p99_9": float(p999), "max": float(ms.max())},
            "late_over_ms": {f"{t:g}": int((ms > t).sum()) for t in THRESHOLDS_MS},
            "per_minute_over_5_ms": float((ms > 5.0).sum() * 60.0 / seconds)}


def main(argv=None) -> int:
    """The ``bench_jitter`` measurement (usage: module docstring); 0, or 2 for bad arguments or an unwritable --out."""
    ap = argparse.ArgumentParser(prog="bench_jitter", description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=30.0, help="how long to measure (default 30)")
    ap.add_argument("--period-ms", type=float, default=1.0, help="the sleep between wake-ups (default 1)")
    ap.add_argument("--out", help="JSON file to write")
    args = ap.parse_args(argv)
    if not args.seconds > 0 or not 0 < args.period_ms <= 1000:
        print("bench_jitter: --seconds must be > 0 and --period-ms in (0, 1000]", file=sys.stderr)
        return 2
    if args.out:
        parent = Path(args.out).resolve().parent
        while not parent.exists():
            parent = parent.parent
        if not os.access(parent, os.W_OK) or Path(args.out).is_dir():
            print(f"bench_jitter: --out {args.out}: cannot be written; choose a writable file", file=sys.stderr)
            return 2
    print(f"sleeping {args.period_ms:g} ms at a time for {args.seconds:g} s ...", flush=True)
    r = {"cores": os.cpu_count(), **measure(args.seconds, args.period_ms * 1e-3)}
    lm, over = r["late_ms"], r["late_over_ms"]
    print(f"{r['wakeups']} wake-ups, late by p50 {lm['p50']:.3f} ms, p99 {lm['p99']:.3f} ms, "
          f"p99.9 {lm['p99_9']:.3f} ms, max {lm['max']:.2f} ms")
    print("late by more than " + ", ".join(f"{t} ms: {n}" for t, n in over.items())
          + f" ({r['per_minute_over_5_ms']:.1f} a minute over 5 ms)")
    if args.out:
        try:
            write_json(args.out, r)
        except OSError as exc:
            print(f"bench_jitter: --out {args.out}: {exc.strerror}; choose a writable file", file=sys.stderr)
            return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
