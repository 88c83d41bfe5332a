"""Tiltrotor vehicle model: geometry and static allocation (pure numpy, no rclpy).

Frames: body frame B is FLU with origin O_B at the tilt-axis intersection (OMAV paper section 2.2);
every vector here is expressed in B. Units: SI (m, N, N m, rad, rad/s).

Geometry (OMAV paper sections 2, 3.3 and A.5)
--------------------------------------------
``n`` arms, arm i at spacing angle gamma_i about z_B and inclination beta_i. The arm frame is
R_BA_i = Rz(gamma_i) Ry(-beta_i): its x axis is the arm (and tilt) axis, pointing from O_B to the rotor
group at distance l; at tilt alpha_i = 0 the rotors thrust along its z axis. Tilting by alpha_i about the
arm axis turns the thrust axis into

    n_i(alpha_i) = R_BA_i Rx(alpha_i) e_z = sin(alpha_i) * lat_i + cos(alpha_i) * z_A_i,  lat_i = -y_A_i.

Each arm carries ``k`` coaxial rotors (the OMAV: k = 2, upper rotors 1..n, lower rotors n+1..2n).
Rotor j produces thrust f_j = c_f w_j^2 along n and a drag torque -s_j c_d f_j n about it, where the spin
sign s_j = +1 means the rotor turns positively about its thrust axis. Its force acts on the arm axis at
l x_A (an axial offset of the rotor along n changes no moment, since the force is along n).

With these conventions the per-rotor static allocation matrix below reproduces eq. (57) of the paper
entry by entry (eq. (57) writes s_j once where it means s_i; tested in test/test_vehicle.py).

Matrices
--------
- ``A_rotor`` (6 x 2kn): static allocation over the lateral/vertical components of each rotor's squared
  speed, [sin(alpha) Omega_j, cos(alpha) Omega_j] (eqs. 8-9, 32, 57 with one column pair per rotor).
- ``A`` (6 x 2n): the same per rotor group, for the k rotors of a group commanded equally
  (eqs. 8, 15, 57 with n = 6 groups). For the OMAV the counter-rotating pair cancels its drag torques.
- ``A_alpha(alpha)`` (6 x kn): the instantaneous allocation, w = A_alpha Omega (eq. 7).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tiltrotor_ros.core.battery import Battery
from tiltrotor_ros.core.motor import Motor
from tiltrotor_ros.runtime.errors import NonFiniteError, ShapeError

_EPS_RANK = np.finfo(float).eps      # a singular value below eps max(shape) s_max counts as zero (condition_of)

__all__ = ["Vehicle", "battery_of", "check_vector", "cross", "motor_of", "rot_x", "rot_y", "rot_z", "skew"]

#: the states of charge of vehicle.battery.cell_voltage_curve
SOC_POINTS = tuple(i / 10.0 for i in range(11))


def motor_of(v) -> Motor:
    """The rotors' motor of a vehicle section (``v["motor.velocity_constant"]`` etc., :data:`SCHEMA` keys without
    "vehicle."): its load torque is the propeller's drag c_d c_f w^2."""
    return Motor(velocity_constant=v["motor.velocity_constant"], resistance=v["motor.winding_resistance"],
                 friction_torque=v["motor.friction_torque"], viscous_damping=v["motor.viscous_damping"],
                 inertia=v["motor.rotating_inertia"],
                 drag_coefficient=v["rotor_drag_coefficient"] * v["rotor_thrust_coefficient"])


def battery_of(v) -> Battery:
    """The battery of a vehicle section (keys as :func:`motor_of`)."""
    return Battery(cells=v["battery.cells"], packs=v["battery.packs"], capacity=v["battery.capacity"],
                   resistance=v["battery.internal_resistance"], ocv_soc=SOC_POINTS,
                   ocv_cell=tuple(v["battery.cell_voltage_curve"]), cutoff_cell=v["battery.cutoff_cell_voltage"])


def check_vector(x, size: int, name: str) -> np.ndarray:
    """``x`` as a float64 vector of length ``size``; ShapeError / NonFiniteError naming ``name`` otherwise."""
    a = np.asarray(x, dtype=float)
    if a.shape != (size,):
        raise ShapeError(f"{name} must have shape ({size},), got shape {a.shape}")
    # NaN and Inf carry through a sum, so a finite sum means finite entries (one call instead of two; a
    # sum that overflows falls through to the exact test)
    if not math.isfinite(a.sum()) and not np.all(np.isfinite(a)):
        raise NonFiniteError(f"{name} contains NaN or Inf at index {int(np.flatnonzero(~np.isfinite(a))[0])}")
    return a


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two 3-vectors (float64 arrays or sequences): the products and differences np.cross computes, in the same
    order (so the same bits), without its axis handling, which costs it ~30 us a call here."""
    a0, a1, a2 = a.tolist() if isinstance(a, np.ndarray) else map(float, a)
    b0, b1, b2 = b.tolist() if isinstance(b, np.ndarray) else map(float, b)
    return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row by row a x b of two (N, 3) arrays, with np.cross's products and differences in its order (the same
    bits), at a fraction of its cost (~25 us a call here for 12 rows)."""
    return np.column_stack((a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))


def rot_x(a: float) -> np.ndarray:
    """Rotation matrix (3, 3) about x by ``a`` rad."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    """Rotation matrix (3, 3) about y by ``a`` rad."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    """Rotation matrix (3, 3) about z by ``a`` rad."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def skew(v) -> np.ndarray:
    """[v]x: skew(v) @ u == np.cross(v, u)."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


@dataclass(frozen=True)
class Vehicle:
    """A tiltrotor with ``n`` tilting arms of ``rotors_per_arm`` coaxial rotors each.

    Angles in rad; ``spin`` has one entry (+1/-1) per rotor, rotors ordered by layer: rotor j sits on
    arm ``j % n`` (OMAV: 1..6 upper, 7..12 lower).
    """

    mass: float                     # kg
    inertia: np.ndarray             # (3,) principal moments, kg m^2
    arm_length: float               # m
    arm_angles: np.ndarray          # (n,) gamma_i, rad
    arm_inclinations: np.ndarray    # (n,) beta_i, rad
    c_f: float                      # N s^2 / rad^2
    c_d: float                      # m
    spin: np.ndarray                # (k n,) +-1
    w_min: float                    # rad/s
    w_max: float                    # rad/s
    gravity: float = 9.81           # m/s^2
    com_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))  # m, body frame
    rotors_per_arm: int = 2
    motor: Motor | None = None      # each rotor's motor with its propeller (electrical power; None: not modelled)
    battery: Battery | None = None  # the supply of all motors (None: not modelled)
    rotor_time_constant: float = 0.0   # s: first-order lag of a rotor's speed to its command (0: ideal)
    tilt_time_constant: float = 0.0    # s: tau_alpha of a tilt servo (eq. 10; 0: not modelled)
    tilt_rate_max: float = math.inf    # rad/s: a tilt servo's rate limit
    tilt_group_mass: float = 0.0       # kg: one tilting rotor group (part of ``mass``)
    tilt_group_inertia: np.ndarray = field(default_factory=lambda: np.zeros(3))  # kg m^2: one group's principal
    #                                    inertia about its centre, arm frame (x = the tilt axis)
    rotor_axial_offset: float = 0.0    # m: the upper (+) and lower (-) rotor from the arm tip along the rotor axis

    def __post_init__(self):
        n = np.asarray(self.arm_angles).size
        if n < 1:
            raise ShapeError("a vehicle needs at least one arm (arm_angles is empty)")
        if int(self.rotors_per_arm) < 1:
            raise ShapeError(f"rotors_per_arm must be >= 1, got {self.rotors_per_arm}")
        k = int(self.rotors_per_arm)
        put = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731 (frozen dataclass)
        put("rotors_per_arm", k)
        put("arm_angles", check_vector(self.arm_angles, n, "arm_angles"))
        put("arm_inclinations", check_vector(self.arm_inclinations, n, "arm_inclinations"))
        put("inertia", check_vector(self.inertia, 3, "inertia"))
        put("com_offset", check_vector(self.com_offset, 3, "com_offset"))
        put("tilt_group_inertia", check_vector(self.tilt_group_inertia, 3, "tilt_group_inertia"))
        for name in ("rotor_time_constant", "tilt_time_constant", "tilt_rate_max", "tilt_group_mass",
                     "rotor_axial_offset"):
            v = float(getattr(self, name))
            if math.isnan(v) or v < 0.0:
                raise ValueError(f"{name} must be a non-negative number, got {v}")
            put(name, v)
        spin = check_vector(self.spin, k * n, "spin")
        if not np.all(np.abs(spin) == 1.0):
            raise ValueError(f"spin entries must be +1 or -1, got {spin.tolist()}")
        put("spin", spin)
        for name in ("mass", "arm_length", "c_f", "w_max"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v <= 0.0:
                raise ValueError(f"{name} must be a positive finite number, got {v}")
            put(name, v)
        for name in ("c_d", "w_min", "gravity"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v < 0.0:
                raise ValueError(f"{name} must be a non-negative finite number, got {v}")
            put(name, v)
        if self.w_min >= self.w_max:
            raise ValueError(f"w_min ({self.w_min}) must be below w_max ({self.w_max})")
        # Geometry and the static matrices never change: compute them once.
        frames = np.stack([rot_z(g) @ rot_y(-b) for g, b in zip(self.arm_angles, self.arm_inclinations)])
        put("arm_frames", frames)                                   # (n, 3, 3), columns x_A, y_A, z_A
        put("arm_rotor", np.arange(k * n) % n)                      # arm index of each rotor
        put("A_rotor", self._static_rotor_matrix())
        A_group = self.A_rotor.reshape(6, k, n, 2).sum(axis=1) / k  # equal speeds within a group
        put("A", A_group.reshape(6, 2 * n))
        put("_A_pinv", np.linalg.pinv(self.A))
        # the same matrices split for the per-tick formulas (contiguous: the allocator uses them every tick)
        put("_A_lat", np.ascontiguousarray(self.A_rotor[:, 0::2]))
        put("_A_ver", np.ascontiguousarray(self.A_rotor[:, 1::2]))
        put("_rotor_lat", -frames[self.arm_rotor, :, 1])           # (kn, 3) thrust axis at alpha = pi/2
        put("_rotor_up", frames[self.arm_rotor, :, 2].copy())      # (kn, 3) thrust axis at alpha = 0

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_params(cls, params) -> "Vehicle":
        """The OMAV of a validated :class:`~tiltrotor_ros.core.params.Params` (section ``vehicle``)."""
        return cls.from_section(params.section("vehicle"))

    @classmethod
    def from_section(cls, v) -> "Vehicle":
        """The OMAV of a vehicle section: its keys without "vehicle." (``v["mass"]``, ``v["battery.cells"]``)."""
        return cls(
            mass=v["mass"], inertia=v["inertia"], arm_length=v["arm_length"],
            arm_angles=np.deg2rad(v["arm_angles_deg"]), arm_inclinations=np.deg2rad(v["arm_inclination_deg"]),
            c_f=v["rotor_thrust_coefficient"], c_d=v["rotor_drag_coefficient"], spin=v["rotor_spin"],
            w_min=v["rotor_speed_min"], w_max=v["rotor_speed_max"], gravity=v["gravity"],
            com_offset=v["com_offset"], rotors_per_arm=2, motor=motor_of(v), battery=battery_of(v),
            rotor_time_constant=v["rotor_time_constant"], tilt_time_constant=v["tilt_time_constant"],
            tilt_rate_max=v["tilt_rate_max"], tilt_group_mass=v["tilt_group_mass"],
            tilt_group_inertia=v["tilt_group_inertia"], rotor_axial_offset=v["rotor_axial_offset"])

    # ------------------------------------------------------------------ sizes and geometry
    @property
    def n_arms(self) -> int:
        """Number of tilting arms n."""
        return self.arm_angles.size

    @property
    def n_rotors(self) -> int:
        """Number of rotors k n."""
        return self.spin.size

    @property
    def weight(self) -> float:
        """m g, N."""
        return self.mass * self.gravity

    def arm_axes(self) -> np.ndarray:
        """(n, 3) unit tilt axes x_A of the arms."""
        return self.arm_frames[:, :, 0].copy()

    def rotor_group_positions(self) -> np.ndarray:
        """(n, 3) positions l x_A of the rotor groups (on the tilt axes, which pass through O_B), m."""
        return self.arm_length * self.arm_frames[:, :, 0]

    def thrust_axes(self, alpha) -> np.ndarray:
        """(kn, 3) unit thrust axes n_j of the rotors at tilt angles ``alpha`` (n,), rad."""
        alpha = check_vector(alpha, self.n_arms, "alpha")
        return self._thrust_axes(*self.rotor_trig(alpha))

    def rotor_trig(self, alpha):
        """(sin, cos) of each rotor's tilt, (kn,) each, for tilts ``alpha`` (n,) already checked: the per-tick
        callers (the allocator) compute them once and pass them to the *_trig methods."""
        a = alpha.take(self.arm_rotor)
        return np.sin(a), np.cos(a)

    def _thrust_axes(self, s, c) -> np.ndarray:
        return s[:, None] * self._rotor_lat + c[:, None] * self._rotor_up

    def _static_rotor_matrix(self) -> np.ndarray:
        k, n = self.rotors_per_arm, self.n_arms
        A = np.empty((6, 2 * k * n))
        pos = self.rotor_group_positions()
        for j in range(k * n):
            i = j % n
            lat = -self.arm_frames[i, :, 1]
            up = self.arm_frames[i, :, 2]
            for c, d in enumerate((lat, up)):
                A[:3, 2 * j + c] = self.c_f * d
                A[3:, 2 * j + c] = self.c_f * (np.cross(pos[i], d) - self.spin[j] * self.c_d * d)
        return A

    # ------------------------------------------------------------------ allocation
    def A_alpha(self, alpha) -> np.ndarray:
        """Instantaneous allocation matrix (6, kn) at tilt angles ``alpha`` (n,) rad: w = A_alpha @ w**2."""
        return self.A_alpha_trig(*self.rotor_trig(check_vector(alpha, self.n_arms, "alpha")))

    def A_alpha_trig(self, s, c) -> np.ndarray:
        """:meth:`A_alpha` from the rotors' (sin, cos) of :meth:`rotor_trig`."""
        return self._A_lat * s + self._A_ver * c

    def wrench(self, omega, alpha) -> np.ndarray:
        """Body wrench [f (N); tau (N m)] about O_B of rotor speeds ``omega`` (kn,) rad/s at tilts ``alpha``."""
        omega = check_vector(omega, self.n_rotors, "omega")
        return self.A_alpha(alpha) @ (omega * omega)

    def allocate(self, wrench):
        """Pseudo-inverse allocation (eq. 15): rotor speeds and tilt angles producing ``wrench`` (6,).

        Omega_tilde = A^+ w over the rotor groups; each group's tilt is atan2(lateral, vertical) in
        (-pi, pi] and its squared speed |(lateral, vertical)| is shared equally by its k rotors.
        Returns (omega (kn,) rad/s, alpha (n,) rad). The speeds are not clamped (the wrench is then
        reproduced exactly); compare against w_min/w_max with :meth:`within_limits`.
        """
        return self._allocate(check_vector(wrench, 6, "wrench"))

    def _allocate(self, w):
        u = (self._A_pinv @ w).reshape(self.n_arms, 2)
        return self._group_speeds(u), np.arctan2(u[:, 0], u[:, 1])

    def allocate_speeds(self, wrenches) -> np.ndarray:
        """The rotor speeds of :meth:`allocate` for many wrenches at once: (N, 6) -> (N, kn) rad/s."""
        u = (np.asarray(wrenches, dtype=float) @ self._A_pinv.T).reshape(-1, self.n_arms, 2)
        return self._group_speeds(u)

    def _group_speeds(self, u) -> np.ndarray:
        """Rotor speeds (..., kn) rad/s of group vectors u (..., n, 2) = (lateral, vertical), rad^2/s^2:
        each group's |u| is shared equally by its k rotors."""
        return np.sqrt(np.hypot(u[..., 0], u[..., 1]) / self.rotors_per_arm)[..., self.arm_rotor]

    def hover(self, R_WB=None):
        """(omega, alpha) of the pseudo-inverse allocation that cancels gravity at attitude R_WB (3x3)."""
        R = np.eye(3) if R_WB is None else np.asarray(R_WB, dtype=float)
        if R.shape != (3, 3):
            raise ShapeError(f"R_WB must have shape (3, 3), got {R.shape}")
        f = R.T @ np.array([0.0, 0.0, self.weight])
        return self.allocate(np.concatenate([f, np.zeros(3)]))

    def hover_speed(self) -> float:
        """The equal rotor speed that holds the level vehicle with every rotor thrusting up: n c_f w^2 = m g, rad/s
        (the OMAV's hover at alpha = 0)."""
        return math.sqrt(self.weight / (self.n_rotors * self.c_f))

    def hover_power(self) -> float:
        """Electrical power of all motors at :meth:`hover_speed`, W (core/motor.py; ValueError without a motor)."""
        if self.motor is None:
            raise ValueError("this vehicle has no motor model: give Vehicle(motor=...)")
        return self.n_rotors * float(self.motor.steady_power(self.hover_speed()))

    def within_limits(self, omega) -> bool:
        """Whether every rotor speed of ``omega`` (kn,) rad/s is within [w_min, w_max]; ShapeError / NonFiniteError for
        a bad ``omega``."""
        omega = check_vector(omega, self.n_rotors, "omega")
        return bool(np.all(omega >= self.w_min) and np.all(omega <= self.w_max))

    # ------------------------------------------------------------------ metrics
    def condition_number(self, alpha) -> float:
        """kappa(A_alpha) = sigma_max / sigma_min (eq. 37); inf when A_alpha has lost rank."""
        return self.condition_of(self.A_alpha(alpha))

    def condition_of(self, A_alpha) -> float:
        """:meth:`condition_number` of a matrix A_alpha already built."""
        s = np.linalg.svd(A_alpha, compute_uv=False)
        if s[-1] <= s[0] * _EPS_RANK * max(self.A_rotor.shape):
            return float("inf")
        return float(s[0] / s[-1])

    def force_efficiency(self, omega, alpha) -> float:
        """Force efficiency index eta_f = |B f| / sum_i |B f_ri| (eq. 11), f_ri the force of rotor group i.

        0 when no rotor thrusts. In [0, 1]; 1 means every group thrusts along the resulting force.
        """
        omega = check_vector(omega, self.n_rotors, "omega")
        return self.force_efficiency_trig(omega, *self.rotor_trig(check_vector(alpha, self.n_arms, "alpha")))

    def force_efficiency_trig(self, omega, s, c) -> float:
        """:meth:`force_efficiency` from the rotors' (sin, cos) of :meth:`rotor_trig`."""
        f_rotor = self.c_f * (omega * omega)[:, None] * self._thrust_axes(s, c)
        # the sum over each group's rotors (rotor j is on arm j mod n)
        f_group = f_rotor.reshape(self.rotors_per_arm, self.n_arms, 3).sum(axis=0)
        total = np.linalg.norm(f_group, axis=1).sum()
        if total == 0.0:
            return 0.0
        return float(np.linalg.norm(f_group.sum(axis=0)) / total)
