"""A sweep of missions into one directory (scripts/experiments.sh and its --faults set), flown by the campaign
engine (graph/engine.py: each run one Ray task, the main job unchanged, on a local Ray or a cluster): each run into
out/runs/<id>/, resumable with ``reuse``, stopped as a whole by Ctrl-C.

A run is any object with ``id`` (str), ``describe()`` (one line) and ``mission(out)``: the main job's options as
graph/mission.py MissionSpec.build's arguments (trajectory, controller; singularity, unwinding, params_files,
scenario), with seed 0; ``mission`` may write the files it needs (parameter or scenario files) under ``out``.
"""

from __future__ import annotations

import json
from pathlib import Path

from tiltrotor_ros.graph.campaign import Mission

__all__ = ["SweepInterrupted", "fly_runs", "read_summaries", "as_mission"]


class SweepInterrupted(Exception):
    """The sweep was interrupted (SIGINT / SIGTERM): it stops there."""

    def __init__(self, message, code):
        super().__init__(message)
        self.code = code


def as_mission(run, out: Path) -> Mission:
    """The engine's mission for a sweep's run (no visualisation: the sweeps read the flight topics only)."""
    kw = run.mission(out)
    return Mission(id=run.id, trajectory=str(kw["trajectory"]), controller=kw["controller"], seed=0,
                   scenario=str(kw["scenario"]) if kw.get("scenario") else None, override="none",
                   options={"viz": False, "singularity": kw.get("singularity", True),
                            "unwinding": kw.get("unwinding", True), "nuc_process": "one"},
                   files=[str(Path(f).resolve()) for f in kw.get("params_files", ())])


def _adopt(out: Path, runs, reuse: bool) -> None:
    """Runs of ``out`` that the engine did not fly (a summary.json, no mission.json): kept with ``reuse`` unless they
    were interrupted; without it, refused like any existing run (FileExistsError: nothing is overwritten)."""
    for r in runs:
        d = out / "runs" / r.id
        if (d / "mission.json").is_file() or not d.exists():
            if (d / "mission.json").is_file() and not reuse:
                raise FileExistsError(f"{d} exists; pass --reuse to keep it or choose another --out")
            continue
        summary = d / "summary.json"
        if not reuse or not summary.is_file():
            raise FileExistsError(f"{d} exists; pass --reuse to keep it (it needs its summary.json) or choose "
                                  "another --out")
        s = json.loads(summary.read_text())
        if (s.get("stopped") or {}).get("kind") == "interrupted":
            raise FileExistsError(f"{d} holds a run that was interrupted; delete that directory to fly it again "
                                  "(--reuse keeps only runs that ended by themselves)")
        record = {"id": r.id, "spec": as_mission(r, out).as_dict(), "adopted": True,
                  "status": "completed" if s.get("completed") else "failed",
                  "reason": "" if s.get("completed") else (s.get("stopped") or {}).get("reason", "")}
        (d / "mission.json").write_text(json.dumps(record, indent=2))


def fly_runs(out: Path, runs, reuse=False, *, address=None, cpus_per_mission=2.0) -> dict:
    """Fly ``runs`` into out/runs/<id>/ on the engine; their summaries (failed runs say why)."""
    from tiltrotor_ros.graph import engine

    out.mkdir(parents=True, exist_ok=True)
    _adopt(out, runs, reuse)
    missions = [as_mission(r, out) for r in runs]
    result = engine.run(missions, out, address=address, cpus_per_mission=cpus_per_mission)
    if result["interrupted"]:
        import signal

        raise SweepInterrupted(f"{signal.Signals(result['interrupted']).name}: the sweep stops here. The runs so "
                               f"far are in {out / 'runs'}; rerun with --reuse to go on (interrupted runs are "
                               "flown again)", 128 + result["interrupted"])
    found = read_summaries(out, runs)
    for r in runs:
        rec = result["records"].get(r.id) or {}
        if r.id not in found or rec.get("status") == "failed" and not found[r.id].get("completed"):
            found[r.id] = dict(found.get(r.id) or {}, completed=False,
                               error=rec.get("reason") or "no summary", trajectory=r.mission(out)["trajectory"],
                               controller=r.mission(out)["controller"])
    return found


def read_summaries(out: Path, runs) -> dict:
    """The summaries of those of ``runs`` that exist in out/runs/ (also ones flown by an earlier --only)."""
    found = {}
    for r in runs:
        f = out / "runs" / r.id / "summary.json"
        if f.is_file():
            found[r.id] = json.loads(f.read_text())
    return found
