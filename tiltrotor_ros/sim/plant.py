"""The OMAV plant: MuJoCo physics, the Pixhawk's actuators and IMU, and the Vicon (no rclpy).

Time is kept as an integer count of physics steps (nanosecond stamps stay exact). One *control tick*
is ``physics_rate / control_rate`` physics steps. Use:

    plant = Plant.from_params(params)   # or Plant(vehicle, params.section("sim"))
    out = plant.observe()              # sensor output at t = 0
    while ...:
        plant.set_command(omega, alpha)  # rotor speeds (12,) rad/s, tilt references (6,) rad
        out = plant.advance()          # one control tick; sensor output at the new time

Actuators
---------
- Rotor j: its speed follows the command through a first-order lag (vehicle.rotor_time_constant,
  exact discretisation; 0 = ideal); commands are clamped to [w_min, w_max]. Thrust c_f w^2 and drag
  torque are applied by MuJoCo at the rotor's site (see model.py).
- Tilt i: alpha follows alpha_ref as eq. (10), d alpha/dt = (alpha_ref - alpha) / tau_alpha, limited to
  +- tilt_rate_max, by a velocity servo between core and arm (the reaction torque acts on the core).

Power
-----
Each motor's electrical power (core/motor.py: the BLDC model of the FAST-Hex paper's section III-A with the
parameters of vehicle.motor) is metered on the rotor speeds of every physics step: each step at its mean speed
and its speed change (midpoint rule), summed into the tick's energy; a motor a rotor failure stopped draws
nothing. The battery (core/battery.py, vehicle.battery) delivers each tick's mean power: its voltage, current and
charge (from sim.battery.initial_soc). With sim.battery.limit_speed the speed its loaded voltage holds caps the
rotor speeds from the next tick on, and a voltage below the cut-off starts the failsafe ("low battery"); without
it the supply is ideal and the flight is the same, bit for bit, whatever the charge.

Failsafe: without a new valid command the last one is held ("hold") up to sim.command_timeout (sim
time). After it, as soon as the vehicle is outside the geofence (sim.geofence_min/max, checked each tick) or at
the battery's cut-off (with sim.battery.limit_speed), the controlled descent of sim/failsafe.py takes over
("descend") for the rest of the run: it never adds mechanical energy, and the rotors stop once the vehicle
touches the floor ("landed"). Each change is kept in ``failsafe_events`` (time, state, cause, position,
velocity, mechanical energy).

Sensors
-------
- IMU at sim.imu_rate: specific force and angular velocity in the body frame (MuJoCo accelerometer
  and gyro at O_B), plus a bias (initial value drawn once, then a random walk) plus white noise of the
  given density (discrete std = density * sqrt(rate)).
- Mocap at sim.mocap_rate: position (white noise) and attitude (rotation-vector white noise) of O_B in
  the world frame, published sim.mocap.latency after it was measured and stamped with the
  measurement time.
Randomness comes from one seed (sim.seed) split into independent streams for the IMU and the mocap:
the same seed gives identical streams, bit for bit.

Scenarios (sim.scenario, sim/scenario.py): timed off-nominal events change the actuators (a rotor's
thrust scaled or its motor stopped, a rotor or servo held, a servo's lag and rate limit), the sensors
(mocap dropouts and latency spikes, IMU bias steps) and the air (wind with Dryden turbulence and gusts,
acting through rotor drag and body drag, sim.aero.*). Each onset and end is kept in ``scenario_log``.
Without a scenario none of this code changes a number: the physics is the nominal one, bit for bit.

Faults: a non-finite state or any MuJoCo warning (e.g. bad accelerations, a diverging integrator)
latches a :class:`PlantFault`; every later call raises it again.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from tiltrotor_ros.core import so3
from tiltrotor_ros.core.vehicle import Vehicle, cross, cross_rows
from tiltrotor_ros.runtime.errors import ParameterError, TiltrotorError
from tiltrotor_ros.sim.failsafe import actuator_targets, descent_wrench
from tiltrotor_ros.sim.model import ROTOR_NAMES, TILT_NAMES, vehicle_mjcf
from tiltrotor_ros.sim.scenario import Scenario, load_scenario, resolve
from tiltrotor_ros.sim.wind import DrydenTurbulence, gust, low_altitude, wind_axes

__all__ = ["Plant", "PlantFault", "Observation", "ImuSample", "MocapSample", "FailsafeEvent", "ScenarioRecord"]


_WARNINGS = [(name, int(w)) for name, w in mujoco.mjtWarning.__members__.items() if name != "mjNWARNING"]


class PlantFault(TiltrotorError, RuntimeError):
    """The simulation diverged (non-finite state or a MuJoCo warning); the plant must stop."""


@dataclass(frozen=True)
class ImuSample:
    """One IMU sample: its time (ns), specific force (m/s^2) and angular velocity (rad/s), body frame, (3,) each."""

    stamp_ns: int
    accel: np.ndarray        # specific force, body frame, m/s^2
    gyro: np.ndarray         # angular velocity, body frame, rad/s


@dataclass(frozen=True)
class MocapSample:
    """One motion-capture pose: the time it was measured (ns), position (3,) in world ENU (m) and attitude R_WB as a
    quaternion (4,), x y z w."""

    stamp_ns: int            # time the pose was measured
    position: np.ndarray     # world ENU, m
    quat_xyzw: np.ndarray    # R_WB, x y z w


@dataclass(frozen=True)
class Observation:
    """Everything the plant gives out at one control tick (all arrays are copies)."""

    stamp_ns: int
    imu: list                # ImuSample taken since the previous tick (at t = 0: the initial one)
    mocap: list              # MocapSample whose latency has elapsed by now
    rotor_speed: np.ndarray  # (12,) rad/s
    tilt_angle: np.ndarray   # (6,) rad, unwrapped
    tilt_rate: np.ndarray    # (6,) rad/s
    # ground truth (evaluation only)
    position: np.ndarray     # world, m
    quat_xyzw: np.ndarray    # R_WB
    velocity: np.ndarray     # world, m/s
    angular_velocity: np.ndarray  # body, rad/s
    acceleration: np.ndarray      # world, m/s^2
    angular_acceleration: np.ndarray  # body, rad/s^2
    accel_bias: np.ndarray   # true IMU biases, body frame
    gyro_bias: np.ndarray
    failsafe: str            # "off" | "hold" | "descend" | "landed" (sim/failsafe.py STATES)
    power: "PowerState | None" = None   # the motors' electrical power and the battery's state

    @property
    def t(self) -> float:
        """The tick's sim time, s."""
        return self.stamp_ns * 1e-9


@dataclass(frozen=True)
class PowerState:
    """The electrical side of the vehicle at the end of a control tick (core/motor.py, core/battery.py)."""

    rotor_power: np.ndarray  # (12,) W: each motor's mean electrical power over the tick that ended now
    rotor_energy: np.ndarray  # (12,) J: each motor's energy since the start
    voltage: float           # V: the battery's terminal voltage delivering the tick's power
    current: float           # A: the battery's current
    soc: float               # the battery's state of charge (1 full; below 0 only with an ideal supply)
    speed_cap: float         # rad/s: the highest rotor speed the voltage holds (sim.battery.limit_speed), else w_max

    @property
    def power(self) -> float:
        """Total electrical power of the motors over the tick, W."""
        return float(self.rotor_power.sum())

    @property
    def energy(self) -> float:
        """Total energy since the start, J."""
        return float(self.rotor_energy.sum())


@dataclass(frozen=True)
class FailsafeEvent:
    """A change of the failsafe state: into "descend" (with its cause) or "landed"."""

    stamp_ns: int
    state: str
    cause: str
    position: np.ndarray     # world, m
    velocity: np.ndarray     # world, m/s
    mechanical_energy: float  # J: 1/2 m |v|^2 + m g z + 1/2 omega^T J omega

    @property
    def t(self) -> float:
        """The time of the change, s of sim time."""
        return self.stamp_ns * 1e-9


@dataclass(frozen=True)
class ScenarioRecord:
    """A scenario event as it happened: its "onset", or the "end" of one with a duration."""

    stamp_ns: int
    index: int               # the event's position in the scenario file
    phase: str               # "onset" | "end"
    kind: str
    detail: dict             # the event as written (Event.describe), plus what the plant took (e.g. the
                             # angle a stuck servo holds)

    @property
    def t(self) -> float:
        """The time of the event, s of sim time."""
        return self.stamp_ns * 1e-9


@dataclass
class Counters:
    """The plant's counters since start-up: commands accepted, rejected (with the last reason) and overridden by
    the failsafe, and failsafe activations."""

    commands_accepted: int = 0
    commands_rejected: int = 0
    commands_overridden: int = 0      # valid, but the failsafe had taken over
    last_reject_reason: str = ""
    failsafe_activations: int = 0
    reasons: dict = field(default_factory=dict)


class Plant:
    """The OMAV's plant (module docstring): MuJoCo physics, actuators, IMU, mocap, failsafe, power, scenarios.

    A plant takes the vehicle it flies (core/vehicle.py Vehicle: everything physical) and the simulation's
    configuration ``sim`` (the "sim" section of the validated parameters, keys without "sim.": rates, sensors,
    failsafe, geofence, battery, initial state, scenario); :meth:`from_params` builds both from a Params. The
    vehicle-specific parts are the class attributes and the methods a subclass replaces (sim/fasthex.py
    FastHexPlant): the vehicle of the parameters (:meth:`vehicle_of`), the world (:meth:`_mjcf`), the lags
    (:meth:`_lags`), the failsafe's allocation (:meth:`_allocate`); commands and observations keep the messages'
    12 rotors and 6 tilts."""

    #: MuJoCo names of the rotors' actuators and sites, the tilt joints and actuators, the free body
    rotor_names = ROTOR_NAMES
    tilt_names = TILT_NAMES
    body = "omav"
    #: the slots of the actuator messages (tiltrotor_msgs ActuatorCommand, ActuatorState)
    ROTOR_SLOTS, TILT_SLOTS = 12, 6

    @classmethod
    def vehicle_of(cls, params):
        """The vehicle this plant flies, of a validated Params (core/vehicle.py Vehicle)."""
        return Vehicle.from_params(params)

    @classmethod
    def from_params(cls, params, *, seed: int | None = None) -> "Plant":
        """The plant of a validated Params: :meth:`vehicle_of` and its "sim" section."""
        return cls(cls.vehicle_of(params), params.section("sim"), seed=seed)

    def __init__(self, vehicle, sim: dict, *, seed: int | None = None):
        self.vehicle = vehicle
        self.sim = sp = dict(sim)
        self.model = mujoco.MjModel.from_xml_string(self._mjcf())
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.dt_ns = int(round(1e9 / sp["physics_rate"]))
        self.dt = self.dt_ns * 1e-9
        self.steps_per_tick = int(round(sp["physics_rate"] / sp["control_rate"]))
        self.imu_every = int(round(sp["physics_rate"] / sp["imu_rate"]))
        self.mocap_every = int(round(sp["physics_rate"] / sp["mocap_rate"]))
        self.mocap_latency_ns = int(round(sp["mocap.latency"] * 1e9))
        # named indices, resolved once
        self._rotor_act = np.array([m.actuator(n).id for n in self.rotor_names], int)
        self._tilt_act = np.array([m.actuator(n).id for n in self.tilt_names], int)
        self._tilt_qpos = np.array([m.jnt_qposadr[m.joint(n).id] for n in self.tilt_names], int)
        self._tilt_qvel = np.array([m.jnt_dofadr[m.joint(n).id] for n in self.tilt_names], int)
        free = m.joint(self.body)
        self._qpos0, self._qvel0 = m.jnt_qposadr[free.id], m.jnt_dofadr[free.id]
        self._acc_adr = m.sensor_adr[m.sensor("imu_accel").id]
        self._gyr_adr = m.sensor_adr[m.sensor("imu_gyro").id]
        # actuator models
        self.c_f = self.vehicle.c_f
        self.w_min, self.w_max = self.vehicle.w_min, self.vehicle.w_max
        tau_r, tau_a = self._lags()
        self._rotor_keep = np.exp(-self.dt / tau_r) if tau_r > 0 else 0.0
        # exact first-order step (a servo without lag reaches its reference in one step)
        self._tilt_gain = (1.0 - np.exp(-self.dt / tau_a)) / self.dt if tau_a > 0 else 1.0 / self.dt
        self.tilt_rate_max = self.vehicle.tilt_rate_max
        # electrical power and battery (core/motor.py, core/battery.py): metered on the speeds of every physics step
        self.motor, self.battery = self.vehicle.motor, self.vehicle.battery
        self.limit_speed = sp["battery.limit_speed"]
        self.soc = sp["battery.initial_soc"]
        self._speeds = np.empty((self.steps_per_tick + 1, self.vehicle.n_rotors))   # a tick's speeds, step by step
        self._mid = np.empty((2, self.steps_per_tick, self.vehicle.n_rotors))       # their midpoints and rates
        self.rotor_energy = np.zeros(self.vehicle.n_rotors)
        self.rotor_power = np.zeros(self.vehicle.n_rotors)
        self.speed_cap = self.w_max
        self.tilt_limit = sp["tilt_command_limit"]
        self.command_timeout_ns = int(round(sp["command_timeout"] * 1e9))
        self.geofence = (np.array(sp["geofence_min"]), np.array(sp["geofence_max"]))
        if np.any(self.geofence[0] >= self.geofence[1]):
            raise ParameterError(f"the geofence is empty: min {self.geofence[0].tolist()} is not below max "
                                 f"{self.geofence[1].tolist()} on every axis", key="sim.geofence_min")
        p0 = np.asarray(sp["initial.position"], dtype=float)
        if np.any(p0 < self.geofence[0]) or np.any(p0 > self.geofence[1]):
            raise ParameterError(f"the initial position {p0.tolist()} m is outside the geofence "
                                 f"{self.geofence[0].tolist()} .. {self.geofence[1].tolist()} m: move it inside or "
                                 "widen sim.geofence_min/max", key="sim.initial.position")
        self._floor = m.geom("floor").id
        self.failsafe_events: list[FailsafeEvent] = []
        # noise
        seed = sp["seed"] if seed is None else seed
        # streams 0 and 1 are the IMU's and the mocap's whether or not a scenario draws from stream 2
        self._imu_rng, self._mocap_rng, self._wind_rng = (
            np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3))
        rate = sp["imu_rate"]
        g = lambda k: sp[f"imu.{k}"]  # noqa: E731
        self._acc_sd, self._gyr_sd = g("accel_noise_density") * np.sqrt(rate), g("gyro_noise_density") * np.sqrt(rate)
        self._acc_rw = g("accel_bias_random_walk") / np.sqrt(rate)
        self._gyr_rw = g("gyro_bias_random_walk") / np.sqrt(rate)
        self.accel_bias = self._imu_rng.normal(0.0, g("accel_bias_initial_std"), 3)
        self.gyro_bias = self._imu_rng.normal(0.0, g("gyro_bias_initial_std"), 3)
        self._pos_sd, self._att_sd = sp["mocap.position_std"], sp["mocap.attitude_std"]
        self.counters = Counters()
        self._fault: PlantFault | None = None
        self._step = 0
        self._mocap_queue: list[tuple[int, MocapSample]] = []       # (due stamp, sample)
        self._init_scenario()
        self._imu_pending: list[ImuSample] = []
        self._set_initial_state()

    # ------------------------------------------------------------------ the vehicle
    def _mjcf(self) -> str:
        """The MJCF text of the world (sim/model.py)."""
        return vehicle_mjcf(self.vehicle, self.sim["physics_rate"])

    def _lags(self) -> tuple[float, float]:
        """(rotor time constant, tilt time constant), s."""
        return self.vehicle.rotor_time_constant, self.vehicle.tilt_time_constant

    def _allocate(self, wrench) -> tuple[np.ndarray, np.ndarray]:
        """(rotor speeds rad/s, tilt references rad) that give the body ``wrench`` [f; tau] (the failsafe's)."""
        return actuator_targets(self.vehicle, wrench, self.data.qpos[self._tilt_qpos])

    # ------------------------------------------------------------------ state
    def _set_initial_state(self):
        p = self.sim
        d = self.data
        R0 = Rotation.from_euler("xyz", p["initial.rpy_deg"], degrees=True)
        d.qpos[self._qpos0:self._qpos0 + 3] = p["initial.position"]
        x, y, z, w = R0.as_quat()
        d.qpos[self._qpos0 + 3:self._qpos0 + 7] = [w, x, y, z]       # MuJoCo: w x y z
        a0 = np.asarray(p["initial.tilt_angle"], dtype=float)[:len(self._tilt_qpos)]
        d.qpos[self._tilt_qpos] = a0
        if p["initial.hover"]:
            omega, alpha = self.vehicle.hover(R0.as_matrix())
            # keep each arm's initial (possibly wound) angle: choose the hover tilt closest to it
            alpha = a0 + np.angle(np.exp(1j * (alpha - a0)))
            d.qpos[self._tilt_qpos] = alpha
            self.rotor_speed = np.clip(omega, 0.0, self.w_max)
        else:
            self.rotor_speed = np.asarray(p["initial.rotor_speed"], dtype=float)[:self.vehicle.n_rotors].copy()
        self.cmd_rotor = self.rotor_speed.copy()
        self.cmd_tilt = np.array(d.qpos[self._tilt_qpos])
        self._last_cmd_step = 0
        self._failsafe = "off"
        self._fs_tilt = self.cmd_tilt.copy()
        self._apply_actuators(self.cmd_rotor, self.cmd_tilt, lag=False)
        mujoco.mj_forward(self.model, self.data)
        self._sample_imu()
        self._sample_mocap()
        # the battery at t = 0 delivering the initial speeds' steady power (no energy spent yet)
        self.rotor_power = np.asarray(self.motor.steady_power(self.rotor_speed), float)
        self.bus_voltage, self.bus_current = self._deliver(float(self.rotor_power.sum()))

    @property
    def stamp_ns(self) -> int:
        """Sim time now, ns (a whole number of physics steps)."""
        return self._step * self.dt_ns

    @property
    def t(self) -> float:
        """Sim time now, s."""
        return self.stamp_ns * 1e-9

    @property
    def tick_ns(self) -> int:
        """The control tick, ns (sim.physics_rate / sim.control_rate physics steps)."""
        return self.steps_per_tick * self.dt_ns

    @property
    def failsafe(self) -> str:
        """The failsafe state now: "off", "hold", "descend" or "landed" (sim/failsafe.py STATES)."""
        return self._failsafe

    # ------------------------------------------------------------------ commands
    def check_command(self, rotor_speed, tilt_angle) -> str:
        """'' when the command is acceptable, else the reason it is not."""
        try:
            w = np.asarray(rotor_speed, dtype=float)
            a = np.asarray(tilt_angle, dtype=float)
        except (TypeError, ValueError):
            return "not numeric"
        if w.shape != (self.ROTOR_SLOTS,):
            return f"rotor_speed has shape {w.shape}, needs ({self.ROTOR_SLOTS},)"
        if a.shape != (self.TILT_SLOTS,):
            return f"tilt_angle has shape {a.shape}, needs ({self.TILT_SLOTS},)"
        if not np.all(np.isfinite(w)):
            return "rotor_speed contains NaN or Inf"
        if not np.all(np.isfinite(a)):
            return "tilt_angle contains NaN or Inf"
        if np.any(w < 0.0) or np.any(w > self.w_max * (1 + 1e-9)):
            j = int(np.flatnonzero((w < 0.0) | (w > self.w_max * (1 + 1e-9)))[0])
            return f"rotor_speed[{j}] = {w[j]:g} rad/s outside [0, {self.w_max:g}]"
        if np.any(np.abs(a) > self.tilt_limit):
            i = int(np.flatnonzero(np.abs(a) > self.tilt_limit)[0])
            return f"tilt_angle[{i}] = {a[i]:g} rad beyond +-{self.tilt_limit:g} (sim.tilt_command_limit)"
        return ""

    def set_command(self, rotor_speed, tilt_angle) -> bool:
        """Take a command for the coming tick; refuse (and count) an invalid one, keeping the last valid."""
        self._raise_if_faulted()
        reason = self.check_command(rotor_speed, tilt_angle)
        if reason:
            self.counters.commands_rejected += 1
            self.counters.last_reject_reason = reason
            return False
        if self._failsafe in ("descend", "landed"):      # latched: valid, counted, not flown
            self.counters.commands_overridden += 1
            return True
        self.cmd_rotor = np.clip(np.asarray(rotor_speed, dtype=float)[:self.vehicle.n_rotors], self.w_min, self.w_max)
        self.cmd_tilt = np.array(tilt_angle, dtype=float)[:len(self._tilt_qpos)]
        self.counters.commands_accepted += 1
        self._last_cmd_step = self._step
        self._failsafe = "off"
        return True

    # ------------------------------------------------------------------ failsafe
    def mechanical_energy(self) -> float:
        """1/2 m |v|^2 + m g z + 1/2 omega^T J omega of the vehicle (the rigid-body model's mass and
        inertia), J."""
        d, v = self.data, self.vehicle
        vel = d.qvel[self._qvel0:self._qvel0 + 3]
        w = d.qvel[self._qvel0 + 3:self._qvel0 + 6]
        return float(0.5 * v.mass * vel @ vel + v.mass * v.gravity * d.qpos[self._qpos0 + 2]
                     + 0.5 * w @ (np.asarray(v.inertia) * w))

    def start_failsafe(self, cause: str) -> None:
        """Enter the controlled descent (sim/failsafe.py) for the rest of the run, for ``cause``."""
        if self._failsafe in ("descend", "landed"):
            return
        self._failsafe = "descend"
        self._fs_tilt = np.array(self.data.qpos[self._tilt_qpos])
        self.counters.failsafe_activations += 1
        self._event("descend", cause)

    def _event(self, state: str, cause: str) -> None:
        d = self.data
        self.failsafe_events.append(FailsafeEvent(
            self.stamp_ns, state, cause, np.array(d.qpos[self._qpos0:self._qpos0 + 3]),
            np.array(d.qvel[self._qvel0:self._qvel0 + 3]), self.mechanical_energy()))

    def _on_floor(self) -> bool:
        d = self.data
        return any(self._floor in (c.geom1, c.geom2) for c in d.contact[:d.ncon])

    def _failsafe_targets(self) -> tuple[np.ndarray, np.ndarray]:
        d, v, p = self.data, self.vehicle, self.sim
        if self._failsafe == "descend" and self._on_floor():
            self._failsafe = "landed"
            self._event("landed", "floor contact: rotors stopped")
        if self._failsafe == "landed":
            return np.zeros(self.vehicle.n_rotors), self._fs_tilt
        w, x, y, z = d.qpos[self._qpos0 + 3:self._qpos0 + 7]
        R = Rotation.from_quat([x, y, z, w]).as_matrix()
        wrench = descent_wrench(v.mass, v.inertia, v.gravity, R, d.qvel[self._qvel0:self._qvel0 + 3],
                                d.qvel[self._qvel0 + 3:self._qvel0 + 6], p["failsafe_descent_speed"],
                                p["failsafe_velocity_gain"], p["failsafe_rate_damping"])
        speed, self._fs_tilt = self._allocate(wrench)
        return np.minimum(speed, self.w_max), self._fs_tilt

    def _check_geofence(self) -> None:
        pos = self.data.qpos[self._qpos0:self._qpos0 + 3]
        lo, hi = self.geofence
        if self._failsafe not in ("descend", "landed") and (np.any(pos < lo) or np.any(pos > hi)):
            axis = int(np.flatnonzero((pos < lo) | (pos > hi))[0])
            self.start_failsafe(f"geofence: {'xyz'[axis]} = {pos[axis]:.2f} m is outside "
                                f"[{lo[axis]:g}, {hi[axis]:g}] (sim.geofence_min/max)")

    # ------------------------------------------------------------------ scenario
    def _init_scenario(self):
        """The off-nominal events of sim.scenario and the aerodynamics (sim.aero.*); without them every
        fault field below stays None and the physics is the nominal one."""
        sp = self.sim
        name = sp["scenario"]
        self.scenario: Scenario | None = load_scenario(resolve(name)) if name else None
        self.scenario_log: list[ScenarioRecord] = []
        events = sorted(self.scenario.events, key=lambda e: (e.t, e.index)) if self.scenario else []
        self._events = [(int(round(e.t * 1e9)), e) for e in events]
        self._ends: list[tuple[int, object]] = []
        self._next_ns = self._events[0][0] if self._events else None
        self._thrust_factor = None          # (12,) thrust fraction left, once a rotor failed
        self._rotor_override: dict[int, float] = {}   # rotor -> speed it is held at (0: stopped)
        self._tilt_hold: dict[int, float] = {}        # arm -> angle a stuck servo holds
        self._dropout_until = self._latency_until = -1
        self._extra_latency_ns = 0
        self.aero = bool(sp["aero.enabled"] or (self.scenario is not None and self.scenario.windy))
        self._c_rd = sp["aero.rotor_drag_coefficient"]
        self._drag_k = 0.5 * sp["aero.air_density"] * sp["aero.body_drag_area"]
        self._wind = None                   # (mean (3,), wind axes (3, 3), DrydenTurbulence or None)
        self._gusts: list[tuple[float, object]] = []
        self._rotor_sites = np.array([self.model.site(n).id for n in self.rotor_names])
        self._rotor_bodies = self.model.site_bodyid[self._rotor_sites]
        self._rotor_roots = self.model.body_rootid[self._rotor_bodies]
        self._core_body = self.model.body(self.body).id
        self._aero_bodies = np.unique(self._rotor_bodies)
        self._aero_sum = (self._aero_bodies[:, None] == self._rotor_bodies[None, :]).astype(float)
        self.air_velocity = np.zeros(3)

    def _run_events(self):
        """Start the events due at this step and end those whose duration is over."""
        now = self.stamp_ns
        while self._events and self._events[0][0] <= now:
            t_ns, e = self._events.pop(0)
            self._start_event(e)
        for end in [x for x in self._ends if x[0] <= now]:
            self._ends.remove(end)
            self._end_event(end[1])
        times = [x[0] for x in self._events[:1] + self._ends]
        self._next_ns = min(times) if times else None

    def _log(self, e, phase, **extra):
        self.scenario_log.append(ScenarioRecord(self.stamp_ns, e.index, phase, e.kind, {**e.describe(), **extra}))

    def _start_event(self, e):
        f, k, extra = e.fields, e.kind, {}
        if k == "rotor_failure":
            if self._thrust_factor is None:
                self._thrust_factor = np.ones(self.vehicle.n_rotors)
            self._thrust_factor[f["rotor"]] = f["thrust_fraction"]
            if f["thrust_fraction"] == 0.0:
                self._rotor_override[f["rotor"]] = 0.0          # the motor stops
        elif k == "rotor_stuck":
            self._rotor_override[f["rotor"]] = min(f["speed"], self.w_max)
        elif k == "servo_stuck":
            angle = float(self.data.qpos[self._tilt_qpos[f["arm"]]])
            self._tilt_hold[f["arm"]] = angle
            extra["angle"] = angle
        elif k == "servo_slowed":
            n = self.vehicle.n_arms
            self._tilt_gain = np.broadcast_to(self._tilt_gain, (n,)).copy()
            self.tilt_rate_max = np.broadcast_to(self.tilt_rate_max, (n,)).copy()
            tau = f["time_constant"]
            self._tilt_gain[f["arm"]] = (1.0 - np.exp(-self.dt / tau)) / self.dt if tau > 0 else 1.0 / self.dt
            # a slowed servo: never faster than the servo itself (the MJCF velocity actuator's range)
            self.tilt_rate_max[f["arm"]] = min(f["rate_limit"], self.vehicle.tilt_rate_max)
            extra["rate_limit_applied"] = float(self.tilt_rate_max[f["arm"]])
        elif k == "mocap_dropout":
            self._dropout_until = self.stamp_ns + int(round(f["duration"] * 1e9))
        elif k == "mocap_latency":
            self._latency_until = self.stamp_ns + int(round(f["duration"] * 1e9))
            self._extra_latency_ns = int(round(f["latency"] * 1e9))
        elif k == "imu_bias_step":
            self.accel_bias = self.accel_bias + np.asarray(f["accel"])
            self.gyro_bias = self.gyro_bias + np.asarray(f["gyro"])
        elif k == "wind":
            mean = np.asarray(f["mean"])
            turb = f.get("turbulence")
            dryden = None
            if turb is not None:
                speed = float(np.hypot(mean[0], mean[1]))
                sigma, L = ((np.asarray(turb["sigma"]), np.asarray(turb["scale_length"])) if "sigma" in turb
                            else low_altitude(turb.get("intensity", speed), turb["altitude"]))
                dryden = DrydenTurbulence(sigma, L, speed, self.dt, self._wind_rng)
                extra.update(sigma=sigma.tolist(), scale_length=L.tolist())
            self._wind = (mean, wind_axes(mean), dryden)
        elif k == "gust":
            self._gusts.append((self.t, e))
        if e.duration is not None:
            self._ends.append((self.stamp_ns + int(round(e.duration * 1e9)), e))
        self._log(e, "onset", **extra)

    def _end_event(self, e):
        if e.kind == "wind":
            self._wind = None
        elif e.kind == "gust":
            self._gusts = [g for g in self._gusts if g[1] is not e]
        self._log(e, "end")

    def _air(self) -> np.ndarray:
        """The air's velocity at the vehicle now (world, m/s): mean wind, turbulence and gusts."""
        v = np.zeros(3)
        if self._wind is not None:
            mean, axes, dryden = self._wind
            v = v + mean + (axes @ dryden.step() if dryden is not None else 0.0)
        for t0, e in self._gusts:
            v = v + gust(self.t, t0, e.fields["amplitude"], e.fields["duration"])
        return v

    def _apply_aero(self):
        """Rotor drag (RotorS form, at each rotor) and body drag (at O_B) against the air, as applied
        forces for the coming step: Cartesian wrenches at the bodies' centres of mass (xfrc_applied), the
        force at a point p carrying the moment (p - com) x f, which MuJoCo maps to the same generalized
        forces as mj_applyFT at p (tests), in one array operation instead of a call per rotor."""
        d = self.data
        self.air_velocity = air = self._air()
        sites, bodies = self._rotor_sites, self._rotor_bodies
        # each site's linear velocity from its body's com-based velocity (as mj_objectVelocity computes it)
        cvel = d.cvel[bodies]
        pos = d.site_xpos[sites]
        vel = cvel[:, 3:] + cross_rows(cvel[:, :3], pos - d.subtree_com[self._rotor_roots])
        n = d.site_xmat[sites].reshape(-1, 3, 3)[:, :, 2]
        rel = vel - air
        perp = rel - np.einsum("ij,ij->i", rel, n)[:, None] * n
        force = -self._c_rd * np.abs(self.rotor_speed)[:, None] * perp
        xf = d.xfrc_applied
        xf[:] = 0.0
        # summed per body (two rotors per arm body) by the 0/1 matrix of which rotor is on which body
        xf[self._aero_bodies] = self._aero_sum @ np.hstack([force, cross_rows(pos - d.xipos[bodies], force)])
        rel = d.qvel[self._qvel0:self._qvel0 + 3] - air
        force = -self._drag_k * np.linalg.norm(rel) * rel
        core = self._core_body
        xf[core, :3] += force
        xf[core, 3:] += cross(d.qpos[self._qpos0:self._qpos0 + 3] - d.xipos[core], force)

    # ------------------------------------------------------------------ stepping
    def _apply_actuators(self, w_cmd, a_ref, lag=True):
        if self._rotor_override or self._tilt_hold:          # scenario faults: what the actuators really do
            w_cmd, a_ref = np.array(w_cmd, dtype=float), np.array(a_ref, dtype=float)
            for j, speed in self._rotor_override.items():
                w_cmd[j] = speed
            for i, angle in self._tilt_hold.items():
                a_ref[i] = angle
        if self.limit_speed:
            w_cmd = np.minimum(w_cmd, self.speed_cap)         # what the battery's voltage holds
        if lag:
            self.rotor_speed = w_cmd + (self.rotor_speed - w_cmd) * self._rotor_keep
        thrust = self.c_f * self.rotor_speed ** 2
        self.data.ctrl[self._rotor_act] = thrust if self._thrust_factor is None else thrust * self._thrust_factor
        alpha = self.data.qpos[self._tilt_qpos]
        self.data.ctrl[self._tilt_act] = ((a_ref - alpha) * self._tilt_gain).clip(-self.tilt_rate_max,
                                                                                 self.tilt_rate_max)

    def _targets(self) -> tuple[np.ndarray, np.ndarray]:
        """(rotor speed commands, tilt references) for the coming physics step."""
        if self._failsafe in ("descend", "landed"):
            return self._failsafe_targets()
        steps = self._step - self._last_cmd_step
        since = steps * self.dt_ns
        if since <= self.command_timeout_ns:
            # a command is good for its own tick; past that it is being held
            self._failsafe = "off" if steps < self.steps_per_tick else "hold"
            return self.cmd_rotor, self.cmd_tilt
        self.start_failsafe(f"command timeout: no valid actuator command for "
                            f"{self.command_timeout_ns * 1e-9:g} s (sim.command_timeout)")
        return self._failsafe_targets()

    def advance(self) -> Observation:
        """Advance one control tick; return the observation at the new time."""
        self._raise_if_faulted()
        m, d = self.model, self.data
        speeds = self._speeds
        speeds[0] = self.rotor_speed
        for k in range(1, self.steps_per_tick + 1):
            if self._next_ns is not None and self._next_ns <= self.stamp_ns:
                self._run_events()
            w_cmd, a_ref = self._targets()
            self._apply_actuators(w_cmd, a_ref)
            speeds[k] = self.rotor_speed
            if self.aero:
                self._apply_aero()
            mujoco.mj_step(m, d)
            self._step += 1
            if self._next_ns is not None and self._next_ns <= self.stamp_ns:
                self._run_events()               # an event at t acts on the sensors sampled at t
            if self._step % self.imu_every == 0:
                mujoco.mj_forward(m, d)          # sensors and accelerations at the new time
                self._sample_imu()
            if self._step % self.mocap_every == 0:
                self._sample_mocap()
        self._check_health()
        self._meter(speeds)
        self._check_geofence()
        return self.observe()

    def _meter(self, speeds) -> None:
        """The motors' energy over the tick whose rotor speeds, step by step, are ``speeds`` (steps + 1, 12):
        each step at its mean speed and its speed change (the midpoint rule), a stopped motor (a rotor failure
        that stopped it) drawing nothing; then the battery delivers the tick's mean power."""
        w, wdot = self._mid
        np.add(speeds[1:], speeds[:-1], out=w)
        w *= 0.5
        np.subtract(speeds[1:], speeds[:-1], out=wdot)
        wdot *= 1.0 / self.dt
        p = self.motor.power(w, wdot)
        for j, speed in self._rotor_override.items():
            if speed == 0.0:
                p[:, j] = 0.0
        energy = p.sum(axis=0) * self.dt
        self.rotor_energy += energy
        tick = self.dt * self.steps_per_tick
        self.rotor_power = energy * (1.0 / tick)
        self._draw(float(self.rotor_power.sum()), tick)

    def _draw(self, power: float, tick: float) -> None:
        """The battery delivers ``power`` (W) for ``tick`` s: its voltage, current and charge; with
        sim.battery.limit_speed the speed its voltage holds and, at its cut-off, the low-battery failsafe."""
        b = self.battery
        self.bus_voltage, self.bus_current = self._deliver(power)
        self.soc -= self.bus_current * tick / b.capacity_coulomb
        if not self.limit_speed:
            return
        self.speed_cap = min(self.w_max, self.motor.max_speed(self.bus_voltage))
        if self.bus_voltage < b.cutoff_voltage and self._failsafe not in ("descend", "landed"):
            self.start_failsafe(f"low battery: {self.bus_voltage:.2f} V under load, below the cut-off "
                                f"{b.cutoff_voltage:.2f} V (vehicle.battery.cutoff_cell_voltage), "
                                f"{max(self.soc, 0.0):.0%} charge left")

    def _deliver(self, power: float) -> tuple[float, float]:
        """(voltage V, current A) of the battery delivering ``power`` W at its charge now; asked for more than it
        can give, it sits at its matched load (half its open-circuit voltage, its largest power)."""
        b = self.battery
        at = b.terminal(self.soc, power)
        if at is None:
            e = b.open_circuit(self.soc)
            at = (0.5 * e, e / (2.0 * b.internal_resistance))
        return at

    def power_state(self) -> PowerState:
        """The electrical side now (the last tick's power, the energy so far, the battery)."""
        return PowerState(self._slots(self.rotor_power), self._slots(self.rotor_energy), float(self.bus_voltage),
                          float(self.bus_current), float(self.soc), float(self.speed_cap))

    def _check_health(self):
        d = self.data
        problems = []
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel)) and np.all(np.isfinite(d.qacc))):
            problems.append("non-finite state")
        for name, w in _WARNINGS:
            n = d.warning[w].number
            if n > 0:
                problems.append(f"MuJoCo warning {name} (x{n})")
        if problems:
            self._fault = PlantFault(f"simulation diverged at t = {self.t:.3f} s: " + ", ".join(problems)
                                     + "; the state can no longer be trusted")
            raise self._fault

    def _raise_if_faulted(self):
        if self._fault is not None:
            raise self._fault

    # ------------------------------------------------------------------ sensors
    def _sample_imu(self):
        d, rng = self.data, self._imu_rng
        acc = d.sensordata[self._acc_adr:self._acc_adr + 3] + self.accel_bias + rng.normal(0.0, self._acc_sd, 3)
        gyr = d.sensordata[self._gyr_adr:self._gyr_adr + 3] + self.gyro_bias + rng.normal(0.0, self._gyr_sd, 3)
        self._imu_pending.append(ImuSample(self.stamp_ns, acc.copy(), gyr.copy()))
        self.accel_bias = self.accel_bias + rng.normal(0.0, self._acc_rw, 3)
        self.gyro_bias = self.gyro_bias + rng.normal(0.0, self._gyr_rw, 3)

    def _sample_mocap(self):
        if self.stamp_ns < self._dropout_until:
            return                                        # scenario: mocap dropout
        d, rng = self.data, self._mocap_rng
        pos = d.qpos[self._qpos0:self._qpos0 + 3] + rng.normal(0.0, self._pos_sd, 3)
        w, x, y, z = d.qpos[self._qpos0 + 3:self._qpos0 + 7]
        q = so3.quat_xyzw(so3.exp(rng.normal(0.0, self._att_sd, 3)) @ so3.matrix_xyzw((x, y, z, w)))   # w >= 0
        latency = self.mocap_latency_ns + (self._extra_latency_ns if self.stamp_ns < self._latency_until else 0)
        self._mocap_queue.append((self.stamp_ns + latency, MocapSample(self.stamp_ns, pos.copy(), q)))

    def observe(self) -> Observation:
        """The observation at the current time; hands out (and clears) pending IMU and due mocap samples."""
        self._raise_if_faulted()
        d = self.data
        due = sorted((s for t, s in self._mocap_queue if t <= self.stamp_ns), key=lambda s: s.stamp_ns)
        self._mocap_queue = [(t, s) for t, s in self._mocap_queue if t > self.stamp_ns]
        imu, self._imu_pending = self._imu_pending, []
        w, x, y, z = d.qpos[self._qpos0 + 3:self._qpos0 + 7]
        return Observation(
            stamp_ns=self.stamp_ns, imu=imu, mocap=due,
            rotor_speed=self._slots(self.rotor_speed), tilt_angle=self._slots(self.tilt_angles(), self.TILT_SLOTS),
            tilt_rate=self._slots(self.tilt_rates(), self.TILT_SLOTS),
            position=np.array(d.qpos[self._qpos0:self._qpos0 + 3]), quat_xyzw=np.array([x, y, z, w]),
            velocity=np.array(d.qvel[self._qvel0:self._qvel0 + 3]),
            angular_velocity=np.array(d.qvel[self._qvel0 + 3:self._qvel0 + 6]),
            acceleration=np.array(d.qacc[self._qvel0:self._qvel0 + 3]),
            angular_acceleration=np.array(d.qacc[self._qvel0 + 3:self._qvel0 + 6]),
            accel_bias=self.accel_bias.copy(), gyro_bias=self.gyro_bias.copy(), failsafe=self._failsafe,
            power=self.power_state())

    def tilt_angles(self) -> np.ndarray:
        """The tilt angles now, rad (the OMAV's six arms)."""
        return self.data.qpos[self._tilt_qpos]

    def tilt_rates(self) -> np.ndarray:
        """The tilt rates now, rad/s."""
        return self.data.qvel[self._tilt_qvel]

    def _slots(self, x, n: int | None = None) -> np.ndarray:
        """A copy of ``x`` in the messages' ``n`` slots (default the rotors'), zero where the vehicle has none."""
        n = self.ROTOR_SLOTS if n is None else n
        out = np.zeros(n)
        out[:len(x)] = x
        return out

    # ------------------------------------------------------------------ analysis helpers
    def set_actuator_state(self, rotor_speed, tilt_angle):
        """Put the actuators directly into a state (speeds (12,) rad/s, tilts (6,) rad, at rest) and
        recompute the derived quantities; the command becomes the same. For analysis and tests."""
        reason = self.check_command(rotor_speed, tilt_angle)
        if reason:
            raise ValueError(f"set_actuator_state: {reason}")
        self.rotor_speed = np.array(rotor_speed, dtype=float)[:self.vehicle.n_rotors]
        self.cmd_rotor = self.rotor_speed.copy()
        self.cmd_tilt = np.array(tilt_angle, dtype=float)[:len(self._tilt_qpos)]
        self.data.qpos[self._tilt_qpos] = self.cmd_tilt
        self.data.qvel[self._tilt_qvel] = 0.0
        self._apply_actuators(self.cmd_rotor, self.cmd_tilt, lag=False)
        mujoco.mj_forward(self.model, self.data)

    def applied_wrench_body(self) -> np.ndarray:
        """Net actuator wrench on the vehicle [f; tau] about O_B in the body frame, from MuJoCo's
        generalised actuator forces on the free joint (valid after mj_forward / a step)."""
        d = self.data
        q = d.qfrc_actuator[self._qvel0:self._qvel0 + 6]
        w, x, y, z = d.qpos[self._qpos0 + 3:self._qpos0 + 7]
        R = Rotation.from_quat([x, y, z, w]).as_matrix()
        return np.concatenate([R.T @ q[:3], q[3:]])
