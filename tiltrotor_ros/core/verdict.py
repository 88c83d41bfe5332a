"""The verdict of a flight: tracked, degraded or lost, with the reasons (pure Python; params/verdict.yaml).

- lost: the largest position error above verdict.lost_position_error, or (if enabled) the vehicle left the
  flight volume (core/trajectory.flight_volume: sim.geofence_min/max), or a failsafe episode, or the plant diverged;
- degraded: not lost, but a per-axis position RMSE, the largest position error or the attitude RMSE beyond
  the verdict.degraded_* bounds;
- tracked: otherwise.

Each event of a scenario gets a verdict of its own (:func:`judge_event`) from its window's peak error and
how soon the vehicle came back within verdict.event_recovery_band.

A run that did not reach its end (``completed`` false) is judged on what was flown, and says so in its
reasons; ``completed`` keeps its own meaning.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Criteria", "judge", "judge_event", "outside_volume", "failsafe_episodes", "TRACKED", "DEGRADED", "LOST"]

TRACKED, DEGRADED, LOST = "tracked", "degraded", "lost"


@dataclass(frozen=True)
class Criteria:
    """The bounds of the verdict (section ``verdict``, params/verdict.yaml): position errors and RMSE in m, attitude
    RMSE in deg, a scenario event's recovery band (m) and time (s), and whether leaving the flight volume or a
    failsafe episode makes a run lost."""

    lost_position_error: float = 0.5
    lost_outside_flight_volume: bool = True
    lost_on_failsafe: bool = True
    degraded_position_rmse: float = 0.02
    degraded_position_max_error: float = 0.10
    degraded_attitude_rmse_deg: float = 2.0
    event_recovery_band: float = 0.02
    event_recovery_time: float = 3.0

    @classmethod
    def from_params(cls, params) -> "Criteria":
        """The Criteria of a validated Params' ``verdict`` section."""
        return cls(**params.section("verdict"))

    def bounds(self) -> dict:
        """The tracking bounds (a run beyond them is degraded): per-axis position RMSE (m), largest position
        error (m), attitude RMSE (deg); as the fidelity check and the experiments report them."""
        return {"axis_rmse_m": self.degraded_position_rmse, "max_m": self.degraded_position_max_error,
                "attitude_rmse_deg": self.degraded_attitude_rmse_deg}


def judge_event(c: Criteria, figures: dict, failsafe_in_window: bool) -> tuple[str, list[str]]:
    """(verdict, reasons) of one scenario event from its figures (sim/metrics.py event_figures): lost on a
    peak position error above lost_position_error or a failsafe in its window; degraded on a peak above
    degraded_position_max_error, or not back within event_recovery_band within event_recovery_time."""
    lost, degraded = [], []
    peak, rec = figures["peak_position_error_m"], figures["recovery_time_s"]
    if peak is None:
        return TRACKED, ["no tick was flown after the event"]
    if peak > c.lost_position_error:
        lost.append(f"peak position error {peak:.3f} m > {c.lost_position_error:g} m")
    if failsafe_in_window:
        lost.append("a failsafe episode began after it")
    if c.degraded_position_max_error < peak <= c.lost_position_error:
        degraded.append(f"peak position error {peak * 1e3:.0f} mm > {c.degraded_position_max_error * 1e3:g} mm")
    band = f"{c.event_recovery_band * 1e3:g} mm"
    if rec is None:
        degraded.append(f"not back within {band} before the next event or the end")
    elif rec > c.event_recovery_time:
        degraded.append(f"back within {band} after {rec:.2f} s > {c.event_recovery_time:g} s")
    if lost:
        return LOST, lost + degraded
    return (DEGRADED, degraded) if degraded else (TRACKED, [])


def outside_volume(t, positions, volume):
    """(time, position) where the positions (N, 3) first leave the box volume = (lo, hi), or None."""
    lo, hi = (np.asarray(v, float) for v in volume)
    p = np.asarray(positions, float)
    if p.size == 0:
        return None
    out = np.flatnonzero(np.any((p < lo) | (p > hi), axis=1))
    if not out.size:
        return None
    k = int(out[0])
    return float(t[k]), [float(x) for x in p[k]]


def failsafe_episodes(events) -> list[dict]:
    """The failsafe episodes of a run from the plant's failsafe changes, in order: (time s, state,
    cause) triples, or objects with ``t``, ``state``, ``cause`` (sim/plant.py FailsafeEvent, or the
    /sim/failsafe messages turned into triples). An episode starts with "descend" and is latched:
    ``end_s`` is None (it lasts to the end of the run); ``landed_s`` is when it touched the floor."""
    episodes = []
    for e in events:
        t, state, cause = (e if isinstance(e, tuple) else (e.t, e.state, e.cause))
        if state == "descend":
            episodes.append({"start_s": float(t), "end_s": None, "cause": cause, "landed_s": None})
        elif state == "landed" and episodes:
            episodes[-1]["landed_s"] = float(t)
    return episodes


def judge(c: Criteria, *, position_rmse_axis, position_max_error, attitude_rmse_deg, left_volume=None,
          failsafe_episodes=(), diverged=False, completed=True) -> tuple[str, list[str]]:
    """(verdict, reasons); a reason is one short sentence with the figure and its bound."""
    lost, degraded = [], []
    if diverged:
        lost.append("the plant diverged")
    if position_max_error > c.lost_position_error:
        lost.append(f"position error {position_max_error:.3f} m > {c.lost_position_error:g} m")
    if left_volume is not None and c.lost_outside_flight_volume:
        t, p = left_volume
        lost.append(f"left the flight volume at t = {t:.2f} s (position {np.round(p, 2).tolist()} m)")
    if failsafe_episodes and c.lost_on_failsafe:
        first = failsafe_episodes[0]
        lost.append(f"{len(failsafe_episodes)} failsafe episode(s), the first from t = {first['start_s']:.2f} s "
                    f"({first['cause']})")
    axis = np.asarray(position_rmse_axis, float)
    if np.any(axis > c.degraded_position_rmse):
        i = int(np.argmax(axis))
        degraded.append(f"position RMSE {'xyz'[i]} {axis[i] * 1e3:.1f} mm > {c.degraded_position_rmse * 1e3:g} mm")
    if position_max_error > c.degraded_position_max_error and position_max_error <= c.lost_position_error:
        degraded.append(f"position error {position_max_error * 1e3:.0f} mm > "
                        f"{c.degraded_position_max_error * 1e3:g} mm")
    if attitude_rmse_deg > c.degraded_attitude_rmse_deg:
        degraded.append(f"attitude RMSE {attitude_rmse_deg:.2f} deg > {c.degraded_attitude_rmse_deg:g} deg")
    tail = [] if completed else ["the run did not reach its end (judged on what was flown)"]
    if lost:
        return LOST, lost + degraded + tail
    if degraded:
        return DEGRADED, degraded + tail
    return TRACKED, tail
