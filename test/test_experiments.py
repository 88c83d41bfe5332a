"""The experiments report's criteria (tools/experiments.py) on synthetic runs whose answer is known:
sequential and simultaneous unwinding, a flip with the unwinding task on or off, LQRI vs PID verdicts."""

import json
import math

import numpy as np
import pytest

from tiltrotor_ros.tools.experiments import flip, lqri_vs_pid, unwinding


def ramp(t, t0, t1, a0, a1):
    return np.interp(t, [t0, t1], [a0, a1])


def wound_run(spans):
    """Tilts of a run where arms 1, 3, 4, 6 unwind from 2 pi to 0 over the given (t0, t1) per pair."""
    t = np.arange(0, 30, 0.01)
    tilt = np.zeros((len(t), 6))
    (a0, a1), (b0, b1) = spans
    for i, (s0, s1) in ((0, (a0, a1)), (3, (a0, a1)), (2, (b0, b1)), (5, (b0, b1))):
        tilt[:, i] = ramp(t, s0, s1, 2 * math.pi, 0.0) + 0.3 * np.sin(t)      # + tracking motion
    tilt[-50:, [0, 2, 3, 5]] = 0.0
    return {"t_cmd": t, "tilt": tilt}


def test_unwinding_criterion_tells_sequential_from_simultaneous():
    seq = unwinding({}, {"a_pid_wound_unwind": wound_run([(2, 8), (15, 22)])})
    assert seq["sequential_pairs"] and seq["all_unwound_at_end"]
    assert 2 < seq["pair_turn_spans_s"][0][0] < seq["pair_turn_spans_s"][0][1] < 8
    both = unwinding({}, {"a_pid_wound_unwind": wound_run([(2, 12), (5, 14)])})
    assert not both["sequential_pairs"]


def flip_run(active_from):
    t = np.arange(0, 16, 0.01)
    omega = np.where((t > 5) & (t < 10), 1.5, 0.0)
    tilt = np.zeros((len(t), 6))
    tilt[:, 0] = ramp(t, 5, 10, 0, 2 * math.pi) - ramp(t, 11, 15, 0, 2 * math.pi)
    return {"t_cmd": t, "tilt": tilt, "t_ref": t, "ref_omega": omega, "t_alloc": t,
            "unwinding_active": t >= active_from}


def test_flip_criterion_reads_the_unwinding_task_and_the_full_turns():
    after = flip({"f": flip_run(10.5)}, "f")
    assert after["unwinding_active_in_flip_fraction"] == 0.0 and after["unwinding_active_after_flip"]
    assert after["full_turn_arms"] == ["arm1"] and after["flip_window_s"][0] > 4.9
    during = flip({"f": flip_run(7.0)}, "f")
    assert during["unwinding_active_in_flip_fraction"] > 0.4


def test_lqri_vs_pid_verdicts_and_lost_runs():
    def s(p, a, mx):
        return {"completed": True, "position_rmse_m": dict(x=p, y=p, z=p), "attitude_rmse_rad": dict(x=a, y=a, z=a),
                "position_max_error_m": mx}
    rows = lqri_vs_pid({"a_lqri": s(0.006, 0.007, 0.02), "a_pid": s(0.004, 0.01, 0.02),
                        "c_lqri": s(0.9, 0.1, 2.7), "c_pid": s(3.0, 1.0, 12.0)})
    a, c = rows
    assert a["pid_better"] == {"position": True, "attitude": False} and not any(a["lost"].values())
    assert c["lost"] == {"lqri": True, "pid": True}


def test_a_sweep_refuses_the_runs_it_cannot_keep_before_anything_flies(tmp_path, capsys):
    """An interrupted run of an earlier sweep is not reused; an existing run is not overwritten without --reuse."""
    from tiltrotor_ros.tools import experiments as ex

    out = tmp_path / "sweep"
    (out / "runs" / "a_lqri").mkdir(parents=True)
    (out / "runs" / "a_lqri" / "summary.json").write_text(json.dumps(
        {"completed": False, "stopped": {"kind": "interrupted", "reason": "interrupted by SIGINT"}}))
    assert ex.main(["--out", str(out), "--only", "a_lqri,a_pid", "--reuse"]) == 2
    assert "holds a run that was interrupted" in capsys.readouterr().err
    assert ex.main(["--out", str(out), "--only", "a_lqri"]) == 2
    assert "exists; pass --reuse" in capsys.readouterr().err
    assert sorted(p.name for p in (out / "runs").iterdir()) == ["a_lqri"]


class _Hop:
    """A sweep's run (graph/sweep.py): the test hop with a parameter file of its own."""

    id, what = "hop_soft", "the hop with a softer LQRI position weight"

    def __init__(self, waypoints):
        self.waypoints = waypoints

    def describe(self):
        return self.what

    def mission(self, out):
        f = out / "soft.yaml"
        f.write_text("/**:\n  ros__parameters:\n    lqri:\n      k_p: [20.0, 20.0, 20.0]\n")
        return {"trajectory": str(self.waypoints), "controller": "lqri", "unwinding": False, "params_files": [f]}


@pytest.mark.serial("ray")
def test_a_sweep_flies_on_the_engine_and_resumes_with_reuse(tmp_path, hop_file):
    from tiltrotor_ros.graph.sweep import fly_runs

    out = tmp_path / "sweep"
    run = _Hop(hop_file)
    s = fly_runs(out, [run])["hop_soft"]
    assert s["completed"] and s["unwinding"] is False and s["sim_time_s"] == 3.0, s
    args = " ".join(json.loads((out / "runs" / "hop_soft" / "run.json").read_text())["node_args"])
    assert str(out / "soft.yaml") in args, args
    rec = out / "runs" / "hop_soft" / "mission.json"
    assert json.loads(rec.read_text())["status"] == "completed"
    before = rec.stat().st_mtime_ns
    assert fly_runs(out, [run], reuse=True)["hop_soft"] == s and rec.stat().st_mtime_ns == before
    with pytest.raises(FileExistsError, match="pass --reuse"):
        fly_runs(out, [run])


def test_fault_rows_check_the_targets_and_the_excluded_actuator(tmp_path):
    """studies/faults.py on synthetic summaries: a rotor failure is met only when not lost, below 10 cm and
    back within 2 cm in under 3 s with the failed rotor excluded; the wind target is the RMSE; the report
    and its figures are written for whatever ran."""
    from tiltrotor_ros.studies import faults

    def run(peak, rec, verdict="degraded", rmse=0.004, completed=True):
        return {"completed": completed, "verdict": verdict, "position_rmse_m": dict(x=rmse, y=0.0, z=0.0),
                "scenario_events": [{"onset_s": 3.0, "verdict": verdict, "peak_position_error_m": peak,
                                     "peak_attitude_error_deg": 2.0, "recovery_time_s": rec}]}

    def series(rotors=(), tilts=()):
        t = np.arange(0.0, 10.0, 0.01)
        return {"t": t, "error_m": 0.01 * np.exp(-(t - 4.0) ** 2), "rotors_excluded": list(rotors),
                "rotors_excluded_since_s": [3.03] * len(rotors), "tilts_excluded": list(tilts),
                "tilts_excluded_since_s": [3.05] * len(tilts), "tilt_at_end_rad": [0.0, 0.3, 0, 0, 0, 0]}

    summaries = {"hover_rotor01_lqri": run(0.02, 0.5), "hover_rotor02_lqri": run(0.12, 0.5),
                 "hover_rotor03_lqri": run(0.02, 3.5), "hover_rotor04_lqri": run(0.02, None),
                 "hover_rotor05_lqri": run(0.6, 1.0, verdict="lost"),
                 "a_wind_moderate_lqri": run(0.03, 0.0, rmse=0.06), "a_wind_moderate_pid": run(0.03, 0.0, rmse=0.01),
                 "a_servo_stuck_pid": run(0.01, 0.0)}
    ser = {k: series(rotors=[int(k[11:13])]) for k in summaries if k.startswith("hover")}
    ser["hover_rotor03_lqri"] = series(rotors=[4])                     # the wrong rotor
    ser["a_servo_stuck_pid"] = series(tilts=[2])
    table = {r["run"]: r for r in faults.rows(summaries, ser)}
    assert [k for k, r in table.items() if r.get("target_met")] == ["hover_rotor01_lqri", "a_wind_moderate_pid"]
    assert table["hover_rotor03_lqri"]["right_actuator_excluded"] is False
    assert table["hover_rotor01_lqri"]["detected_after_s"] == pytest.approx(0.03)
    assert table["a_servo_stuck_pid"]["right_actuator_excluded"] is True
    tg = faults.targets(list(table.values()))
    assert tg["rotor_failures_flown"] == 5 and tg["rotor_failures_met"] == 1 and tg["worst_recovery_s"] == math.inf
    assert tg["wind_met"] == {"lqri": False, "pid": True}
    from tiltrotor_ros.studies.morphology.model import directions

    found = faults.report(tmp_path, summaries, ser, dirs=directions(1.0), plane_points=13)   # coarse: quick
    assert found["envelopes"]["servo2_pid"]["angle_rad"] == 0.3
    text = (tmp_path / "report.md").read_text()
    assert "1 of 5 runs met every target" in text and "hover_rotor05_lqri" in text
    assert all((tmp_path / f).is_file() for f in found["figures"].values() if f)
