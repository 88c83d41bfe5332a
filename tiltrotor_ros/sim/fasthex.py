"""The FAST-Hex plant: the hexarotor with dual-tilting propellers of the FAST-Hex paper in MuJoCo (no rclpy).

``vehicle.type: fasthex`` (scripts/run.sh --vehicle fasthex, params/fasthex/vehicle.yaml) makes the graph's plant
this one. The vehicle is the FAST-Hex paper's (studies/fasthex/model.py, Table I in vehicle.fasthex.file): one
rigid body of mass m and principal inertia J at O_B (the propellers' mass is in m, as eq. 1 has it), six
propellers at p_i = l Rz((i-1) pi/3) e1 oriented R_Si(alpha, beta) (eq. 4b). Each is a MuJoCo motor on its site:
thrust f_i = c_f w_i^2 along z_Si and the drag torque (-1)^(i-1) c_f^tau f_i about it (eq. 3b).

The tilt is the flight's, not a control input (the paper's alpha(t), beta(t)): the constant angles
vehicle.fasthex.alpha_deg / beta_deg, or a profile of samples (:class:`TiltProfile`, vehicle.fasthex.tilt_profile)
interpolated shape-preserving (PCHIP: once differentiable, no overshoot between samples). A time-varying tilt turns
the propeller sites each physics step; the propellers are massless there, as in eq. (18). A tilt that is singular
(section II-B: rank F < 6) anywhere on the flight is refused before it flies (:func:`check_tilt`), except the
conventional hexarotor alpha = beta = 0 throughout, which the regulator flies as the underactuated vehicle it is.

Messages: the six rotors are slots 1..6 of ActuatorCommand/ActuatorState (slots 7..12 are 0 and a command with a
speed there is refused); ActuatorState's tilt_angle / tilt_rate carry alpha and beta (and their rates) in slots
1 and 2; the command's tilt_angle is not flown. Power is metered as the OMAV's (sim/plant.py), with the
FAST-Hex's motors (Table I) and battery (section IV). Scenarios are not offered for the FAST-Hex.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import mujoco
import numpy as np
from scipy.interpolate import PchipInterpolator

from tiltrotor_ros.runtime.errors import ParameterError
from tiltrotor_ros.sim.model import actuators_and_imu
from tiltrotor_ros.sim.plant import Plant

__all__ = ["FastHexPlant", "FastHexBody", "TiltProfile", "fasthex_of", "tilt_profile_of", "check_tilt",
           "build_fasthex_mjcf", "ROTOR_NAMES", "SINGULAR_RATIO"]

ROTOR_NAMES = tuple(f"rotor_{i}" for i in range(1, 7))
#: a tilt whose allocation's smallest singular value is below this fraction of its largest is singular here
SINGULAR_RATIO = 1e-3
#: check_flight lets a trajectory need a pull of up to this fraction of the top thrust: a minimum-energy optimum
#: rides the bound w = 0 and its interpolation between samples dips just below it (the regulator clips it to 0)
PULL_TOLERANCE = 0.01


def _fmt(v) -> str:
    return " ".join(f"{x:.17g}" for x in np.atleast_1d(v))


@dataclass(frozen=True)
class TiltProfile:
    """alpha(t), beta(t) (rad) of a flight: constant, or samples at ``times`` (s) interpolated with PCHIP and held
    beyond the first and the last. ``source``: the file (or the parameters) it came from."""

    times: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    source: str = "vehicle.fasthex.alpha_deg / beta_deg"

    def __post_init__(self):
        if len(self.times) > 1:
            object.__setattr__(self, "_a", PchipInterpolator(self.times, self.alpha, extrapolate=False))
            object.__setattr__(self, "_b", PchipInterpolator(self.times, self.beta, extrapolate=False))

    @property
    def constant(self) -> bool:
        """Whether the tilt is constant (a single sample)."""
        return len(self.times) == 1

    @classmethod
    def fixed(cls, alpha: float, beta: float) -> "TiltProfile":
        """The constant tilt (alpha, beta), rad."""
        return cls(np.zeros(1), np.array([float(alpha)]), np.array([float(beta)]))

    def at(self, t: float) -> tuple[float, float]:
        """(alpha, beta) at time ``t`` s, rad."""
        if self.constant:
            return float(self.alpha[0]), float(self.beta[0])
        t = min(max(t, self.times[0]), self.times[-1])
        return float(self._a(t)), float(self._b(t))

    def rates(self, t: float) -> tuple[float, float]:
        """(d alpha/dt, d beta/dt) at ``t``, rad/s (0 outside the samples)."""
        if self.constant or not self.times[0] <= t <= self.times[-1]:
            return 0.0, 0.0
        return float(self._a(t, 1)), float(self._b(t, 1))

    @classmethod
    def load(cls, path) -> "TiltProfile":
        """The profile of a YAML file ``samples: [{t: s, alpha_deg: deg, beta_deg: deg}, ...]`` (times increasing
        from 0); ParameterError naming the file and the sample otherwise."""
        from tiltrotor_ros.core.params import read_yaml

        path = Path(path)
        doc = read_yaml(path, "tilt profile")
        samples = doc.get("samples") if isinstance(doc, dict) else None
        if not isinstance(samples, list) or len(samples) < 2:
            raise ParameterError("a tilt profile needs 'samples:', a list of at least two {t, alpha_deg, beta_deg}",
                                 file=path)
        rows = []
        for i, s in enumerate(samples):
            try:
                row = [float(s[k]) for k in ("t", "alpha_deg", "beta_deg")]
            except (TypeError, KeyError, ValueError):
                raise ParameterError(f"sample {i}: needs numbers t (s), alpha_deg and beta_deg (deg), got {s!r}",
                                     file=path) from None
            if not all(math.isfinite(x) for x in row):
                raise ParameterError(f"sample {i}: {s!r} is not finite", file=path)
            if not (-90.0 <= row[1] <= 90.0 and -90.0 <= row[2] <= 90.0):
                raise ParameterError(f"sample {i}: alpha_deg and beta_deg must lie within [-90, 90] deg, got "
                                     f"{row[1]:g}, {row[2]:g}", file=path)
            if rows and row[0] <= rows[-1][0]:
                raise ParameterError(f"sample {i}: t = {row[0]:g} s does not come after {rows[-1][0]:g} s", file=path)
            rows.append(row)
        if rows[0][0] != 0.0:
            raise ParameterError(f"sample 0: the profile starts at t = 0, not {rows[0][0]:g} s", file=path)
        a = np.array(rows)
        return cls(a[:, 0], np.deg2rad(a[:, 1]), np.deg2rad(a[:, 2]), str(path))


def fasthex_of(params):
    """The FAST-Hex model (studies/fasthex/model.py FastHex) of vehicle.fasthex.file."""
    from tiltrotor_ros.studies.fasthex.model import FastHex, load_params

    f = params["vehicle.fasthex.file"]
    return FastHex(load_params(f or None))


def tilt_profile_of(params) -> TiltProfile:
    """The flight's tilt: vehicle.fasthex.tilt_profile if given (a file, relative to the working directory), else
    the constant vehicle.fasthex.alpha_deg / beta_deg."""
    f = params["vehicle.fasthex.tilt_profile"]
    if f:
        if not Path(f).is_file():
            raise ParameterError(f"the tilt profile {f} is not a file: give a YAML file of samples "
                                 "(sim/fasthex.py TiltProfile)", key="vehicle.fasthex.tilt_profile", value=f)
        return TiltProfile.load(f)
    return TiltProfile.fixed(math.radians(params["vehicle.fasthex.alpha_deg"]),
                             math.radians(params["vehicle.fasthex.beta_deg"]))


def conventional(profile: TiltProfile) -> bool:
    """Whether the profile is the conventional hexarotor, alpha = beta = 0 throughout."""
    return bool(np.all(profile.alpha == 0.0) and np.all(profile.beta == 0.0))


def check_tilt(fasthex, profile: TiltProfile, duration: float, step: float = 0.01) -> None:
    """Refuse (ParameterError naming the time and the angles) a tilt that is singular anywhere on [0, duration]:
    the allocation's smallest singular value below SINGULAR_RATIO of its largest (section II-B's cases), at the
    samples and every ``step`` s between them. The conventional hexarotor (alpha = beta = 0 throughout) is
    allowed: the regulator flies it underactuated."""
    if conventional(profile):
        return
    ts = np.unique(np.concatenate([np.arange(0.0, duration + step, step), profile.times[profile.times <= duration]]))
    for t in ts:
        a, b = profile.at(float(t))
        s = np.linalg.svd(fasthex.allocation(a, b), compute_uv=False)
        if s[-1] <= SINGULAR_RATIO * s[0]:
            case = _singular_case(fasthex, a, b)
            raise ParameterError(
                f"at t = {t:.2f} s the tilt alpha = {math.degrees(a):.3f} deg, beta = {math.degrees(b):.3f} deg is a "
                f"singular configuration of the FAST-Hex ({case}; rank F = {fasthex.rank(a, b, SINGULAR_RATIO)}): "
                "the regulator cannot make every wrench there; keep the tilt away from it (only alpha = beta = 0 "
                "throughout, the conventional hexarotor, may be singular)", file=profile.source)


def _singular_case(fx, a, b) -> str:
    """Which case of the paper's section II-B (a, b) is nearest to, in words."""
    ca, cb = math.cos(a), math.cos(b)
    terms = {"case 1: cos(alpha) = 0": abs(ca), "case 2: cos(beta) = 0": abs(cb),
             "case 3: eq. (7)": abs(fx.V(a) * math.sin(a) * cb ** 2 + fx.c_f_tau * math.sin(b) ** 2) / fx.l,
             "case 4: W = 0": abs(fx.W(a)) / fx.l}
    return min(terms, key=terms.get)


@dataclass(frozen=True)
class FastHexBody:
    """What the plant needs of the FAST-Hex (the fields of core/vehicle.py Vehicle it uses): mass kg, principal
    inertia (3,) kg m^2, g, c_f N/(rad/s)^2, c_f^tau m, the spin signs, the speed range rad/s, the motor and the
    battery, and the model itself (``fasthex``) with the flight's tilt (``profile``), the rotors' lag and the height
    of the floor."""

    fasthex: object
    profile: TiltProfile
    rotor_time_constant: float = 0.0   # s: first-order lag of a rotor's speed to its command (0: ideal)
    floor_height: float = -1.0         # m: the world's floor under the flight, which starts at the origin
    n_rotors: int = 6
    n_arms: int = 0
    #: no tilt servos: the tilt is the flight's profile
    tilt_rate_max = math.inf

    @property
    def p(self):
        """The model's parameters (studies/fasthex/model.py FastHexParams)."""
        return self.fasthex.p

    mass = property(lambda self: self.p.mass)
    inertia = property(lambda self: np.asarray(self.p.inertia, float))
    gravity = property(lambda self: self.p.gravity)
    c_f = property(lambda self: self.p.c_f)
    c_d = property(lambda self: self.p.c_f_tau)
    spin = property(lambda self: self.fasthex.spin)
    w_min = property(lambda self: self.p.speed_min)
    w_max = property(lambda self: self.p.speed_max)
    motor = property(lambda self: self.p.motor)
    battery = property(lambda self: self.p.battery)

    def allocation(self, t: float) -> np.ndarray:
        """F(alpha(t), beta(t)) (6, 6): thrusts N -> body wrench [N; N m] (eq. 2)."""
        return self.fasthex.allocation(*self.profile.at(t))

    def speeds_for(self, wrench, t: float = 0.0) -> np.ndarray:
        """Rotor speeds (6,) rad/s closest (least squares, thrusts clipped to the speed range) to the body
        ``wrench`` at time ``t``."""
        u = np.linalg.lstsq(self.allocation(t), np.asarray(wrench, float), rcond=None)[0]
        return np.sqrt(np.clip(u, self.c_f * self.w_min ** 2, self.c_f * self.w_max ** 2) / self.c_f)

    def hover(self, R_WB=None):
        """(rotor speeds (6,) rad/s, tilts (0,)) holding the vehicle still at attitude ``R_WB`` at t = 0."""
        R = np.eye(3) if R_WB is None else np.asarray(R_WB, float)
        f = R.T @ np.array([0.0, 0.0, self.mass * self.gravity])
        return self.speeds_for(np.concatenate([f, np.zeros(3)])), np.zeros(0)


def build_fasthex_mjcf(body: FastHexBody, physics_rate: float, floor: float) -> str:
    """The MJCF text of the FAST-Hex world: the vehicle at the origin, propellers at the tilt of t = 0, the floor at
    height ``floor`` m."""
    fx, p = body.fasthex, body.p
    frames = fx.rotor_frames(*body.profile.at(0.0))
    pos = fx.rotor_positions()
    f_max = p.c_f * p.speed_max ** 2
    sites, geoms = [], []
    for i in range(6):
        q = np.empty(4)
        mujoco.mju_mat2Quat(q, frames[i].reshape(-1))
        sites.append(f'      <site name="rotor_{i + 1}" pos="{_fmt(pos[i])}" quat="{_fmt(q)}" size="0.005"/>')
        geoms.append(f'      <geom name="arm_{i + 1}" type="capsule" fromto="0 0 0 {_fmt(pos[i])}" size="0.008" '
                     'contype="0" conaffinity="0" mass="0" rgba="0.2 0.2 0.2 1"/>')
    rotors = "\n".join(
        f'    <motor name="rotor_{i + 1}" site="rotor_{i + 1}" gear="0 0 1 0 0 {fx.spin[i] * p.c_f_tau:.17g}" '
        f'ctrllimited="true" ctrlrange="0 {f_max:.17g}"/>' for i in range(6))
    return f"""<mujoco model="fasthex">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{1.0 / physics_rate:.17g}" gravity="0 0 {-p.gravity:.17g}" integrator="implicitfast"/>
  <worldbody>
    <geom name="floor" type="plane" pos="0 0 {floor:.17g}" size="50 50 0.1" rgba="0.85 0.85 0.85 1"/>
    <body name="fasthex" pos="0 0 0">
      <freejoint name="fasthex"/>
      <inertial pos="0 0 0" mass="{p.mass:.17g}" diaginertia="{_fmt(p.inertia)}"/>
      <geom name="core" type="cylinder" size="0.08 0.03" mass="0" rgba="0.3 0.3 0.35 1"/>
      <geom name="leg" type="box" pos="0 0 -0.1" size="0.1 0.1 0.005" mass="0" rgba="0.3 0.3 0.35 1"/>
      <site name="imu" pos="0 0 0"/>
{chr(10).join(geoms)}
{chr(10).join(sites)}
    </body>
  </worldbody>
{actuators_and_imu(rotors)}"""


class FastHexPlant(Plant):
    """The FAST-Hex in the plant of sim/plant.py (module docstring): the same clock, sensors, failsafe, metering and
    messages, with its own body, six fixed-axis rotors and the flight's tilt."""

    rotor_names = ROTOR_NAMES
    tilt_names = ()
    body = "fasthex"

    @classmethod
    def vehicle_of(cls, params) -> FastHexBody:
        """The FAST-Hex of a validated Params: vehicle.fasthex.* (:func:`fasthex_of`, :func:`tilt_profile_of`)."""
        return FastHexBody(fasthex_of(params), tilt_profile_of(params), params["vehicle.fasthex.rotor_time_constant"],
                           params["vehicle.fasthex.floor_height"])

    def __init__(self, vehicle: FastHexBody, sim: dict, *, seed: int | None = None):
        if sim["scenario"]:
            raise ParameterError("scenarios are not offered for the FAST-Hex: leave sim.scenario empty",
                                 key="sim.scenario", value=sim["scenario"])
        if sim["aero.enabled"]:
            raise ParameterError("the aerodynamics (sim.aero.*) are the OMAV's, not offered for the FAST-Hex: set "
                                 "sim.aero.enabled false", key="sim.aero.enabled", value=True)
        self._quat = np.empty(4)
        super().__init__(vehicle, sim, seed=seed)

    @cached_property
    def _sites(self) -> np.ndarray:
        """The propellers' sites, to be turned: MuJoCo takes a site compiled level with its body for the body's
        own frame (site_sameframe) and would not see it turn; that shortcut is switched off for them."""
        sites = np.array([self.model.site(n).id for n in ROTOR_NAMES])
        self.model.site_sameframe[sites] = 0
        return sites

    def _mjcf(self) -> str:
        """The FAST-Hex world's MJCF (:func:`build_fasthex_mjcf`)."""
        return build_fasthex_mjcf(self.vehicle, self.sim["physics_rate"], self.vehicle.floor_height)

    def _lags(self) -> tuple[float, float]:
        """(the rotors' time constant, 1 s: no servo, the tilt's lag is unused)."""
        return self.vehicle.rotor_time_constant, 1.0

    def _allocate(self, wrench):
        return self.vehicle.speeds_for(wrench, self.t), np.zeros(0)

    def check_command(self, rotor_speed, tilt_angle) -> str:
        """Plant.check_command, and every rotor speed past the FAST-Hex's six 0: '' when acceptable, else the
        reason it is not."""
        reason = super().check_command(rotor_speed, tilt_angle)
        if reason:
            return reason
        extra = np.flatnonzero(np.asarray(rotor_speed, float)[6:])
        if extra.size:
            return f"rotor_speed[{6 + int(extra[0])}] is not 0: the FAST-Hex has rotors 0..5 only"
        return ""

    def _apply_actuators(self, w_cmd, a_ref, lag=True):
        if not self.vehicle.profile.constant:              # turn the propellers to this step's tilt
            frames = self.vehicle.fasthex.rotor_frames(*self.vehicle.profile.at(self.t))
            for site, R in zip(self._sites, frames):
                mujoco.mju_mat2Quat(self._quat, R.reshape(-1))
                self.model.site_quat[site] = self._quat
        super()._apply_actuators(w_cmd, a_ref, lag)

    def tilt_angles(self) -> np.ndarray:
        """[alpha, beta] now, rad."""
        return np.array(self.vehicle.profile.at(self.t))

    def tilt_rates(self) -> np.ndarray:
        """[d alpha/dt, d beta/dt] now, rad/s."""
        return np.array(self.vehicle.profile.rates(self.t))


def check_flight(traj, params, fraction: float | None = None) -> None:
    """Refuse (ParameterError naming the time) a trajectory the FAST-Hex of ``params`` cannot fly: a tilt singular on
    it (:func:`check_tilt`), or a wrench the rigid body needs along it (core/trajectory.py body_wrenches) that takes
    a negative thrust (beyond PULL_TOLERANCE) or one above ``fraction`` (default trajectory.max_rotor_speed_fraction)
    of the rotors' top speed; for the conventional hexarotor, which tilts its body to point its thrust, only the
    collective thrust."""
    from tiltrotor_ros.core.trajectory import body_wrenches

    body = FastHexPlant.vehicle_of(params)
    check_tilt(body.fasthex, body.profile, traj.duration)
    fraction = params["trajectory.max_rotor_speed_fraction"] if fraction is None else fraction
    u_max = body.c_f * (fraction * body.w_max) ** 2
    times, wrenches = body_wrenches(traj, body)
    flat = conventional(body.profile)
    if not flat:            # the thrusts of every sample: one solve for a constant tilt, one per sample otherwise
        thrusts = (np.linalg.solve(body.allocation(0.0), wrenches.T).T if body.profile.constant else
                   np.array([np.linalg.solve(body.allocation(float(t)), w) for t, w in zip(times, wrenches)]))
    for i, (t, w) in enumerate(zip(times, wrenches)):
        if flat:
            need, what = np.linalg.norm(w[:3]) / 6.0, "a mean thrust"
            bad = need > u_max
        else:
            u = thrusts[i]
            beyond = np.maximum(u - u_max, -PULL_TOLERANCE * u_max - u)      # > 0: outside the allowed range
            k = int(np.argmax(beyond))
            need, what = u[k], f"propeller {k + 1} to thrust"
            bad = beyond[k] > 0.0
        if bad:
            speed = math.copysign(math.sqrt(abs(need) / body.c_f), need)
            raise ParameterError(
                f"at t = {t:.3f} s the trajectory needs {what} {need:.2f} N (speed {speed:.0f} rad/s), outside "
                f"[{0.0 if flat else -PULL_TOLERANCE * u_max:.2f}, {u_max:.2f}] N"
                f" ({fraction:g} of the top speed {body.w_max:g} rad/s, "
                "trajectory.max_rotor_speed_fraction) at this tilt; slow it down or change the tilt", file=traj.source)
