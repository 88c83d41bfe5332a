"""Full-pose (SE(3)) reference trajectories through waypoints (paper sections 5.2, 6.1), pure numpy.

Position: the minimum-snap spline per axis (7th-order pieces, min int snap^2 by its KKT system) through
the waypoint positions, C4 at interior waypoints (the optimum is then C6), at rest (v = a = j = 0)
at both ends and at waypoints marked ``stop: true``. Mark a waypoint where the vehicle should hold
still (before a flip, a hover during a rotation): without it the spline keeps moving through it and
rings (a 0 -> 1.9 -> 1.9 -> 0 m plateau overshoots to 3.0 m, which the flight-volume check refuses).

Attitude: from one waypoint to the next the body turns about a fixed axis of its own frame,
R(t) = R_k Exp(s(tau) phi_k), tau in [0, 1], with the 7th-order rest-to-rest profile s (s, s', s'', s'''
zero at both ends). phi_k may be longer than pi: ``rotate_deg: [360, 0, 0]`` is a roll flip, two full
turns about z_B are ``[0, 0, 720]``. Waypoints may instead give an absolute ``rpy_deg`` (roll, pitch,
yaw, extrinsic x-y-z), reached the short way. Angular velocity, acceleration and jerk are then exact:
omega_B = s' phi_k / T, psi_B = s'' phi_k / T^2, zeta_B = s''' phi_k / T^3 (body), rotated to the world.
The attitude is at rest at every waypoint; its derivatives are continuous (zero) there.

Sampled trajectories (a planner's output, ``samples:`` instead of ``waypoints:``): position, velocity,
acceleration and jerk at each sample, joined by the septic polynomial that matches all four at both ends of each
interval (C3); the attitude turns about a fixed axis per interval with a cubic profile that matches the samples'
body rates (given, or estimated from the neighbouring intervals). At rest at both ends.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from tiltrotor_ros.core import so3
from tiltrotor_ros.core.control import Reference
from tiltrotor_ros.runtime.errors import ParameterError

__all__ = ["Trajectory", "load_trajectory", "flight_volume", "library", "check_feasible"]


def flight_volume(params=None) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper corner), world ENU, m, of the flight volume: ``params``' sim.geofence_min/max, the one
    definition of it (the lab's, section 5.2: ~4 x 4 m, 3 m high, in params/sim.yaml). Waypoint files are
    checked against it, the plant's failsafe guards it, the verdict counts leaving it. None: the default
    parameters'."""
    if params is None:
        from tiltrotor_ros.core import params as P

        params = P.load()
    return np.array(params["sim.geofence_min"], float), np.array(params["sim.geofence_max"], float)


#: i! / (i - d)!, the factor of tau^(i - d) in the d-th derivative of tau^i (d <= i < 8), as the float quotient
_FALLING = [[math.factorial(i) / math.factorial(i - d) if i >= d else 0.0 for i in range(8)] for d in range(8)]


def _septic_basis(tau, d):
    """Row of d-th derivatives of [1, tau, ..., tau^7] at tau."""
    f = _FALLING[d]
    return np.array([0.0] * d + [f[i] * tau ** (i - d) for i in range(d, 8)])


_FALLING4 = np.array(_FALLING[:4])                                     # (4, 8)
_POWER4 = np.maximum(np.arange(8)[None, :] - np.arange(4)[:, None], 0)  # i - d where the factor is non-zero


def _septic_rows(tau):
    """The rows of :func:`_septic_basis` for d = 0..3 at once, (4, 8)."""
    return _FALLING4 * (float(tau) ** np.arange(8.0))[_POWER4]


# coefficients of the 7th-order rest-to-rest profile s(t) = 35 t^4 - 84 t^5 + 70 t^6 - 20 t^7, t in [0, 1]
_REST_TO_REST = np.array([0, 0, 0, 0, 35.0, -84.0, 70.0, -20.0])


def _rest_to_rest(tau):
    """s, s', s'', s''' of the rest-to-rest profile at normalised time tau (clipped to [0, 1])."""
    t = np.float64(min(max(tau, 0.0), 1.0))
    return [float(_septic_basis(t, d) @ _REST_TO_REST) for d in range(4)]


@dataclass(frozen=True)
class Trajectory:
    """A full-pose reference trajectory (load_trajectory): for each segment k, from times[k] to times[k + 1], a
    7th-order position polynomial per axis (world, m) in normalised segment time, and a turn phi[k] about a fixed
    body axis from the attitude R_wp[k]; ``sample(t)`` gives the Reference."""

    name: str
    times: np.ndarray            # (N+1,) waypoint times, s
    coeffs: np.ndarray           # (N, 3, 8) position polynomials in normalised segment time
    R_wp: list                   # attitudes at the waypoints (3x3)
    phi: np.ndarray              # (N, 3) body rotation vector of each segment, rad
    source: str = ""
    profiles: np.ndarray | None = None   # (N, 8) each segment's attitude profile s(tau); None: rest-to-rest

    @property
    def duration(self) -> float:
        """Time from the first to the last waypoint (or sample), s."""
        return float(self.times[-1] - self.times[0])

    def __post_init__(self):
        object.__setattr__(self, "_time_list", [float(x) for x in self.times])    # for bisect, once

    def _segment(self, t):
        k = min(max(bisect.bisect_right(self._time_list, t) - 1, 0), len(self.times) - 2)
        T = self.times[k + 1] - self.times[k]
        return k, T, float(min(max((t - self.times[k]) / T, 0.0), 1.0))

    def start(self) -> dict:
        """The plant's start at the trajectory's first pose, as parameter overrides: sim.initial.position and
        sim.initial.rpy_deg."""
        r0 = self.sample(float(self.times[0]))
        rpy = Rotation.from_matrix(r0.R).as_euler("xyz", degrees=True)
        return {"sim.initial.position": tuple(float(x) for x in r0.p),
                "sim.initial.rpy_deg": tuple(float(x) for x in rpy)}

    def sample(self, t: float) -> Reference:
        """The full-state reference at time t (held at the ends)."""
        k, T, tau = self._segment(t)
        B = _septic_rows(tau)                          # tau is in [0, 1]: also the rest-to-rest profile's
        scale = 1.0 / T ** np.arange(4.0)[:, None]
        der = (B @ self.coeffs[k].T) * scale           # (4, 3): p, v, a, j
        s = B @ (_REST_TO_REST if self.profiles is None else self.profiles[k])
        phi = self.phi[k]
        R = self.R_wp[k] @ so3.exp(s[0] * phi)
        if t <= self.times[0] or t >= self.times[-1]:
            z = np.zeros(3)
            return Reference(p=der[0], v=z, a=z, j=z, R=R, omega=z, psi=z, zeta=z)
        body = R @ (np.outer(s[1:], phi) * scale[1:]).T           # R (w_b, p_b, z_b) as columns
        return Reference(p=der[0], v=der[1], a=der[2], j=der[3], R=R, omega=body[:, 0], psi=body[:, 1],
                         zeta=body[:, 2])


def _snap_hessian(T):
    """Q with c^T Q c = int_0^T (d^4 p / dt^4)^2 dt for p(t) = sum c_i (t/T)^i (analytic)."""
    Q = np.zeros((8, 8))
    for i in range(4, 8):
        for j in range(4, 8):
            ki = math.factorial(i) / math.factorial(i - 4)
            kj = math.factorial(j) / math.factorial(j - 4)
            Q[i, j] = ki * kj / (i + j - 7) / T ** 7
    return Q


def _spline(times, points, stops=()):
    """(N, 3, 8) coefficients of the minimum-snap spline (normalised time per segment): through the points,
    C4 at interior waypoints, at rest (v = a = j = 0) at both ends and at the waypoints in ``stops``.
    Without stops the optimum is C6 (the Euler-Lagrange conditions of min int snap^2)."""
    n = len(times) - 1
    T = np.diff(times)
    H = np.zeros((8 * n, 8 * n))
    for k in range(n):
        H[8 * k:8 * k + 8, 8 * k:8 * k + 8] = _snap_hessian(T[k])

    def row(seg, tau, d):
        r = np.zeros(8 * n)
        r[8 * seg:8 * seg + 8] = _septic_basis(tau, d) / T[seg] ** d
        return r

    rows, tags = [], []
    for k in range(n):
        rows += [row(k, 0.0, 0), row(k, 1.0, 0)]
        tags += [k, k + 1]
    for k in range(n - 1):
        if k + 1 in stops:                 # at a stop both sides come to rest; no continuity above that
            for d in range(1, 4):
                rows += [row(k, 1.0, d), row(k + 1, 0.0, d)]
                tags += [None, None]
            continue
        for d in range(1, 5):
            rows.append(row(k, 1.0, d) - row(k + 1, 0.0, d))
            tags.append(None)
    for d in range(1, 4):
        rows += [row(0, 0.0, d), row(n - 1, 1.0, d)]
        tags += [None, None]
    A = np.array(rows)
    # equality-constrained least squares by the null-space method: c = c0 + N z, z minimising the
    # snap energy (SVD, so that dependent constraint rows do no harm)
    U, s, Vt = np.linalg.svd(A)
    rank = int((s > s[0] * 1e-10).sum())
    N = Vt[rank:].T
    coeffs = np.zeros((n, 3, 8))
    for ax in range(3):
        b = np.array([points[t, ax] if t is not None else 0.0 for t in tags])
        c0 = Vt[:rank].T @ ((U[:, :rank].T @ b) / s[:rank])
        if N.shape[1]:
            z = -np.linalg.solve(N.T @ H @ N, N.T @ H @ c0)
            c0 = c0 + N @ z
        coeffs[:, ax, :] = c0.reshape(n, 8)
    return coeffs


def _fail(path, msg, i=None, what="waypoint"):
    where = f"{what} {i}: " if i is not None else ""
    raise ParameterError(f"{where}{msg}", file=path)


def load_trajectory(path, volume=None) -> Trajectory:
    """Read and validate a waypoint YAML file (errors name the file, the waypoint and the problem): every
    waypoint and the path between them inside ``volume`` (lower, upper corner; default: flight_volume())."""
    from tiltrotor_ros.core.params import read_yaml

    path = Path(path)
    doc = read_yaml(path, "a waypoint YAML file or a name from params/trajectories/")
    lo, hi = flight_volume() if volume is None else (np.asarray(v, float) for v in volume)
    if isinstance(doc, dict) and "samples" in doc:
        return _inside(_load_samples(path, doc, lo, hi), lo, hi)
    if not isinstance(doc, dict) or not isinstance(doc.get("waypoints"), list) or len(doc["waypoints"]) < 2:
        _fail(path, "needs a mapping with a list 'waypoints' (or 'samples') of at least two entries")
    unknown = set(doc) - {"name", "description", "waypoints"}
    if unknown:
        _fail(path, f"unknown key(s) {sorted(unknown)}; allowed: name, description, waypoints (or samples)")
    times, points, R_wp, phis, stops = [], [], [], [], []
    R = np.eye(3)
    for i, wp in enumerate(doc["waypoints"]):
        if not isinstance(wp, dict):
            _fail(path, "must be a mapping with t, position and optionally rpy_deg or rotate_deg", i)
        extra = set(wp) - {"t", "position", "rpy_deg", "rotate_deg", "stop"}
        if extra:
            _fail(path, f"unknown field(s) {sorted(extra)}; allowed: t, position, rpy_deg, rotate_deg, stop", i)
        if "stop" in wp and not isinstance(wp["stop"], bool):
            _fail(path, f"stop must be true or false (got {wp['stop']!r})", i)
        if wp.get("stop") and 0 < i < len(doc["waypoints"]) - 1:
            stops.append(i)
        for key in ("t", "position"):
            if key not in wp:
                _fail(path, f"missing field '{key}'", i)
        if "rpy_deg" in wp and "rotate_deg" in wp:
            _fail(path, "give either rpy_deg (absolute) or rotate_deg (turn from the previous waypoint), not both", i)
        t = wp["t"]
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
            _fail(path, f"t must be a finite number of seconds (got {t!r})", i)
        if times and t <= times[-1]:
            _fail(path, f"times must increase: t = {t} after t = {times[-1]}", i)
        vecs = {}
        for key in ("position", "rpy_deg", "rotate_deg"):
            if key in wp:
                v = wp[key]
                ok = isinstance(v, list) and len(v) == 3 and all(
                    isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)
                if not ok:
                    _fail(path, f"{key} must be a list of three finite numbers (got {v!r})", i)
                vecs[key] = np.asarray(v, float)
        p = vecs["position"]
        if np.any(p < lo) or np.any(p > hi):
            _fail(path, f"position {p.tolist()} is outside the flight volume {lo.tolist()} .. {hi.tolist()} m", i)
        if i == 0:
            if "rotate_deg" in vecs:
                _fail(path, "the first waypoint gives the start attitude: use rpy_deg", i)
            R = Rotation.from_euler("xyz", vecs.get("rpy_deg", np.zeros(3)), degrees=True).as_matrix()
        else:
            if "rotate_deg" in vecs:
                phi = np.deg2rad(vecs["rotate_deg"])
            elif "rpy_deg" in vecs:
                target = Rotation.from_euler("xyz", vecs["rpy_deg"], degrees=True).as_matrix()
                phi = Rotation.from_matrix(R.T @ target).as_rotvec()
            else:
                phi = np.zeros(3)
            phis.append(phi)
            R_wp.append(R)
            R = R @ Rotation.from_rotvec(phi).as_matrix()
        times.append(float(t))
        points.append(p)
    times = np.asarray(times)
    traj = Trajectory(name=str(doc.get("name", path.stem)), times=times,
                      coeffs=_spline(times, np.asarray(points), stops), R_wp=R_wp, phi=np.asarray(phis),
                      source=str(path))
    return _inside(traj, lo, hi)


def _inside(traj: Trajectory, lo, hi) -> Trajectory:
    """``traj``, whose path between its points (waypoints or samples) must stay inside the volume (lo, hi) too."""
    times = traj.times
    what = "samples" if traj.profiles is not None else "waypoints"
    for t in np.arange(times[0], times[-1], 0.01):
        p = traj.sample(t).p
        if np.any(p < lo) or np.any(p > hi):
            k = int(np.searchsorted(times, t, side="right"))
            _fail(Path(traj.source), f"the path between {what} {k - 1} and {k} leaves the flight volume at "
                                     f"t = {t:.2f} s (position {np.round(p, 3).tolist()}); move or slow the {what}")
    return traj


#: the fields of one sample of a sampled trajectory, and whether each is required
SAMPLE_FIELDS = {"t": True, "position": True, "velocity": True, "acceleration": True, "jerk": True,
                 "rpy_deg": False, "angular_velocity": False}


def _load_samples(path: Path, doc: dict, lo, hi) -> Trajectory:
    """A sampled trajectory (a planner's output): ``samples``, a list of {t, position, velocity, acceleration, jerk
    (world, SI), rpy_deg (absolute attitude; default: the previous sample's, level at the first), angular_velocity
    (body, rad/s; default: from the neighbouring samples)}, at rest at both ends. Position: on each interval the
    septic polynomial that matches position, velocity, acceleration and jerk at both samples (C3). Attitude: the
    body turns about the fixed axis phi_k from one sample to the next with the cubic profile s(tau) whose rates at
    both ends are the samples' angular velocities along phi_k."""
    unknown = set(doc) - {"name", "description", "samples"}
    if unknown:
        _fail(path, f"unknown key(s) {sorted(unknown)}; a sampled trajectory has name, description, samples")
    rows = doc["samples"]
    if not isinstance(rows, list) or len(rows) < 2:
        _fail(path, "'samples' must be a list of at least two samples")
    t, vec, R, omega = [], {k: [] for k in ("position", "velocity", "acceleration", "jerk")}, [], []
    R_prev = np.eye(3)
    for i, row in enumerate(rows):
        if not isinstance(row, dict):
            _fail(path, "must be a mapping with " + ", ".join(SAMPLE_FIELDS), i, "sample")
        extra = set(row) - set(SAMPLE_FIELDS)
        if extra:
            _fail(path, f"unknown field(s) {sorted(extra)}; allowed: {', '.join(SAMPLE_FIELDS)}", i, "sample")
        for key, required in SAMPLE_FIELDS.items():
            if required and key not in row:
                _fail(path, f"missing field '{key}' (a sample gives t, position, velocity, acceleration and jerk)", i,
                      "sample")
        ti = row["t"]
        if isinstance(ti, bool) or not isinstance(ti, (int, float)) or not math.isfinite(ti):
            _fail(path, f"t must be a finite number of seconds (got {ti!r})", i, "sample")
        if t and ti <= t[-1]:
            _fail(path, f"times must increase: t = {ti} after t = {t[-1]}", i, "sample")
        t.append(float(ti))
        got = {}
        for key in ("position", "velocity", "acceleration", "jerk", "rpy_deg", "angular_velocity"):
            if key in row:
                v = row[key]
                if not (isinstance(v, list) and len(v) == 3 and all(
                        isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)):
                    _fail(path, f"{key} must be a list of three finite numbers (got {v!r})", i, "sample")
                got[key] = np.asarray(v, float)
        if np.any(got["position"] < lo) or np.any(got["position"] > hi):
            _fail(path, f"position {got['position'].tolist()} is outside the flight volume {lo.tolist()} .. "
                        f"{hi.tolist()} m", i, "sample")
        for key in vec:
            vec[key].append(got[key])
        if "rpy_deg" in got:
            R_prev = Rotation.from_euler("xyz", got["rpy_deg"], degrees=True).as_matrix()
        R.append(R_prev)
        omega.append(got.get("angular_velocity"))
    for i in (0, len(rows) - 1):
        moving = [k for k in ("velocity", "acceleration", "jerk") if np.any(vec[k][i] != 0.0)]
        if moving or (omega[i] is not None and np.any(omega[i] != 0.0)):
            _fail(path, f"a sampled trajectory starts and ends at rest: {', '.join(moving) or 'angular_velocity'} "
                        "must be [0, 0, 0] here", i, "sample")
    times = np.asarray(t)
    T = np.diff(times)
    P = {k: np.asarray(v) for k, v in vec.items()}
    # position: the septic Hermite interpolant of each interval, in normalised time
    M = np.vstack([_septic_rows(0.0), _septic_rows(1.0)])
    rhs = np.stack([P["position"][:-1], P["velocity"][:-1] * T[:, None], P["acceleration"][:-1] * T[:, None] ** 2,
                    P["jerk"][:-1] * T[:, None] ** 3, P["position"][1:], P["velocity"][1:] * T[:, None],
                    P["acceleration"][1:] * T[:, None] ** 2, P["jerk"][1:] * T[:, None] ** 3], axis=1)  # (N, 8, 3)
    coeffs = np.linalg.solve(M, rhs).transpose(0, 2, 1)                                        # (N, 3, 8)
    # attitude: the rotation of each interval and the body rate at each sample (given, else the mean of the
    # neighbouring intervals' constant rates; zero at the ends)
    phi = np.array([Rotation.from_matrix(R[k].T @ R[k + 1]).as_rotvec() for k in range(len(T))])
    rate = [w if w is not None else (0.5 * (phi[k - 1] / T[k - 1] + phi[k] / T[k])
                                     if 0 < k < len(rows) - 1 else np.zeros(3)) for k, w in enumerate(omega)]
    profiles = np.zeros((len(T), 8))
    for k in range(len(T)):
        n2 = float(phi[k] @ phi[k])
        s0, s1 = (T[k] * float(rate[j] @ phi[k]) / n2 if n2 > 1e-18 else 1.0 for j in (k, k + 1))
        profiles[k, 1:4] = (s0, 3.0 - 2.0 * s0 - s1, s0 + s1 - 2.0)
    return Trajectory(name=str(doc.get("name", path.stem)), times=times, coeffs=coeffs, R_wp=R[:-1], phi=phi,
                      source=str(path), profiles=profiles)


def library(vehicle: str = "omav") -> dict[str, Path]:
    """The shipped trajectories of ``vehicle``, by name: the OMAV's params/trajectories/*.yaml, the FAST-Hex's
    params/fasthex/trajectories/*.yaml (in its larger flight volume)."""
    from tiltrotor_ros.core.params import params_dir

    where = params_dir() / ("trajectories" if vehicle == "omav" else f"{vehicle}/trajectories")
    return {p.stem: p for p in sorted(where.glob("*.yaml"))}


def body_wrenches(traj: Trajectory, vehicle, per_segment: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """(times (N,), body wrenches (N, 6)) the rigid body needs along the whole path (eq. 4: force
    m R^T (a - g), torque J psi_B + omega_B x J omega_B), ``per_segment`` + 1 samples in each segment
    (both ends included), all segments at once per segment (numpy; ``sample`` is the per-instant form)."""
    m, J = vehicle.mass, np.diag(vehicle.inertia)
    g = np.array([0.0, 0.0, -vehicle.gravity])
    tau = np.linspace(0.0, 1.0, per_segment + 1)
    basis = [np.array([_septic_basis(x, d) for x in tau]) for d in range(3)]          # (n, 8) each
    prof = [b @ _REST_TO_REST for b in basis]                                                    # s, s', s''
    ts, out = [], []
    for k in range(len(traj.times) - 1):
        if traj.profiles is not None:                                    # a sampled trajectory's own profile
            prof = [b @ traj.profiles[k] for b in basis]
        T = traj.times[k + 1] - traj.times[k]
        acc = basis[2] @ traj.coeffs[k].T / T ** 2                                   # (n, 3) world
        R = Rotation.from_matrix(traj.R_wp[k]) * Rotation.from_rotvec(np.outer(prof[0], traj.phi[k]))
        w_b = np.outer(prof[1], traj.phi[k]) / T
        p_b = np.outer(prof[2], traj.phi[k]) / T ** 2
        force = m * R.inv().apply(acc - g)
        torque = p_b @ J.T + np.cross(w_b, w_b @ J.T)
        ts.append(traj.times[k] + tau * T)
        out.append(np.hstack([force, torque]))
    return np.concatenate(ts), np.concatenate(out)


def peak_rotor_speed(traj: Trajectory, vehicle, per_segment: int = 400) -> tuple[float, float]:
    """(largest rotor speed the trajectory needs, its time) over the whole path: ``body_wrenches``
    allocated by the pseudo-inverse (eq. 15; ``Vehicle.allocate_speeds``)."""
    t, w = body_wrenches(traj, vehicle, per_segment)
    speed = vehicle.allocate_speeds(w)
    i = int(np.argmax(speed.max(1)))
    return float(speed[i].max()), float(t[i])


def check_endurance(traj: Trajectory, vehicle, soc: float) -> float:
    """Raise ParameterError if the vehicle's battery, from the state of charge ``soc``, cannot hover for the
    trajectory's duration before its cut-off (core/battery.py): hovering is about what a mission needs at least (a
    descent takes a little less, every move more). Returns the energy (J) the battery holds at the hover power."""
    power = vehicle.hover_power()
    available = vehicle.battery.energy_available(soc, power)
    need = power * traj.duration
    if need > available:
        raise ParameterError(
            f"the battery cannot finish this trajectory: hovering alone for its {traj.duration:g} s takes "
            f"{need / 1e3:.1f} kJ ({power:.0f} W), and from a charge of {soc:.0%} (sim.battery.initial_soc) the "
            f"battery gives {available / 1e3:.1f} kJ before its cut-off; charge it, give a larger vehicle.battery, "
            "shorten the trajectory or set sim.battery.limit_speed false (an ideal supply)", file=traj.source)
    return available


def check_feasible(traj: Trajectory, vehicle, max_fraction: float = 1.0, per_segment: int = 400) -> float:
    """Raise ParameterError if, anywhere on the path, the wrench the trajectory needs (rigid body, eq. 4)
    allocated by the pseudo-inverse (eq. 15) needs a rotor speed above ``max_fraction`` of the limit
    (``trajectory.max_rotor_speed_fraction``: the rest is the controller's headroom). The whole path is
    sampled (``peak_rotor_speed``) and the peak is what is reported, so a slower version of a refused
    move never needs more. Returns the peak. Tilt rates are not checked: near level hover the optimal
    tilts are undefined (a rank-reduction singularity) and jump, and the differential allocation does
    not follow them there anyway."""
    w, t = peak_rotor_speed(traj, vehicle, per_segment)
    limit = max_fraction * vehicle.w_max
    if w > limit:
        k = min(int(np.searchsorted(traj.times, t, side="right")) - 1, len(traj.times) - 2)
        raise ParameterError(
            f"waypoint {k} -> {k + 1}: at t = {t:.3f} s the trajectory needs a rotor speed of {w:.0f} rad/s, above "
            f"{limit:.0f} ({max_fraction:g} of the limit {vehicle.w_max:g}, trajectory.max_rotor_speed_fraction; "
            f"the rest is the controller's headroom); slow it down", file=traj.source)
    return w

