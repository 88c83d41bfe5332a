"""A sweep of missions flown one after the other into one directory (scripts/experiments.sh and its
--faults set): each run into out/runs/<id>/, resumable with ``reuse``, stopped as a whole by Ctrl-C.

A run is any object with ``id`` (str), ``describe()`` (one line for the progress) and ``mission(out)``:
the keyword arguments of graph/mission.py fly_mission (trajectory and controller included); ``mission``
may write the files it needs (parameter or scenario files) under ``out``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from tiltrotor_ros.output import write_json

__all__ = ["SweepInterrupted", "fly_runs", "read_summaries"]


class SweepInterrupted(Exception):
    """A run of the sweep was interrupted (SIGINT / SIGTERM): the sweep stops there."""

    def __init__(self, message, code):
        super().__init__(message)
        self.code = code


def fly_runs(out: Path, runs, reuse=False) -> dict:
    """Fly ``runs`` one after the other into out/runs/<id>/; their summaries (failed runs say why)."""
    from tiltrotor_ros.graph.mission import fly_mission

    results = {}
    t_start = time.monotonic()
    for i, r in enumerate(runs):
        d = out / "runs" / r.id
        head = f"[{i + 1}/{len(runs)}] {r.id}: {r.describe()}"
        if reuse and (d / "summary.json").is_file():
            results[r.id] = json.loads((d / "summary.json").read_text())
            if (results[r.id].get("stopped") or {}).get("kind") == "interrupted":
                raise FileExistsError(f"{d} holds a run that was interrupted; delete that directory to fly it again "
                                      "(--reuse keeps only runs that ended by themselves)")
            print(f"{head}: reused", flush=True)
            continue
        if (d / "bag").exists():
            raise FileExistsError(f"{d / 'bag'} exists; pass --reuse to keep it or choose another --out")
        print(f"{head} ({time.monotonic() - t_start:.0f} s into the sweep)", flush=True)
        kwargs = r.mission(out)
        try:
            s = fly_mission(seed=0, out=d, **kwargs)
        except RuntimeError as exc:                          # a node died or the graph stalled
            s = {"completed": False, "error": str(exc), "trajectory": kwargs["trajectory"],
                 "controller": kwargs["controller"]}
            d.mkdir(parents=True, exist_ok=True)
            write_json(d / "summary.json", s)
        results[r.id] = s
        stopped = s.get("stopped") or {}
        if stopped.get("kind") == "interrupted":           # the user stopped the sweep: not the next run
            raise SweepInterrupted(f"run {r.id} was {stopped['reason']}; the sweep stops here. The runs so far are "
                                   f"in {out / 'runs'}; rerun with --reuse after deleting {d}", s["exit_code"])
        state = "completed" if s.get("completed") else \
            f"NOT completed ({s.get('error') or stopped.get('reason') or 'see its summary.json'})"
        print(f"  -> {state}", flush=True)
    return results


def read_summaries(out: Path, runs) -> dict:
    """The summaries of those of ``runs`` that exist in out/runs/ (also ones flown by an earlier --only)."""
    found = {}
    for r in runs:
        f = out / "runs" / r.id / "summary.json"
        if f.is_file():
            found[r.id] = json.loads(f.read_text())
    return found
