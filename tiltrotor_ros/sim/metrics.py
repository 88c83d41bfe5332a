"""Tracking and estimation figures of a flight: one definition for the loop without ROS (sim/loop.py), the
main job's summary (graph/mission.py) and the hover check (tools/hover.py).

Position errors are world-frame metres (flown minus reference). Attitude errors are rotation vectors in
rad of R_ref^-1 R, the rotation from the reference attitude to the flown one, in the reference's frame.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def attitude_errors(R_ref, R) -> np.ndarray:
    """(N, 3) rotation vectors, rad, of R_ref^-1 R; each argument a scipy Rotation (N of them) or an
    (N, 3, 3) array of rotation matrices."""
    as_rot = lambda x: x if isinstance(x, Rotation) else Rotation.from_matrix(np.asarray(x))  # noqa: E731
    return (as_rot(R_ref).inv() * as_rot(R)).as_rotvec().reshape(-1, 3)


def rmse(E) -> float:
    """Root mean square of the norms of the rows of ``E`` (N, k)."""
    E = np.asarray(E, float)
    return float(np.sqrt((E ** 2).sum(1).mean()))


def tracking_figures(e_p, e_R) -> dict:
    """The summary's tracking figures from position errors ``e_p`` (N, 3) m and attitude errors ``e_R``
    (N, 3) rad: RMSE per axis, and the largest error norms."""
    e_p, e_R = np.asarray(e_p, float), np.asarray(e_R, float)
    return {"position_rmse_m": dict(zip("xyz", np.sqrt((e_p ** 2).mean(0)).tolist())),
            "attitude_rmse_rad": dict(zip("xyz", np.sqrt((e_R ** 2).mean(0)).tolist())),
            "position_max_error_m": float(np.linalg.norm(e_p, axis=1).max()),
            "attitude_max_error_rad": float(np.linalg.norm(e_R, axis=1).max())}


def tracking_errors(ticks):
    """(position errors (N, 3) m, attitude errors (N, 3) rad) of the loop's ticks (sim/loop.py Tick)
    against their reference."""
    pos = np.array([t.obs.position - t.reference.p for t in ticks])
    att = attitude_errors(np.array([t.reference.R for t in ticks]),
                          Rotation.from_quat(np.array([t.obs.quat_xyzw for t in ticks])))
    return pos, att


def estimation_errors(ticks, start=1.0):
    """(position m, attitude rad, velocity m/s) RMSE of the loop's estimate against ground truth after
    ``start`` s."""
    used = [t for t in ticks if t.estimate is not None and t.obs.t >= start]
    p = np.array([t.estimate.p - t.obs.position for t in used])
    v = np.array([t.estimate.v - t.obs.velocity for t in used])
    R = attitude_errors(Rotation.from_quat(np.array([t.obs.quat_xyzw for t in used])),
                        np.array([t.estimate.R for t in used]))
    return rmse(p), rmse(R), rmse(v)


def event_figures(t, e_p, e_R, onset: float, until: float, band: float = 0.02) -> dict:
    """Tracking figures of one scenario event over its window [``onset``, ``until``) s, from the run's times
    ``t`` (N,), position errors ``e_p`` (N, 3) m and attitude errors ``e_R`` (N, 3) rad: the peak position
    error (m) and when it came, the peak attitude error (deg), and the recovery time: s from the onset
    until the position error stays within ``band`` m for the rest of the window (0.0 if it never left the
    band, None if it is outside the band at the window's end). None figures when no sample falls in it."""
    t = np.asarray(t, float)
    k = (t >= onset) & (t < until)
    if not k.any():
        return {"peak_position_error_m": None, "peak_at_s": None, "peak_attitude_error_deg": None,
                "recovery_time_s": None}
    tt = t[k]
    n = np.linalg.norm(np.asarray(e_p, float)[k], axis=1)
    a = np.linalg.norm(np.asarray(e_R, float)[k], axis=1)
    outside = np.flatnonzero(n > band)
    if not outside.size:
        recovery = 0.0
    elif outside[-1] == len(n) - 1:
        recovery = None
    else:
        recovery = float(tt[outside[-1] + 1] - onset)
    i = int(np.argmax(n))
    return {"peak_position_error_m": float(n[i]), "peak_at_s": float(tt[i]),
            "peak_attitude_error_deg": float(np.rad2deg(a.max())), "recovery_time_s": recovery}
