"""FAST-Hex: hexarotor with synchronized dual-tilting propellers (pure numpy, no rclpy).

The vehicle of the FAST-Hex minimum-energy paper (Morbidi, Bicego, Ryll, Franchi, IROS 2018: README "Papers";
"the paper" below), in the same vehicle-model layer as the OMAV (:mod:`tiltrotor_ros.core.vehicle`,
whose rotation helpers it uses). Units: SI (m, kg, s, N, N m, rad, rad/s, V, A, W, J).

Frames and geometry (section II-A, eqs. 2-4)
---------------------------------------------
World frame F_W (z_W up, gravity -g e3), body frame F_B at the centre of mass O_B, propeller frames
F_Si (i = 1..6). Every vector below is in F_B. Propeller i sits at p_i = l Rz((i-1) pi/3) e1 (eq. 4a)
and is oriented R_Si = Rz((i-1) pi/3) Rx((-1)^(i-1) alpha) Ry(beta) (eq. 4b): all six tilt together
by alpha about x_Si (alternating sign: adjacent propellers tilt inward/outward in opposite
directions) and by beta about y_Si. Propeller i thrusts f_i >= 0 along z_Si = R_Si e3 (eq. 3a) and
makes the drag torque (-1)^(i-1) c_f^tau f_i z_Si (eq. 3b: odd propellers clockwise, even
counter-clockwise), c_f^tau = c_tau / c_f (m). The allocation matrix F(alpha, beta) (6 x 6) maps
u = [f_1..f_6] (N) onto the body wrench [force (N); torque about O_B (N m)] (eq. 2); it is built here
column by column from these vectors, not typed in from eq. (5) (test/test_fasthex.py checks it
against the printed eq. (5) and det F against eq. (6)).

Singularities (section II-B): det F = -54 c_alpha c_beta^2 (V s_alpha c_beta^2 + c_f^tau s_beta^2)^2 W
with V = l c_alpha + c_f^tau s_alpha, W = l s_alpha - c_f^tau c_alpha. Case 1 cos(alpha) = 0
(rank 5), case 2 cos(beta) = 0 (rank 4), case 3 eq. (7) (rank 4; beta = +-atan(sqrt(-V s_alpha /
c_f^tau)) for alpha in [-atan(l / c_f^tau), 0]), with case 3.1 V = 0 (alpha = -atan(l / c_f^tau)) and
case 3.2 sin(alpha) = 0 (the conventional hexarotor), case 4 W = 0 (alpha = atan(c_f^tau / l),
rank 5). The underactuation degree is delta_A = 6 - rank F.

Motor energy (section III-A, eqs. 12-17)
----------------------------------------
Current i = (T_f + c_tau w^2 + D_f w + J_t dw/dt) / K_T (eq. 12, T_L = c_tau w^2 from eq. 9c),
voltage e = R i + K_E w (eq. 14), power e i; energy (15) = integral of sum_i e_i i_i, which expands
into b1..b9 (eq. 16). With w(t0) = w(tf) the b6, b8, b9 terms integrate to zero (remark 3) and the
cost (17) is what remains. K_E = K_T = 9.5493 / K_V (Table I), J_t = J_m + J_L with
J_m = m_rot r_rot^2 and J_L = n_bl m_bl (r - eps)^2 / 4 (section IV). The model is core/motor.py's
(:attr:`FastHexParams.motor`), the one that meters the OMAV's flights too.

Unit convention of c_f and c_tau
--------------------------------
Table I prints c_f = 9.902e-4 N s^2 and c_tau = 1.896e-5 N m s^2. Read per (rad/s)^2 (convention
"rad/s", the default of params/fasthex/fasthex.yaml) the level hover speed is
sqrt(m g / (6 c_f)) = 62.94 rad/s, the hover power 6 x 15.27 W and a 15 s hover costs 1.374 kJ, just
below the paper's optimal 1.65-1.69 kJ for a 15 s flight that also climbs 8 m and starts and ends
at w = 356.047 rad/s. Read per (rev/s)^2 (convention "rev/s"), which the paper's own hover speed
2 pi sqrt(m g / (6 c_f)) = 395.465 rad/s implies (printed: 395.483), the same hover costs 8.42 kJ and
the optimal flight 8.4185 kJ, five times every printed energy. Only "rad/s" reproduces the printed
energies (1.6637 kJ against 1.6933 on 60 nodes; measured figures in docs/fasthex.md); the 2 pi in the
paper's hover formula is inconsistent with the numbers it reports.

Dynamics (eq. 18) and attitude kinematics
-----------------------------------------
State x = [x, dx, y, dy, z, dz, phi, dphi, theta, dtheta, psi, dpsi, w_1..w_6] (m, m/s, rad, rad/s,
rad/s), input eta = dw/dt (rad/s^2), R_B = Rz(psi) Ry(theta) Rx(phi) (below eq. 18: ZYX, i.e. yaw psi
about z_W, then pitch theta about the new y, then roll phi about the new x). Two kinematics
(:data:`KINEMATICS`, argument ``kinematics`` of :meth:`FastHex.dynamics`):

- "paper": eq. (18) as printed. x8, x10, x12 enter Euler's equation J dw/dt = -w x J w + tau as the body
  angular velocity omega_B of eq. (1) *and* are integrated as the Euler-angle rates (dphi/dt = x8, ...).
  That is exact only while roll and pitch stay small; nothing in it couples the three angles, so a
  rotation about z_B always changes psi alone, whatever the roll and pitch.
- "euler": physically consistent. x8, x10, x12 are omega_B = [p, q, r] (body frame, eq. 1), Euler's
  equation unchanged, and the angles follow d[phi, theta, psi]/dt = T(phi, theta) omega_B with the ZYX
  matrix :func:`euler_rates_matrix` (singular at theta = +-90 deg). The boundary states mean the same
  in both (all rates zero <=> omega_B = 0).

:meth:`FastHex.dynamics_quaternion` is the same rigid body with a unit quaternion (19 states, no
singularity): the open-loop "physical" flight of any optimum (fasthex_ocp.fly_physical) uses it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from tiltrotor_ros.core.battery import Battery
from tiltrotor_ros.core.motor import Motor
from tiltrotor_ros.core.vehicle import SOC_POINTS, Vehicle, battery_of, rot_x, rot_y, rot_z
from tiltrotor_ros.runtime.errors import NonFiniteError, ParameterError, ShapeError

__all__ = ["FastHexParams", "FastHex", "load_params", "default_params_file", "check_angle",
           "STATE_NAMES", "N_STATES", "N_INPUTS", "euler_to_R", "KINEMATICS", "check_kinematics",
           "euler_rates_matrix", "body_rates_matrix", "quat_multiply", "quat_to_R", "euler_to_quat",
           "quat_to_euler", "N_STATES_QUAT", "to_quaternion_state", "from_quaternion_state"]

STATE_NAMES = ("x", "vx", "y", "vy", "z", "vz", "phi", "dphi", "theta", "dtheta", "psi", "dpsi",
               "w1", "w2", "w3", "w4", "w5", "w6")
N_STATES = 18
N_INPUTS = 6
#: 60 / (2 pi) as printed in Table I (K_E = 9.5493 / K_V converts rpm/V to V s/rad).
RPM_PER_RAD_S = 9.5493
SPEED_UNITS = ("rad/s", "rev/s")


def check_angle(value, name: str) -> float:
    """``value`` as a finite float (rad); NonFiniteError naming ``name`` otherwise."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ShapeError(f"{name} must be a number (rad), got {value!r}") from None
    if not math.isfinite(v):
        raise NonFiniteError(f"{name} must be a finite angle, got {v}: pass a number of radians "
                             f"(the CLI takes degrees)")
    return v


def euler_to_R(phi: float, theta: float, psi: float) -> np.ndarray:
    """R_B = Rz(psi) Ry(theta) Rx(phi) (eq. 18): body-to-world rotation from roll, pitch, yaw (rad)."""
    return rot_z(psi) @ rot_y(theta) @ rot_x(phi)


#: Attitude kinematics of the 18-state model (module docstring): the paper's eq. (18) as printed, or ZYX
#: Euler angles driven by the body angular velocity.
KINEMATICS = ("paper", "euler")
#: Quaternion state: [x, y, z, vx, vy, vz, q_w, q_x, q_y, q_z, p, q, r, w_1..w_6].
N_STATES_QUAT = 19


def check_kinematics(kinematics: str) -> str:
    """``kinematics`` if it is one of :data:`KINEMATICS`; ValueError otherwise."""
    if kinematics not in KINEMATICS:
        raise ValueError(f"unknown attitude kinematics {kinematics!r}: use one of {', '.join(KINEMATICS)}")
    return kinematics


def euler_rates_matrix(phi: float, theta: float) -> np.ndarray:
    """T(phi, theta) (3, 3): d[phi, theta, psi]/dt = T omega_B for R_B = Rz(psi) Ry(theta) Rx(phi) and
    omega_B the body-frame angular velocity (R_B^T dR_B/dt = [omega_B]x). Singular at cos(theta) = 0."""
    cph, sph, cth, tth = math.cos(phi), math.sin(phi), math.cos(theta), math.tan(theta)
    return np.array([[1.0, sph * tth, cph * tth],
                     [0.0, cph, -sph],
                     [0.0, sph / cth, cph / cth]])


def body_rates_matrix(phi: float, theta: float) -> np.ndarray:
    """W(phi, theta) (3, 3) = T^-1: omega_B = W d[phi, theta, psi]/dt (ZYX)."""
    cph, sph, cth, sth = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    return np.array([[1.0, 0.0, -sth],
                     [0.0, cph, sph * cth],
                     [0.0, -sph, cph * cth]])


def quat_multiply(a, b) -> np.ndarray:
    """Hamilton product a b of quaternions [w, x, y, z]."""
    aw, av = a[0], np.asarray(a[1:], float)
    bw, bv = b[0], np.asarray(b[1:], float)
    return np.concatenate([[aw * bw - av @ bv], aw * bv + bw * av + np.cross(av, bv)])


def quat_to_R(q) -> np.ndarray:
    """Body-to-world rotation of the quaternion q = [w, x, y, z] (normalised here)."""
    q = np.asarray(q, float)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def euler_to_quat(phi: float, theta: float, psi: float) -> np.ndarray:
    """The unit quaternion [w, x, y, z] of Rz(psi) Ry(theta) Rx(phi)."""
    def half(axis, a):
        q = np.zeros(4)
        q[0] = math.cos(a / 2.0)
        q[axis] = math.sin(a / 2.0)
        return q
    return quat_multiply(quat_multiply(half(3, psi), half(2, theta)), half(1, phi))


def quat_to_euler(q) -> np.ndarray:
    """ZYX angles [phi, theta, psi] (rad; theta in [-90, 90] deg, phi, psi in (-180, 180]) of q."""
    R = quat_to_R(q)
    return np.array([math.atan2(R[2, 1], R[2, 2]), math.asin(max(-1.0, min(1.0, -R[2, 0]))),
                     math.atan2(R[1, 0], R[0, 0])])


def to_quaternion_state(x) -> np.ndarray:
    """18-state x (Euler angles, rates read as omega_B) -> 19-state quaternion state."""
    x = np.asarray(x, float)
    return np.concatenate([x[[0, 2, 4]], x[[1, 3, 5]], euler_to_quat(x[6], x[8], x[10]), x[[7, 9, 11]], x[12:]])


def from_quaternion_state(s) -> np.ndarray:
    """19-state quaternion state -> 18-state x with the ZYX angles of the quaternion and omega_B as rates."""
    s = np.asarray(s, float)
    x = np.empty(N_STATES)
    x[[0, 2, 4]] = s[0:3]
    x[[1, 3, 5]] = s[3:6]
    x[[6, 8, 10]] = quat_to_euler(s[6:10])
    x[[7, 9, 11]] = s[10:13]
    x[12:] = s[13:]
    return x


# ---------------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class _Key:
    name: str
    unit: str
    lo: float | None = None      # exclusive lower bound (None: none)
    lo_incl: bool = False        # the bound is inclusive
    size: int | None = None
    kind: type = float


_KEYS = (
    _Key("mass", "kg", 0.0), _Key("gravity", "m/s^2", 0.0), _Key("arm_length", "m", 0.0),
    _Key("inertia", "kg m^2", 0.0, size=3),
    _Key("thrust_coefficient", "N s^2", 0.0), _Key("drag_coefficient", "N m s^2", 0.0),
    _Key("drag_to_thrust_printed", "m", 0.0),
    _Key("motor_velocity_constant", "rpm/V", 0.0), _Key("winding_resistance", "ohm", 0.0),
    _Key("friction_torque", "N m", 0.0, True), _Key("viscous_damping", "N m s/rad", 0.0, True),
    _Key("rotor_radius", "m", 0.0), _Key("rotor_mass", "kg", 0.0), _Key("motor_inertia_printed", "kg m^2", 0.0),
    _Key("blade_count", "", 0.0, kind=int), _Key("blade_mass", "kg", 0.0, True),
    _Key("propeller_radius", "m", 0.0), _Key("blade_root_offset", "m", 0.0, True),
    _Key("speed_min", "rad/s", 0.0, True), _Key("speed_max", "rad/s", 0.0),
)
_MISSION_KEYS = (
    _Key("duration", "s", 0.0), _Key("target_position", "m", None, size=3),
    _Key("target_yaw_deg", "deg", None), _Key("boundary_rotor_speed", "rad/s", 0.0, True),
)


@dataclass(frozen=True)
class Mission:
    """Boundary states of section IV: rest at the origin -> rest at ``target_position`` (m, world)
    with yaw ``target_yaw_deg`` (deg) after ``duration`` (s); all rotors at ``boundary_rotor_speed``
    (rad/s) at both ends."""

    duration: float = 15.0
    target_position: tuple = (4.0, 6.0, 8.0)
    target_yaw_deg: float = 45.0
    boundary_rotor_speed: float = 356.047

    def boundary_states(self) -> tuple[np.ndarray, np.ndarray]:
        """(x_t0, x_tf), each (18,) in the state order of :data:`STATE_NAMES`."""
        x0 = np.zeros(N_STATES)
        x0[12:] = self.boundary_rotor_speed
        xf = x0.copy()
        xf[[0, 2, 4]] = self.target_position
        xf[10] = math.radians(self.target_yaw_deg)
        return x0, xf


@dataclass(frozen=True)
class FastHexParams:
    """Table I of the paper (see params/fasthex/fasthex.yaml for the source of each value).

    ``thrust_coefficient`` (c_f) and ``drag_coefficient`` (c_tau) are given per
    ``coefficient_speed_unit`` squared; :attr:`c_f` and :attr:`c_tau` are always per (rad/s)^2.
    """

    mass: float = 2.4
    gravity: float = 9.8066
    arm_length: float = 0.315
    inertia: tuple = (1.1549e-2, 1.1368e-2, 1.9444e-2)
    thrust_coefficient: float = 9.902e-4
    drag_coefficient: float = 1.896e-5
    drag_to_thrust_printed: float = 1.91e-2
    motor_velocity_constant: float = 760.0
    winding_resistance: float = 0.07
    friction_torque: float = 4.0e-2
    viscous_damping: float = 2.0e-4
    rotor_radius: float = 0.0175
    rotor_mass: float = 0.05
    motor_inertia_printed: float = 1.531e-5
    blade_count: int = 2
    blade_mass: float = 0.007
    propeller_radius: float = 0.1524
    blade_root_offset: float = 0.004
    speed_min: float = 0.0
    speed_max: float = 750.0
    coefficient_speed_unit: str = "rad/s"
    mission: Mission = field(default_factory=Mission)
    battery: Battery = field(default_factory=lambda: Battery(
        cells=4, packs=1, capacity=2.2, resistance=0.03, ocv_soc=SOC_POINTS,
        ocv_cell=(3.27, 3.69, 3.73, 3.77, 3.80, 3.84, 3.87, 3.92, 3.97, 4.07, 4.20), cutoff_cell=3.3))
    source: str = "<defaults>"

    def __post_init__(self):
        for k in _KEYS:
            _check_number(self, k, getattr(self, k.name), self.source, "fasthex.")
        if self.coefficient_speed_unit not in SPEED_UNITS:
            raise ParameterError("unknown speed unit of c_f and c_tau", file=self.source,
                                 key="fasthex.coefficient_speed_unit", value=self.coefficient_speed_unit,
                                 allowed=" or ".join(repr(u) for u in SPEED_UNITS))
        if not self.speed_min < self.speed_max:
            raise ParameterError(f"speed_min must be below speed_max ({self.speed_max} rad/s): lower "
                                 "fasthex.speed_min or raise fasthex.speed_max", file=self.source,
                                 key="fasthex.speed_min", value=self.speed_min, allowed=f"< {self.speed_max}")
        if not self.blade_root_offset < self.propeller_radius:
            raise ParameterError("the blade root offset must be inside the propeller radius", file=self.source,
                                 key="fasthex.blade_root_offset", value=self.blade_root_offset,
                                 allowed=f"< propeller_radius = {self.propeller_radius}")
        # The printed derived values must agree with their definitions to the printed digits.
        if abs(self.c_f_tau - self.drag_to_thrust_printed) > 0.006 * self.drag_to_thrust_printed:
            raise ParameterError(f"c_tau / c_f = {self.c_f_tau:.4g} m disagrees with the printed c_f^tau "
                                 "(Table I: 1.91e-2 m); check thrust_coefficient and drag_coefficient",
                                 file=self.source, key="fasthex.drag_to_thrust_printed",
                                 value=self.drag_to_thrust_printed)
        if abs(self.J_m - self.motor_inertia_printed) > 0.005 * self.motor_inertia_printed:
            raise ParameterError(f"m_rot r_rot^2 = {self.J_m:.4g} kg m^2 disagrees with the printed J_m "
                                 "(Table I: 1.531e-5); check rotor_mass and rotor_radius", file=self.source,
                                 key="fasthex.motor_inertia_printed", value=self.motor_inertia_printed)
        m = self.mission
        if not isinstance(m, Mission):
            raise ParameterError("mission must be a Mission", file=self.source, key="fasthex.mission")
        for k in _MISSION_KEYS:
            _check_number(m, k, getattr(m, k.name), self.source, "fasthex.mission.")
        if not self.speed_min <= m.boundary_rotor_speed <= self.speed_max:
            raise ParameterError("the boundary rotor speed must lie within [speed_min, speed_max]",
                                 file=self.source, key="fasthex.mission.boundary_rotor_speed",
                                 value=m.boundary_rotor_speed, allowed=f"[{self.speed_min}, {self.speed_max}]")

    # -------------------------------------------------------------- derived constants
    @property
    def speed_unit_factor(self) -> float:
        """(rad/s per unit of coefficient_speed_unit)^2: 1 for rad/s, (2 pi)^2 for rev/s."""
        return 1.0 if self.coefficient_speed_unit == "rad/s" else (2.0 * math.pi) ** 2

    @property
    def c_f(self) -> float:
        """Thrust coefficient, N / (rad/s)^2 (f = c_f w^2, eq. 9a)."""
        return self.thrust_coefficient / self.speed_unit_factor

    @property
    def c_tau(self) -> float:
        """Drag-torque coefficient, N m / (rad/s)^2 (tau_d = c_tau w^2, eq. 9c)."""
        return self.drag_coefficient / self.speed_unit_factor

    @property
    def c_f_tau(self) -> float:
        """c_f^tau = c_tau / c_f, m (independent of the speed unit)."""
        return self.drag_coefficient / self.thrust_coefficient

    @property
    def K_E(self) -> float:
        """Voltage constant, V s/rad: 9.5493 / K_V (Table I)."""
        return self.motor.K_E

    @property
    def K_T(self) -> float:
        """Torque constant, N m/A: equal to K_E (section III-A)."""
        return self.motor.K_T

    @property
    def J_m(self) -> float:
        """Motor rotor inertia m_rot r_rot^2 (thin cylindrical shell), kg m^2."""
        return self.rotor_mass * self.rotor_radius ** 2

    @property
    def J_L(self) -> float:
        """Propeller (load) inertia n_bl m_bl (r - eps)^2 / 4, kg m^2."""
        return 0.25 * self.blade_count * self.blade_mass * (self.propeller_radius - self.blade_root_offset) ** 2

    @property
    def J_t(self) -> float:
        """Total rotating inertia J_m + J_L, kg m^2."""
        return self.J_m + self.J_L

    @property
    def motor(self) -> Motor:
        """One of the six motors with its propeller (core/motor.py), K_E with the printed 9.5493 rpm per rad/s."""
        return Motor(velocity_constant=self.motor_velocity_constant, resistance=self.winding_resistance,
                     friction_torque=self.friction_torque, viscous_damping=self.viscous_damping, inertia=self.J_t,
                     drag_coefficient=self.c_tau, rpm_per_rad_s=RPM_PER_RAD_S)

    def b(self) -> np.ndarray:
        """b_1..b_9 of eq. (16) as an array b[0..8] (units: W, W s, W s^2, W s^3, W s^4, W s^2, W s^4,
        W s^3, W s^4 with w in rad/s)."""
        return self.motor.b()


def _check_number(obj, key: _Key, value, file, prefix):
    name = prefix + key.name
    if key.size is not None:
        try:
            arr = [float(v) for v in value]
        except (TypeError, ValueError):
            raise ParameterError(f"must be a list of {key.size} numbers [{key.unit}]", file=file, key=name,
                                 value=value) from None
        if len(arr) != key.size:
            raise ParameterError(f"must have exactly {key.size} elements [{key.unit}]", file=file, key=name,
                                 value=value)
        values = arr
        object.__setattr__(obj, key.name, tuple(arr))
    else:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"must be a number [{key.unit}]", file=file, key=name, value=value)
        if key.kind is int:
            if float(value) != int(value):
                raise ParameterError("must be an integer", file=file, key=name, value=value)
            object.__setattr__(obj, key.name, int(value))
        else:
            object.__setattr__(obj, key.name, float(value))
        values = [float(value)]
    for v in values:
        if not math.isfinite(v):
            raise ParameterError(f"must be finite [{key.unit}]", file=file, key=name, value=value)
        if key.lo is not None and (v < key.lo or (v == key.lo and not key.lo_incl)):
            raise ParameterError(f"out of range [{key.unit}]", file=file, key=name, value=value,
                                 allowed=f"{'>=' if key.lo_incl else '>'} {key.lo:g}")


def default_params_file() -> Path:
    """params/fasthex/fasthex.yaml of the source checkout (or of the installed share directory)."""
    from tiltrotor_ros.core.params import params_dir

    return params_dir() / "fasthex" / "fasthex.yaml"


def load_params(path=None, **overrides) -> FastHexParams:
    """Read and validate a FAST-Hex parameter file (default :func:`default_params_file`).

    The file is a ROS 2 parameter file with every key under ``/**: ros__parameters: fasthex:``.
    ``overrides`` replace values after reading (e.g. ``coefficient_speed_unit="rev/s"``).
    Raises ParameterError naming the file and key on a missing or malformed file, unknown, missing or
    invalid keys.
    """
    path = Path(path) if path is not None else default_params_file()
    if not path.is_file():
        raise ParameterError("parameter file not found: pass an existing file (the default is "
                             "params/fasthex/fasthex.yaml)", file=path)
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ParameterError(f"not valid YAML ({e}): fix the syntax", file=path) from None
    try:
        sec = doc["/**"]["ros__parameters"]["fasthex"]
    except (TypeError, KeyError):
        raise ParameterError("expected the keys under '/**: ros__parameters: fasthex:' "
                             "(see params/fasthex/fasthex.yaml)", file=path) from None
    if not isinstance(sec, dict):
        raise ParameterError("'fasthex' must be a mapping of keys", file=path, key="fasthex")
    allowed = {k.name for k in _KEYS} | {"coefficient_speed_unit", "mission", "battery"}
    unknown = sorted(set(sec) - allowed)
    if unknown:
        raise ParameterError("unknown key(s) " + ", ".join(unknown), file=path, key="fasthex." + unknown[0],
                             allowed=", ".join(sorted(allowed)))
    missing = sorted(allowed - set(sec))
    if missing:
        raise ParameterError("missing key(s) " + ", ".join(missing) + ": every key of "
                             "params/fasthex/fasthex.yaml must be set", file=path, key="fasthex." + missing[0])
    m = sec["mission"]
    if not isinstance(m, dict):
        raise ParameterError("must be a mapping", file=path, key="fasthex.mission", value=m)
    m_allowed = {k.name for k in _MISSION_KEYS}
    if set(m) != m_allowed:
        bad = sorted(set(m) ^ m_allowed)
        raise ParameterError("unknown or missing key(s) " + ", ".join(bad), file=path,
                             key="fasthex.mission." + bad[0], allowed=", ".join(sorted(m_allowed)))
    values = {k: v for k, v in sec.items() if k not in ("mission", "battery")}
    values.update(overrides)
    return FastHexParams(**values, mission=Mission(**m), battery=_battery(sec["battery"], path), source=str(path))


def _battery(b, path) -> Battery:
    """The ``fasthex.battery`` mapping of a parameter file as a core/battery.py Battery (the keys of
    params/vehicle.yaml's vehicle.battery); ParameterError naming the key."""
    keys = ("cells", "packs", "capacity", "internal_resistance", "cell_voltage_curve", "cutoff_cell_voltage")
    if not isinstance(b, dict) or set(b) != set(keys):
        bad = sorted(set(b) ^ set(keys)) if isinstance(b, dict) else ["(not a mapping)"]
        raise ParameterError("unknown or missing key(s) " + ", ".join(bad), file=path, key="fasthex.battery",
                             allowed=", ".join(keys))
    try:
        if len(b["cell_voltage_curve"]) != 11:
            raise ValueError("cell_voltage_curve needs 11 voltages (0, 10, ..., 100 % charge)")
        return battery_of({f"battery.{k}": v for k, v in b.items()})
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"not a battery: {exc}", file=path, key="fasthex.battery", value=b) from None


# ---------------------------------------------------------------------------------- vehicle
class FastHex:
    """The FAST-Hex vehicle model: geometry, allocation F(alpha, beta), singularities, BLDC energy, eq. (18).

    Angles alpha, beta in rad. Propellers are numbered 1..6 in the paper and 0..5 in arrays.
    """

    n_rotors = 6

    def __init__(self, params: FastHexParams | None = None):
        self.p = params if params is not None else FastHexParams()
        self.spin = np.array([(-1.0) ** i for i in range(6)])      # (-1)^(i-1), i = 1..6 (eq. 3b)
        self.arm_angles = np.arange(6) * math.pi / 3.0             # (i-1) pi/3 (eq. 4a)
        self.inertia = np.diag(self.p.inertia)
        self.inertia_inv = np.diag(1.0 / np.asarray(self.p.inertia))
        self._motor = self.p.motor
        self._b = self._motor.b()

    # ------------------------------------------------------------------ geometry (eqs. 2-4)
    @property
    def l(self) -> float:
        """Arm length l, m: the distance of every propeller from O_B (eq. 4a)."""
        return self.p.arm_length

    @property
    def c_f_tau(self) -> float:
        """c_f^tau = c_tau / c_f, m: drag torque per thrust (eq. 3b)."""
        return self.p.c_f_tau

    def rotor_positions(self) -> np.ndarray:
        """(6, 3) p_{B,Si} = l Rz((i-1) pi/3) e1 (eq. 4a), m, body frame."""
        return self.l * np.stack([rot_z(g)[:, 0] for g in self.arm_angles])

    def rotor_frames(self, alpha, beta) -> np.ndarray:
        """(6, 3, 3) R_Si(alpha, beta) = Rz((i-1) pi/3) Rx((-1)^(i-1) alpha) Ry(beta) (eq. 4b)."""
        a = check_angle(alpha, "alpha")
        b = check_angle(beta, "beta")
        return np.stack([rot_z(g) @ rot_x(s * a) @ rot_y(b) for g, s in zip(self.arm_angles, self.spin)])

    def thrust_axes(self, alpha, beta) -> np.ndarray:
        """(6, 3) unit spinning axes z_Si = R_Si e3, body frame."""
        return self.rotor_frames(alpha, beta)[:, :, 2].copy()

    def allocation(self, alpha, beta) -> np.ndarray:
        """F(alpha, beta) (6, 6): [force N; torque about O_B N m] = F u, u = thrusts f_i (N) (eq. 2).

        Column i is [z_Si; p_i x z_Si + (-1)^(i-1) c_f^tau z_Si] from eqs. (3a), (3b), (4a), (4b).
        """
        z = self.thrust_axes(alpha, beta)
        p = self.rotor_positions()
        F = np.empty((6, 6))
        F[:3] = z.T
        F[3:] = (np.cross(p, z) + (self.spin * self.c_f_tau)[:, None] * z).T
        return F

    def F1(self, alpha, beta) -> np.ndarray:
        """(3, 6) force part of F (body frame)."""
        return self.allocation(alpha, beta)[:3]

    def F2(self, alpha, beta) -> np.ndarray:
        """(3, 6) torque part of F (body frame, about O_B)."""
        return self.allocation(alpha, beta)[3:]

    def V(self, alpha) -> float:
        """V = l cos(alpha) + c_f^tau sin(alpha), m (below eq. 5)."""
        return self.l * math.cos(alpha) + self.c_f_tau * math.sin(alpha)

    def W(self, alpha) -> float:
        """W = l sin(alpha) - c_f^tau cos(alpha), m (below eq. 5)."""
        return self.l * math.sin(alpha) - self.c_f_tau * math.cos(alpha)

    def det_closed_form(self, alpha, beta) -> float:
        """Eq. (6): -54 c_alpha c_beta^2 (V s_alpha c_beta^2 + c_f^tau s_beta^2)^2 W, m^3."""
        a, b = check_angle(alpha, "alpha"), check_angle(beta, "beta")
        ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
        return -54.0 * ca * cb ** 2 * (self.V(a) * sa * cb ** 2 + self.c_f_tau * sb ** 2) ** 2 * self.W(a)

    def singular_values(self, alpha, beta) -> np.ndarray:
        """The singular values of F(alpha, beta), (6,), in descending order."""
        return np.linalg.svd(self.allocation(alpha, beta), compute_uv=False)

    def rank(self, alpha, beta, rtol: float = 1e-9) -> int:
        """Numerical rank of F: singular values above ``rtol`` times the largest."""
        s = self.singular_values(alpha, beta)
        return int(np.sum(s > rtol * s[0]))

    def underactuation_degree(self, alpha, beta, rtol: float = 1e-9) -> int:
        """delta_A = 6 - rank F (footnote 2); 0 means fully actuated."""
        return 6 - self.rank(alpha, beta, rtol)

    # ------------------------------------------------------------------ critical angles
    def alpha_case4(self) -> float:
        """W = 0: alpha = atan(c_f^tau / l), rad (eq. 8; 3.4785 deg with Table I)."""
        return math.atan(self.c_f_tau / self.l)

    def alpha_case31(self) -> float:
        """V = 0: alpha = -atan(l / c_f^tau), rad (case 3.1; -86.5215 deg with Table I)."""
        return -math.atan(self.l / self.c_f_tau)

    def beta_case3(self, alpha) -> float:
        """beta >= 0 on the case-3 curve (eq. 7) for alpha in [-atan(l / c_f^tau), 0]:
        beta = atan(sqrt(-V sin(alpha) / c_f^tau)); rad. ValueError outside that range."""
        a = check_angle(alpha, "alpha")
        q = -self.V(a) * math.sin(a) / self.c_f_tau
        if q < 0.0:
            raise ValueError(f"eq. (7) has no real beta at alpha = {math.degrees(a):.4f} deg: it needs "
                             f"alpha in [{math.degrees(self.alpha_case31()):.4f}, 0] deg (mod 180)")
        return math.atan(math.sqrt(q))

    def singular_cases(self) -> list[dict]:
        """The four singular cases of section II-B (with 3.1, 3.2 and a general case-3 point), each with
        the paper's rank and the (alpha, beta) at which to check it."""
        a3 = math.radians(-40.0)
        return [
            dict(case="1", condition="cos(alpha) = 0", alpha=math.pi / 2, beta=0.0, paper_rank=5),
            dict(case="1", condition="cos(alpha) = 0", alpha=-math.pi / 2, beta=math.radians(20.0), paper_rank=5),
            dict(case="2", condition="cos(beta) = 0", alpha=0.0, beta=-math.pi / 2, paper_rank=4),
            dict(case="2", condition="cos(beta) = 0", alpha=math.radians(30.0), beta=math.pi / 2, paper_rank=4),
            dict(case="3", condition="V sin(alpha) cos^2(beta) + c_f^tau sin^2(beta) = 0 (eq. 7)",
                 alpha=a3, beta=self.beta_case3(a3), paper_rank=4),
            dict(case="3", condition="eq. (7), beta < 0 branch", alpha=a3, beta=-self.beta_case3(a3), paper_rank=4),
            dict(case="3.1", condition="V = 0: alpha = -atan(l / c_f^tau)", alpha=self.alpha_case31(), beta=0.0,
                 paper_rank=4),
            dict(case="3.2", condition="sin(alpha) = 0 (conventional hexarotor)", alpha=0.0, beta=0.0, paper_rank=4),
            dict(case="4", condition="W = 0: alpha = atan(c_f^tau / l) (eq. 8)", alpha=self.alpha_case4(), beta=0.0,
                 paper_rank=5),
        ]

    # ------------------------------------------------------------------ OMAV layer
    def as_vehicle(self) -> Vehicle:
        """The beta = 0 FAST-Hex as an OMAV-layer :class:`Vehicle` (one rotor per arm): its
        ``A_alpha(alternating_alpha(alpha)) / c_f`` equals F(alpha, 0). The Vehicle's drag torque is
        -s c_d f about the thrust axis, so s_i = -(-1)^(i-1)."""
        p = self.p
        return Vehicle(mass=p.mass, inertia=np.asarray(p.inertia), arm_length=p.arm_length,
                       arm_angles=self.arm_angles, arm_inclinations=np.zeros(6), c_f=p.c_f,
                       c_d=p.c_f_tau, spin=-self.spin, w_min=p.speed_min, w_max=p.speed_max,
                       gravity=p.gravity, rotors_per_arm=1)

    def alternating_alpha(self, alpha) -> np.ndarray:
        """(6,) the per-arm tilt (-1)^(i-1) alpha, rad."""
        return self.spin * check_angle(alpha, "alpha")

    # ------------------------------------------------------------------ hover
    def hover_speed_level(self, alpha=0.0, beta=0.0) -> float:
        """Equal rotor speed (rad/s) holding a level FAST-Hex: 6 c_f w^2 cos(alpha) cos(beta) = m g."""
        a, b = check_angle(alpha, "alpha"), check_angle(beta, "beta")
        k = 6.0 * self.p.c_f * math.cos(a) * math.cos(b)
        if k <= 0.0:
            return float("inf")
        return math.sqrt(self.p.mass * self.p.gravity / k)

    def hover_speed_paper_formula(self) -> float:
        """The paper's 2 pi sqrt(m g / (6 c_f)) with c_f as printed (395.483 rad/s, section IV)."""
        return 2.0 * math.pi * math.sqrt(self.p.mass * self.p.gravity / (6.0 * self.p.thrust_coefficient))

    # ------------------------------------------------------------------ BLDC model (eqs. 12-17)
    @property
    def b(self) -> np.ndarray:
        """b_1..b_9 (eq. 16) as b[0..8]."""
        return self._b.copy()

    def motor_current(self, w, wdot):
        """Eq. (12): i = (T_f + c_tau w^2 + D_f w + J_t dw/dt) / K_T, A (w rad/s, dw/dt rad/s^2)."""
        return self._motor.current(w, wdot)

    def motor_voltage(self, w, current):
        """Eq. (14): e = R i + K_E w, V."""
        return self._motor.voltage(w, current)

    def motor_power(self, w, wdot):
        """Electric power e i of one motor (eqs. 12, 14), W; elementwise over arrays."""
        return self._motor.power(w, wdot)

    def power_eq16(self, w, wdot):
        """The integrand of eq. (16) for one motor (the b-polynomial), W; equals :meth:`motor_power`."""
        b = self._b
        w, wd = np.asarray(w, float), np.asarray(wdot, float)
        return (b[0] + b[1] * w + b[2] * w ** 2 + b[3] * w ** 3 + b[4] * w ** 4 + b[5] * wd + b[6] * wd ** 2
                + b[7] * w * wd + b[8] * w ** 2 * wd)

    def power_eq17(self, w, wdot):
        """The integrand of the simplified cost (17) for one motor (b6, b8, b9 dropped), W."""
        b = self._b
        w, wd = np.asarray(w, float), np.asarray(wdot, float)
        return b[0] + b[1] * w + b[2] * w ** 2 + b[3] * w ** 3 + b[4] * w ** 4 + b[6] * wd ** 2

    def boundary_energy(self, w0, wf) -> float:
        """Remark 3: the b6, b8, b9 terms of eq. (16) integrated, sum over motors, J (0 if w0 == wf)."""
        b = self._b
        w0, wf = np.asarray(w0, float), np.asarray(wf, float)
        return float(np.sum(b[5] * (wf - w0) + 0.5 * b[7] * (wf ** 2 - w0 ** 2) + b[8] / 3.0 * (wf ** 3 - w0 ** 3)))

    def energy(self, t, w, wdot=None, *, cost: str = "eq15") -> float:
        """Energy (J) of a rotor-speed history: t (T,) s, w (T, 6) rad/s, optionally dw/dt (T, 6) rad/s^2
        (default: second-order finite differences of w). cost "eq15": integral of sum e_i i_i
        (eqs. 12, 14, 15); "eq17": the simplified cost (17). Trapezoidal rule over t."""
        t = np.asarray(t, float)
        w = np.asarray(w, float)
        if t.ndim != 1 or t.size < 2:
            raise ShapeError(f"t must be a vector of at least 2 times, got shape {t.shape}")
        if w.shape != (t.size, 6):
            raise ShapeError(f"w must have shape ({t.size}, 6), got {w.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(w))):
            raise NonFiniteError("t and w must be finite")
        if np.any(np.diff(t) <= 0.0):
            raise ValueError("t must be strictly increasing")
        if wdot is None:
            wdot = np.gradient(w, t, axis=0, edge_order=2)
        wdot = np.asarray(wdot, float)
        if wdot.shape != w.shape:
            raise ShapeError(f"wdot must have shape {w.shape}, got {wdot.shape}")
        if cost == "eq15":
            pw = self.motor_power(w, wdot).sum(axis=1)
        elif cost == "eq17":
            pw = self.power_eq17(w, wdot).sum(axis=1)
        else:
            raise ValueError(f"cost must be 'eq15' or 'eq17', got {cost!r}")
        return float(np.sum(0.5 * (pw[1:] + pw[:-1]) * np.diff(t)))

    def hover_energy(self, duration: float, w: float) -> float:
        """Energy (J) of all six motors held at constant speed w (rad/s) for ``duration`` s:
        6 T (b1 + b2 w + b3 w^2 + b4 w^3 + b5 w^4)."""
        b = self._b
        return 6.0 * float(duration) * float(b[0] + b[1] * w + b[2] * w ** 2 + b[3] * w ** 3 + b[4] * w ** 4)

    # ------------------------------------------------------------------ dynamics (eq. 18)
    def dynamics(self, x, eta, F1, F2, kinematics: str = "paper") -> np.ndarray:
        """dx/dt of eq. (18) for state x (18,) and input eta (6,) rad/s^2, with F1, F2 (3, 6) of the
        fixed (alpha, beta). ``kinematics``: "paper" (eq. 18 as printed: the angle rates are x8, x10,
        x12) or "euler" (x8, x10, x12 = omega_B, angle rates T(phi, theta) omega_B). Returns (18,)."""
        x = np.asarray(x, float)
        eta = np.asarray(eta, float)
        p = self.p
        w2 = x[12:] ** 2
        R = euler_to_R(x[6], x[8], x[10])
        acc = p.c_f / p.mass * (R @ (F1 @ w2)) - np.array([0.0, 0.0, p.gravity])
        om = x[[7, 9, 11]]
        domega = self.inertia_inv @ (-np.cross(om, self.inertia @ om) + p.c_f * (F2 @ w2))
        dx = np.empty(N_STATES)
        dx[[0, 2, 4]] = x[[1, 3, 5]]
        dx[[1, 3, 5]] = acc
        if check_kinematics(kinematics) == "paper":
            dx[[6, 8, 10]] = om
        else:
            dx[[6, 8, 10]] = euler_rates_matrix(x[6], x[8]) @ om
        dx[[7, 9, 11]] = domega
        dx[12:] = eta
        return dx

    def dynamics_quaternion(self, s, eta, F1, F2, *, gain: float = 1.0) -> np.ndarray:
        """The rigid body of eq. (1) with rotor speeds, attitude as a quaternion: s (19,) =
        [position (3), velocity (3), q = [w, x, y, z] (4), omega_B (3), w_1..w_6], ds/dt (19,).
        dq/dt = q (x) [0, omega_B] / 2 + gain (1 - |q|^2) q: the second term (zero on the unit sphere)
        pulls an integrated q back to unit norm; R_B is that of q / |q|."""
        s = np.asarray(s, float)
        p = self.p
        w2 = s[13:] ** 2
        q = s[6:10]
        om = s[10:13]
        ds = np.empty(N_STATES_QUAT)
        ds[0:3] = s[3:6]
        ds[3:6] = p.c_f / p.mass * (quat_to_R(q) @ (F1 @ w2)) - np.array([0.0, 0.0, p.gravity])
        ds[6:10] = 0.5 * quat_multiply(q, np.concatenate([[0.0], om])) + gain * (1.0 - q @ q) * q
        ds[10:13] = self.inertia_inv @ (-np.cross(om, self.inertia @ om) + p.c_f * (F2 @ w2))
        ds[13:] = eta
        return ds
