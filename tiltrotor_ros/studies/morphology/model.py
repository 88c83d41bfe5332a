"""Morphology analysis of multirotors with tilting or fixed rotor groups (OMAV paper section 3, appendix A.1).

Pure numpy/scipy (no rclpy). Frames and units as in core/vehicle.py: body frame B (FLU), SI units.

Geometry: ``n`` arms of length L at gamma_i = 2 pi (i - 1) / n (the morphology tool's convention; the
OMAV of section 5 starts at pi/6: a rotation about z_B, which changes no min/max/volume), each turned by
theta_i about z_B and inclined by beta_i (R_BA_i = Rz(gamma_i + theta_i) Ry(-beta_i), the Vehicle class's
convention; the tool writes Ry(+beta): the alternating patterns of the paper are symmetric in that sign).
A tiltrotor group (one thruster per arm, as the paper's comparison assumes) tilts about its arm axis:
its force is any vector in span{-y_A, z_A} of magnitude in [c_f w_min^2, c_f w_max^2]; its drag moment is
-s_i c_d times its force (alternating spin s_i). A fixed rotor thrusts along a fixed axis, with
f in [0, f_max] (unidirectional) or [-f_max, f_max] (bidirectional propellers).

Envelopes (section 3.1.1), the paper's convention: for a direction d, the pseudo-inverse (minimum-norm)
actuator command of the wrench [s d; 0] (force envelope, no torque) or [f_hover; s d] (torque envelope
with a static hover force) is scaled up to the largest s for which every group stays within its limits.
This is exact in closed form (each group's force is affine in s), so no line search is needed. It is
an inner bound of the full reachable set, which any command within the limits could reach; for a
tiltrotor the full set is also computed (``reachable_force``, a convex problem solved through its dual).
Directions: the tool's cube grid (step 0.1: 7490 unit directions), or any (N, 3) array. Volume: the
star-shaped polyhedron over a triangulation of the unit directions (each triangle to the origin).

Mass and inertia (appendix A.1, eqs. 38-41) with three corrections of the printed equations, each
checked against textbook formulas in the tests: the tube's axial moment is m_t (r_1^2 + r_2^2) / 2
(eq. 39b prints r_c), the parallel-axis term is m (|p|^2 I - p p^T) (eqs. 40c-d omit the brackets), and
the arm rotation uses Ry (eq. 40e prints Rx, about the arm axis itself, which would do nothing).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tiltrotor_ros.core.vehicle import check_vector, rot_y, rot_z
from tiltrotor_ros.runtime.errors import NonFiniteError, ShapeError

__all__ = ["MassModel", "Morphology", "FixedRotorDesign", "directions", "volume", "metrics"]


# ---------------------------------------------------------------------------------------------- directions
def directions(step: float = 0.1) -> np.ndarray:
    """Unit directions of the cube grid {-1, -1 + step, ..., 1}^3 without the origin, normalised and
    de-duplicated (rounded to 1e-5): 7490 directions at step 0.1, 578 at 0.25, 98 at 0.5."""
    k = int(round(2.0 / step))
    if k < 1 or not np.isclose(k * step, 2.0):
        raise ValueError(f"direction grid step must divide 2 (e.g. 0.1, 0.25, 0.5), got {step}")
    g = np.linspace(-1.0, 1.0, k + 1)
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    pts = pts[np.linalg.norm(pts, axis=1) > 1e-12]
    u = np.round(pts / np.linalg.norm(pts, axis=1, keepdims=True), 5)
    u = np.unique(u, axis=0)
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def volume(dirs: np.ndarray, radii: np.ndarray) -> float:
    """Volume of the star-shaped set with boundary points radii * dirs: the triangles of the unit
    directions' convex hull (a triangulation of the sphere), each closed by the origin."""
    from scipy.spatial import ConvexHull

    dirs, radii = np.asarray(dirs, float), np.asarray(radii, float)
    tri = ConvexHull(dirs).simplices
    p = dirs * radii[:, None]
    return float(np.abs(np.einsum("ij,ij->i", p[tri[:, 0]], np.cross(p[tri[:, 1]], p[tri[:, 2]]))).sum() / 6.0)


def _radius_affine(xh: np.ndarray, xd: np.ndarray, f_lo: float, f_hi: float) -> np.ndarray:
    """Largest s >= 0 with f_lo <= |xh_i + s xd_i| <= f_hi for every group i (groups of 2 components).

    xh, xd: (N, n, 2). 0 where even s = 0 violates a limit (the base wrench itself is out of reach).
    The lower bound (w_min > 0) is applied by requiring it at the returned s (pinv commands grow with s).
    """
    a = np.einsum("gik,gik->gi", xd, xd)
    b = np.einsum("gik,gik->gi", xh, xd)
    c = np.einsum("gik,gik->gi", xh, xh) - f_hi ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = np.maximum(b * b - a * c, 0.0)
        s = np.where(a > 1e-300, (-b + np.sqrt(disc)) / a, np.inf)
    s = np.where(c > 1e-9 * f_hi ** 2, 0.0, s).min(axis=1)
    if f_lo > 0:
        mag = np.linalg.norm(xh + s[:, None, None] * xd, axis=2)
        s = np.where((mag >= f_lo * (1 - 1e-9)).all(axis=1), s, 0.0)
    return s


def _radius_interval(xh: np.ndarray, xd: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Largest s >= 0 with lo <= xh_j + s xd_j <= hi for every rotor j (fixed rotors). xh, xd: (N, m)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(xd > 1e-12, (hi - xh) / xd, np.where(xd < -1e-12, (lo - xh) / xd, np.inf))
    ok = ((xh >= lo - 1e-9 * hi) & (xh <= hi * (1 + 1e-9))).all(axis=1)
    return np.where(ok, np.maximum(up.min(axis=1), 0.0), 0.0)


def _reproduced(A: np.ndarray, P: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Which wrenches (rows of W) the pseudo-inverse command reproduces (W in the range of A)."""
    res = W @ (A @ P).T - W
    return np.linalg.norm(res, axis=1) <= 1e-9 * (1.0 + np.linalg.norm(W, axis=1))


# ---------------------------------------------------------------------------------------------- mass model
@dataclass(frozen=True)
class MassModel:
    """Appendix A.1: constant core, tilt actuation per arm, rotor groups, arm tubes (kg, m)."""

    core_mass: float = 1.6            # m_c,const
    actuation_mass: float = 0.1       # m_a per tilting arm (0 for fixed rotors)
    rotor_group_mass: float = 0.25    # m_r
    tube_mass_per_length: float = 0.1  # m_t,norm, kg/m
    core_radius: float = 0.05         # r_c
    core_height: float = 0.02         # h_c
    tube_radius_inner: float = 0.0075  # r_1
    tube_radius_outer: float = 0.008   # r_2
    rotor_radius: float = 0.03        # r_r
    rotor_height: float = 0.065       # h_r

    def __post_init__(self):
        for k, v in self.__dict__.items():
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"mass model: {k} must be a non-negative finite number, got {v}")

    def mass(self, n: int, arm_length: float, tilting=True) -> float:
        """Total mass, eqs. (38a-c), kg."""
        core = self.core_mass + (n * self.actuation_mass if tilting else 0.0)
        return core + n * (self.rotor_group_mass + self.tube_mass_per_length * arm_length)

    def inertia(self, arm_rotations: np.ndarray, arm_length: float, tilting=True) -> np.ndarray:
        """Inertia about O_B in B (3x3), eqs. (39)-(41); ``arm_rotations`` (n, 3, 3) are R_BA_i."""
        n = len(arm_rotations)
        L = arm_length
        mc = self.core_mass + (n * self.actuation_mass if tilting else 0.0)
        mt, mr = self.tube_mass_per_length * L, self.rotor_group_mass
        rc, hc, r1, r2 = self.core_radius, self.core_height, self.tube_radius_inner, self.tube_radius_outer
        rr, hr = self.rotor_radius, self.rotor_height
        Jc = np.diag([mc * (3 * rc ** 2 + hc ** 2) / 12, mc * (3 * rc ** 2 + hc ** 2) / 12, mc * rc ** 2 / 2])
        t_lat = mt * (3 * (r1 ** 2 + r2 ** 2) + L ** 2) / 12
        Jt = np.diag([mt * (r1 ** 2 + r2 ** 2) / 2, t_lat, t_lat])
        r_ax = mr * (3 * rr ** 2 + hr ** 2) / 12
        r_avg = 0.5 * (r_ax + mr * rr ** 2 / 2)      # y and z averaged: independent of the tilt
        Jr = np.diag([r_ax, r_avg, r_avg])

        def shift(J, m, p):
            return J + m * (np.dot(p, p) * np.eye(3) - np.outer(p, p))

        arm = shift(Jt, mt, np.array([L / 2, 0, 0])) + shift(Jr, mr, np.array([L, 0, 0]))
        return Jc + sum(R @ arm @ R.T for R in arm_rotations)


# ---------------------------------------------------------------------------------------------- designs
class _Envelopes:
    """The envelopes of a design with ``allocation(R0)`` (6 x m) and ``_radius(xh, xd)``: the largest
    s >= 0 for which the actuator command xh + s xd (rows: directions) is within the limits."""

    def _envelope(self, base, W, R0):
        A = self.allocation(R0)
        P = np.linalg.pinv(A)
        r = self._radius(base @ P.T, W @ P.T)
        return np.where(_reproduced(A, P, W) & _reproduced(A, P, base), r, 0.0)

    def force_envelope(self, dirs, R0=None) -> np.ndarray:
        """Radius (N) of the zero-torque force envelope along each direction (the paper's pseudo-inverse
        convention); 0 along directions the allocation cannot produce at all (outside the range of A)."""
        d = np.asarray(dirs, float)
        return self._envelope(np.zeros((len(d), 6)), np.hstack([d, np.zeros_like(d)]), R0)

    def torque_envelope(self, dirs, hover_force, R0=None) -> np.ndarray:
        """Radius (N m) of the torque envelope with the static force ``hover_force`` (3,) N in B."""
        d = np.asarray(dirs, float)
        base = np.tile(np.concatenate([hover_force, np.zeros(3)]), (len(d), 1))
        return self._envelope(base, np.hstack([np.zeros_like(d), d]), R0)


def _check_angles(x, n, name):
    try:
        return check_vector(x, n, name)
    except ShapeError:
        raise ShapeError(f"{name} must have one entry per arm ({n}), got {np.size(x)}") from None
    except NonFiniteError:
        raise NonFiniteError(f"{name} must be finite angles (rad), got {np.asarray(x).tolist()}") from None


@dataclass(frozen=True)
class Morphology(_Envelopes):
    """A tiltrotor: ``n`` arms with one tilting rotor group each (angles rad, SI units)."""

    n: int
    arm_length: float = 0.3
    theta: np.ndarray = None          # (n,) turn of each arm about z_B, rad
    beta: np.ndarray = None           # (n,) inclination of each arm, rad
    c_f: float = 3.86e-4              # N/(rad/s)^2 per rotor group
    w_min: float = 0.0                # rad/s
    w_max: float = 250.0              # rad/s
    c_d: float = 1.5e-5 / 3.86e-4     # m: drag moment / thrust
    gravity: float = 9.81
    mass_model: MassModel = field(default_factory=MassModel)
    tilting = True

    def __post_init__(self):
        put = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen)
        if not isinstance(self.n, (int, np.integer)) or self.n < 1:
            raise ValueError(f"a morphology needs n >= 1 arms, got n = {self.n!r}")
        put("n", int(self.n))
        put("theta", _check_angles(np.zeros(self.n) if self.theta is None else self.theta, self.n, "theta"))
        put("beta", _check_angles(np.zeros(self.n) if self.beta is None else self.beta, self.n, "beta"))
        for k in ("arm_length", "c_f", "w_max", "gravity"):
            v = float(getattr(self, k))
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"{k} must be a positive finite number, got {v}")
            put(k, v)
        for k in ("w_min", "c_d"):
            v = float(getattr(self, k))
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"{k} must be a non-negative finite number, got {v}")
            put(k, v)
        if self.w_min > self.w_max:
            raise ValueError(f"rotor limits: w_min ({self.w_min} rad/s) must not exceed w_max ({self.w_max} rad/s)")

    # geometry ----------------------------------------------------------------------------------
    @property
    def gamma(self) -> np.ndarray:
        """(n,) arm angles gamma_i = 2 pi (i - 1) / n about z_B, rad."""
        return 2 * np.pi * np.arange(self.n) / self.n

    def arm_rotations(self) -> np.ndarray:
        """(n, 3, 3) R_BA_i = Rz(gamma_i + theta_i) Ry(-beta_i)."""
        return np.stack([rot_z(g + t) @ rot_y(-b) for g, t, b in zip(self.gamma, self.theta, self.beta)])

    @property
    def spin(self) -> np.ndarray:
        """(n,) spin s_i of each group: -1 on arms 1, 3, 5, ..., +1 on arms 2, 4, 6, ..."""
        return np.where(np.arange(self.n) % 2 == 0, -1.0, 1.0)

    @property
    def f_max(self) -> float:
        """Largest force of one rotor group, N."""
        return self.c_f * self.w_max ** 2

    @property
    def f_min(self) -> float:
        """Smallest force of one rotor group, N."""
        return self.c_f * self.w_min ** 2

    @property
    def mass(self) -> float:
        """Total mass, kg (the mass model, eqs. 38a-c)."""
        return self.mass_model.mass(self.n, self.arm_length, tilting=True)

    @property
    def inertia(self) -> np.ndarray:
        """Inertia about O_B in B (3, 3), kg m^2 (the mass model, eqs. 39-41)."""
        return self.mass_model.inertia(self.arm_rotations(), self.arm_length, tilting=True)

    def allocation(self, R0=None) -> np.ndarray:
        """(6, 2n) static allocation over each group's (lateral, vertical) force in N: wrench = A x.
        ``R0`` (3x3) rotates the whole vehicle (the body axes in which the metrics are expressed)."""
        A = np.empty((6, 2 * self.n))
        R0 = np.eye(3) if R0 is None else np.asarray(R0, float)
        for i, R in enumerate(self.arm_rotations()):
            R = R0 @ R
            p = self.arm_length * R[:, 0]
            for c, d in enumerate((-R[:, 1], R[:, 2])):
                A[:3, 2 * i + c] = d
                A[3:, 2 * i + c] = np.cross(p, d) - self.spin[i] * self.c_d * d
        return A

    def vertex_command(self, A, wrench):
        """Tilt angles (n,) rad and group forces (n,) N of the pseudo-inverse command of ``wrench``."""
        x = (np.linalg.pinv(A) @ wrench).reshape(self.n, 2)
        return np.arctan2(x[:, 0], x[:, 1]), np.hypot(x[:, 0], x[:, 1])

    # envelopes ----------------------------------------------------------------------------------
    def _split(self, P, W):
        return (P @ W.T).T.reshape(len(W), self.n, 2)

    def _radius(self, xh, xd):
        return _radius_affine(xh.reshape(len(xh), self.n, 2), xd.reshape(len(xd), self.n, 2), self.f_min, self.f_max)

    def eta_f_hover(self, dirs, R0=None) -> np.ndarray:
        """Force efficiency index (eq. 11) of the pinv hover command along each direction (0 where the
        force cannot be produced)."""
        A = self.allocation(R0)
        P = np.linalg.pinv(A)
        d = np.asarray(dirs, float)
        W = np.hstack([d, np.zeros_like(d)])
        x = self._split(P, W)
        return np.where(_reproduced(A, P, W), 1.0 / np.maximum(np.linalg.norm(x, axis=2).sum(axis=1), 1e-300), 0.0)

    def eta_tau(self, dirs, radii, R0=None) -> np.ndarray:
        """Torque efficiency index (eq. 12) at the torque envelope without hover force: |tau| over
        L times the sum of group forces, at each envelope point."""
        P = np.linalg.pinv(self.allocation(R0))
        d = np.asarray(dirs, float)
        x = self._split(P, np.hstack([np.zeros_like(d), d * np.asarray(radii)[:, None]]))
        total = np.linalg.norm(x, axis=2).sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(total > 0, np.asarray(radii) / (self.arm_length * total), 0.0)

    def reachable_force(self, dirs, R0=None) -> np.ndarray:
        """Radius (N) of the full zero-torque force set {f: (f, 0) = A x, |x_i| <= f_max} along each
        direction (w_min = 0), from the dual: min over mu with mu . (d, 0) = 1 of f_max sum_i |A_i^T mu|."""
        from scipy.optimize import minimize

        A = self.allocation(R0)
        blocks = [A[:, 2 * i:2 * i + 2] for i in range(self.n)]
        out = np.empty(len(dirs))
        for k, d in enumerate(np.asarray(dirs, float)):
            e = np.concatenate([d, np.zeros(3)])
            Q = np.linalg.svd(np.eye(6) - np.outer(e, e))[0][:, :5]     # basis of the plane mu . e = 0

            def h(z, e=e, Q=Q):
                mu = e + Q @ z
                return self.f_max * sum(np.sqrt(np.sum((B.T @ mu) ** 2) + 1e-18) for B in blocks)

            out[k] = minimize(h, np.zeros(5), method="BFGS", options={"gtol": 1e-9}).fun
        return out


@dataclass(frozen=True)
class FixedRotorDesign(_Envelopes):
    """Fixed rotors (no tilt): positions p_j (m) and unit thrust axes u_j in B, thrust in [0, f_max]
    (unidirectional) or [-f_max, f_max] (bidirectional)."""

    name: str
    positions: np.ndarray
    axes: np.ndarray
    spin: np.ndarray
    f_max: float = 24.125
    bidirectional: bool = False
    c_d: float = 1.5e-5 / 3.86e-4
    arm_length: float = 0.3
    gravity: float = 9.81
    mass_model: MassModel = field(default_factory=MassModel)
    tilting = False

    @property
    def n(self) -> int:
        """Number of rotors."""
        return len(self.positions)

    @property
    def mass(self) -> float:
        """Total mass, kg (the mass model without tilt actuation, one arm per rotor)."""
        return self.mass_model.mass(self.n, self.arm_length, tilting=False)

    @property
    def inertia(self) -> np.ndarray:
        """Inertia about O_B in B (3, 3), kg m^2: the mass model with one arm of ``arm_length`` towards each rotor."""
        rots = []
        for p in np.asarray(self.positions, float):
            x = p / np.linalg.norm(p)
            rots.append(rot_z(np.arctan2(x[1], x[0])) @ rot_y(-np.arcsin(np.clip(x[2], -1, 1))))
        return self.mass_model.inertia(np.stack(rots), self.arm_length, tilting=False)

    def allocation(self, R0=None) -> np.ndarray:
        """(6, m) static allocation over the rotors' thrusts in N: wrench = A f. ``R0`` (3x3) rotates the whole vehicle
        (the body axes in which the metrics are expressed)."""
        R0 = np.eye(3) if R0 is None else np.asarray(R0, float)
        A = np.empty((6, self.n))
        for j, (p, u) in enumerate(zip(np.asarray(self.positions, float), np.asarray(self.axes, float))):
            p, u = R0 @ p, R0 @ (u / np.linalg.norm(u))
            A[:3, j] = u
            A[3:, j] = np.cross(p, u) - self.spin[j] * self.c_d * u
        return A

    def _lo(self):
        return -self.f_max if self.bidirectional else 0.0

    def _radius(self, xh, xd):
        return _radius_interval(xh, xd, self._lo(), self.f_max)

    def eta_f_hover(self, dirs, R0=None) -> np.ndarray:
        """eq. (11) of the pinv hover command; 0 where it needs a thrust the rotors cannot make."""
        A = self.allocation(R0)
        P = np.linalg.pinv(A)
        d = np.asarray(dirs, float)
        W = np.hstack([d, np.zeros_like(d)])
        x = (P @ W.T).T
        ok = _reproduced(A, P, W) & ((x >= -1e-9).all(axis=1) if not self.bidirectional else True)
        return np.where(ok, 1.0 / np.maximum(np.abs(x).sum(axis=1), 1e-300), 0.0)


# ---------------------------------------------------------------------------------------------- metrics
def metrics(design, dirs=None, R0=None, hover_mass: float | None = None) -> dict:
    """Table 2's figures of ``design`` (Morphology or FixedRotorDesign) over ``dirs`` (default step 0.1).

    The torque envelope holds a static hover force of hover_mass g (default: the design's own mass)
    along z_B; eta_f at hover is over every hover direction."""
    dirs = directions(0.1) if dirs is None else np.asarray(dirs, float)
    m = design.mass if hover_mass is None else float(hover_mass)
    rf = design.force_envelope(dirs, R0)
    rt = design.torque_envelope(dirs, np.array([0.0, 0.0, m * design.gravity]), R0)
    eta = design.eta_f_hover(dirs, R0)
    eta = eta[eta > 0]                     # over the hover directions the design can hold (fixed rotors)
    J = design.inertia
    out = {"n": design.n, "arm_length_m": design.arm_length, "directions": len(dirs),
           "f_min_N": float(rf.min()), "f_max_N": float(rf.max()), "f_mean_N": float(rf.mean()),
           "f_vol_N3": volume(dirs, rf), "tau_min_Nm": float(rt.min()), "tau_max_Nm": float(rt.max()),
           "tau_mean_Nm": float(rt.mean()), "tau_vol_Nm3": volume(dirs, rt),
           "eta_f_hover_min": float(eta.min()) if eta.size else 0.0,
           "eta_f_hover_max": float(eta.max()) if eta.size else 0.0, "hover_directions_held": int(eta.size),
           "mass_kg": design.mass, "hover_mass_kg": m, "inertia_kgm2": [float(J[0, 0]), float(J[1, 1]), float(J[2, 2])],
           "inertia_matrix_kgm2": J.tolist(), "hover_possible_everywhere": bool(rf.min() > m * design.gravity)}
    if isinstance(design, Morphology):
        out |= {"theta_deg": np.rad2deg(design.theta).tolist(), "beta_deg": np.rad2deg(design.beta).tolist(),
                "f_group_max_N": design.f_max}
        rt0 = design.torque_envelope(dirs, np.zeros(3), R0)
        out["eta_tau_mean"] = float(design.eta_tau(dirs, rt0, R0).mean())
    return out
