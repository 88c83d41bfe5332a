"""Jerk-level controllers of the OMAV (paper section 4.2-4.3, appendix A.2-A.4), pure numpy/scipy.

One interface: ``controller.update(t, state, reference) -> JerkCommand``.

Conventions (ENU world W, FLU body B, gravity g_W = (0, 0, -g)):
  m a_W = R f_B + m g_W                      (f_B: actuation force, body frame)
  J psi + omega x J omega = tau_B - r_com x f_B   (psi = d omega_B / dt, body components)

Error vector (eq. 21), e in R^24: e_p = p - p_d, its integral, e_v = v - v_d, e_a = a - a_d (world);
e_R = 1/2 (R_d^T R - R^T R_d)^vee, its integral, e_omega = omega - R^T omega_d,
e_psi = psi + omega x (R^T omega_d) - R^T psi_d (body; the expression whose derivative appendix A.2
expands, and exactly d e_omega / dt). With the feedback linearisation below the error dynamics are
those of eqs. (22) with (24) (d e_a/dt = u1, d e_psi/dt = u2, everything else exact but d e_R/dt =
A_R(R, R_d) e_omega ~ e_omega, linearised at e_R = 0): the 24-state model of eq. (44). The matrix of
eq. (44) as printed has rows 6 and 7 shifted (it would make d e_Ri/dt = e_psi); eqs. (22f, 22g) are
used: d e_Ri/dt = e_R, d e_omega/dt = e_psi.

Feedback linearisation, derived here from the rigid-body model (eqs. 17-19 and 23/43 in the paper's
frame conventions):
  linear:  j_cmd = j_d + u1 (world jerk); B(j) = R^T j_cmd;
           d f_B/dt = m R^T j_cmd - omega x f_B, with f_B = m R^T (a - g_W).
  angular: d psi/dt = u2 - psi x w_d + omega x (omega x w_d) - 2 omega x p_d + R^T zeta_d,
           w_d = R^T omega_d, p_d = R^T psi_d;  B(zeta) = d psi/dt + omega x psi (eq. 20);
           d tau_B/dt = J d psi/dt + psi x J omega + omega x J psi + r_com x d f_B/dt.
(d f_B/dt and d tau_B/dt are the derivatives of the body-frame components: what the differential
allocation, d/dt (A Omega_tilde), must produce. Eq. (33) as printed is not dimensionally consistent and
is not used.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_are

from tiltrotor_ros.core import compiled_kernels, shaped
from tiltrotor_ros.core.vehicle import check_vector, cross
from tiltrotor_ros.runtime.errors import NonFiniteError

__all__ = ["State", "Reference", "JerkCommand", "LQRI", "PID", "lqri_model", "attitude_error"]


def vee(S: np.ndarray) -> np.ndarray:
    """The vector (3,) of a skew-symmetric matrix ``S`` (3, 3): (S[2, 1], S[0, 2], S[1, 0]), the inverse of skew."""
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def _valid(x, fields) -> bool:
    """Whether ``x``'s vector fields are float (3,) arrays and its R a float (3, 3) array, all finite: one sum
    for every entry (NaN and Inf carry through it). False sends the caller to the check that names the bad
    field (also for a sum that merely overflows)."""
    vals = [getattr(x, f) for f in fields]
    for a in vals:
        if not isinstance(a, np.ndarray) or a.shape != (3,) or a.dtype.kind != "f":
            return False
    R = x.R
    if not isinstance(R, np.ndarray) or R.shape != (3, 3) or R.dtype.kind != "f":
        return False
    return math.isfinite(np.concatenate(vals).sum() + R.sum())


def _shaped(x, fields) -> bool:
    """Whether ``x``'s vector fields are arrays of shape (3,) and its R one of (3, 3): what the compiled kernels
    take, given float64 (they refuse other types with a TypeError; the numpy methods convert or name them)."""
    return shaped((3,), *(getattr(x, f) for f in fields)) and shaped((3, 3), x.R)


def attitude_error(R: np.ndarray, R_d: np.ndarray) -> np.ndarray:
    """e_R = 1/2 (R_d^T R - R^T R_d)^vee (eq. 21), body frame."""
    return 0.5 * vee(R_d.T @ R - R.T @ R_d)


_STATE_VECTORS = ("p", "v", "a", "omega", "psi")
_REFERENCE_VECTORS = ("p", "v", "a", "j", "omega", "psi", "zeta")


@dataclass(frozen=True)
class State:
    """Vehicle state: position, velocity, acceleration (world, m, m/s, m/s^2); attitude R_WB (3x3);
    angular velocity and acceleration (body, rad/s, rad/s^2)."""

    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    R: np.ndarray
    omega: np.ndarray
    psi: np.ndarray

    def check(self, name="state"):
        """Raise ShapeError or NonFiniteError, naming the field as ``<name>.<field>``, unless every vector is a finite
        (3,) array and R a finite 3x3 matrix."""
        if _valid(self, _STATE_VECTORS):
            return
        for f in _STATE_VECTORS:
            check_vector(getattr(self, f), 3, f"{name}.{f}")
        if np.shape(self.R) != (3, 3) or not np.all(np.isfinite(self.R)):
            raise NonFiniteError(f"{name}.R must be a finite 3x3 rotation matrix")


@dataclass(frozen=True)
class Reference:
    """Full-state reference: p, v, a, j (world); R_d (3x3); omega_d, psi_d, zeta_d (world frame)."""

    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    j: np.ndarray
    R: np.ndarray
    omega: np.ndarray
    psi: np.ndarray
    zeta: np.ndarray

    @classmethod
    def hold(cls, p, R):
        """The reference that holds position ``p`` (world, m) and attitude ``R`` (3x3), every derivative zero."""
        z = np.zeros(3)
        return cls(np.asarray(p, float), z, z, z, np.asarray(R, float), z, z, z)

    def check(self, name="reference"):
        """Raise ShapeError or NonFiniteError, naming the field as ``<name>.<field>``, unless every vector is a finite
        (3,) array and R a finite 3x3 matrix."""
        if _valid(self, _REFERENCE_VECTORS):
            return
        for f in _REFERENCE_VECTORS:
            check_vector(getattr(self, f), 3, f"{name}.{f}")
        if np.shape(self.R) != (3, 3) or not np.all(np.isfinite(self.R)):
            raise NonFiniteError(f"{name}.R must be a finite 3x3 rotation matrix")


@dataclass(frozen=True)
class JerkCommand:
    """One controller tick's output (``update``): the commanded jerk and angular jerk (body), the body force and torque
    rates the differential allocation is to produce, and the error vector e (24,) of eq. (21) after the tick."""

    jerk_body: np.ndarray          # B(j), m/s^3
    angular_jerk_body: np.ndarray  # B(zeta), rad/s^3
    force_rate: np.ndarray         # d f_B / dt, N/s
    torque_rate: np.ndarray        # d tau_B / dt, N m/s
    error: np.ndarray              # the 24-state error vector after the update


def lqri_model():
    """A (24x24), B (24x6) of the linear error model (eq. 44, with eqs. 22f-g; see module doc)."""
    I, Z = np.eye(3), np.zeros((3, 3))
    blocks = [[Z] * 8 for _ in range(8)]
    # order: e_p, e_pi, e_v, e_a, e_R, e_Ri, e_w, e_psi
    blocks[0][2] = I   # d e_p = e_v
    blocks[1][0] = I   # d e_pi = e_p
    blocks[2][3] = I   # d e_v = e_a
    blocks[4][6] = I   # d e_R = e_w (linearised)
    blocks[5][4] = I   # d e_Ri = e_R
    blocks[6][7] = I   # d e_w = e_psi
    A = np.block(blocks)
    B = np.zeros((24, 6))
    B[9:12, 0:3] = I   # d e_a = u1
    B[21:24, 3:6] = I  # d e_psi = u2
    return A, B


class _Base:
    """Error bookkeeping, integrators with anti-windup, and the rigid-body jerk -> wrench-rate map.

    ``update`` runs compiled (core/kernels.py) when its inputs are float64 arrays of the right shapes and
    ``compiled`` is set; the numpy methods (``_update_numpy``, ``errors``, ``wrench_rate``) are the reference
    the kernels are tested against, and take every other input."""

    compiled = True

    def __init__(self, vehicle, integrator_limit_position: float, integrator_limit_attitude: float):
        self.m = float(vehicle.mass)
        self.J = np.diag(vehicle.inertia)
        self._J_diag = np.ascontiguousarray(vehicle.inertia, dtype=float)
        self.r_com = np.ascontiguousarray(vehicle.com_offset, dtype=float)
        self.g_W = np.array([0.0, 0.0, -vehicle.gravity])
        self.lim_p, self.lim_R = float(integrator_limit_position), float(integrator_limit_attitude)
        self.reset()
        if self.compiled:
            compiled_kernels()               # compiled (or loaded) now, not in the first tick

    def update(self, t: float, s: State, r: Reference) -> JerkCommand:
        """The jerk-level command at time ``t`` [s] for state ``s`` and reference ``r`` (integrators advanced by
        the time since the last call; compiled where the inputs are float64 arrays, numpy otherwise)."""
        if self.compiled and _shaped(s, _STATE_VECTORS) and _shaped(r, _REFERENCE_VECTORS):
            dt = 0.0 if self._t is None else max(0.0, float(t - self._t))
            try:
                out = self._update_compiled(dt, s, r)
            except TypeError:                # not float64 arrays: the numpy path converts or names them
                out = None
            if out is not None:
                e = out.error
                self._t, self.e_pi, self.e_Ri = t, e[3:6].copy(), e[15:18].copy()
                return out
        return self._update_numpy(t, s, r)       # also names a non-finite input

    def saturated(self) -> bool:
        """Whether an integrator is at its anti-windup bound (tiltrotor_ros/controllers/: the interface)."""
        return bool(np.any(np.abs(self.e_pi) >= self.lim_p) or np.any(np.abs(self.e_Ri) >= self.lim_R))

    def reset(self):
        """Zero the position and attitude integrators and forget the last call's time."""
        self.e_pi = np.zeros(3)
        self.e_Ri = np.zeros(3)
        self._t = None

    def errors(self, t, s: State, r: Reference):
        """The 24-element error vector (position [m], its integral [m s], velocity [m/s], acceleration [m/s^2],
        attitude [rad], its integral [rad s], body rate [rad/s], angular acceleration [rad/s^2]) and the step dt
        [s]; advances and clamps the integrators."""
        R = s.R
        e_p = s.p - r.p
        e_v = s.v - r.v
        e_a = s.a - r.a
        e_R = attitude_error(R, r.R)
        w_d, p_d = R.T @ r.omega, R.T @ r.psi
        e_w = s.omega - w_d
        e_psi = s.psi + cross(s.omega, w_d) - p_d
        dt = 0.0 if self._t is None else max(0.0, t - self._t)
        self._t = t
        # integrate, then clamp (anti-windup: the integral state never exceeds its bound)
        self.e_pi = (self.e_pi + e_p * dt).clip(-self.lim_p, self.lim_p)
        self.e_Ri = (self.e_Ri + e_R * dt).clip(-self.lim_R, self.lim_R)
        e = np.concatenate([e_p, self.e_pi, e_v, e_a, e_R, self.e_Ri, e_w, e_psi])
        return e, dt

    def wrench_rate(self, s: State, j_cmd_W, psi_dot):
        """From a world jerk command [m/s^3] and an angular jerk [rad/s^3]: the body-frame jerk [m/s^3], angular
        jerk [rad/s^3], force rate [N/s] and torque rate [N m/s]."""
        R = s.R
        f_B = self.m * R.T @ (s.a - self.g_W)
        f_rate = self.m * R.T @ j_cmd_W - cross(s.omega, f_B)
        Jw, Jpsi = self.J @ s.omega, self.J @ s.psi
        tau_rate = self.J @ psi_dot + cross(s.psi, Jw) + cross(s.omega, Jpsi) + cross(self.r_com, f_rate)
        zeta_B = psi_dot + cross(s.omega, s.psi)
        return R.T @ j_cmd_W, zeta_B, f_rate, tau_rate

    def _check(self, s, r):
        s.check()
        r.check()


class LQRI(_Base):
    """LQRI (section 4.2): u_bar = -K e, K = R^-1 B^T P from the CARE (eqs. 27-29), computed once."""

    def __init__(self, vehicle, q_diag, r_diag, **limits):
        super().__init__(vehicle, **limits)
        q = np.asarray(q_diag, float)
        r = np.asarray(r_diag, float)
        if q.shape != (24,) or r.shape != (6,) or np.any(q < 0) or np.any(r <= 0):
            raise ValueError("LQRI weights: Q needs 24 non-negative entries, R 6 positive ones")
        self.A, self.B = lqri_model()
        self.Q, self.Rw = np.diag(q), np.diag(r)
        try:
            self.P = solve_continuous_are(self.A, self.B, self.Q, self.Rw)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise ValueError(f"LQRI: no stabilising Riccati solution for these weights ({exc}); every error "
                             "state must be weighted directly or through the states it drives: check that "
                             "lqri.k_p_i and lqri.k_R_i are positive") from None
        self.K = np.linalg.solve(self.Rw, self.B.T @ self.P)
        eig = np.linalg.eigvals(self.A - self.B @ self.K)
        if not np.all(eig.real < 0):
            raise ValueError(f"LQRI: the closed loop A - B K is not stable (max real part {eig.real.max():.3g}); "
                             "check the weights")
        self.closed_loop_eigenvalues = eig
        self._K = np.ascontiguousarray(self.K)

    @classmethod
    def from_params(cls, vehicle, params):
        """The LQRI of a validated Params: Q from the lqri.k_* weights, in the error vector's order, R from lqri.r_f and
        lqri.r_tau, and the integrator limits controller.integrator_limit_*."""
        lq = params.section("lqri")
        q = np.concatenate([lq[k] for k in ("k_p", "k_p_i", "k_v", "k_a", "k_R", "k_R_i", "k_omega", "k_psi")])
        r = np.concatenate([lq["r_f"], lq["r_tau"]])
        return cls(vehicle, q, r, integrator_limit_position=params["controller.integrator_limit_position"],
                   integrator_limit_attitude=params["controller.integrator_limit_attitude"])

    def _update_compiled(self, dt, s, r):
        ok, jb, zb, fr, tr, e = compiled_kernels().lqri_tick(
            self._K, self.m, self._J_diag, self.r_com, self.g_W, s.p, s.v, s.a, s.R, s.omega, s.psi, r.p, r.v, r.a,
            r.j, r.R, r.omega, r.psi, r.zeta, self.e_pi, self.e_Ri, dt, self.lim_p, self.lim_R)
        return JerkCommand(jb, zb, fr, tr, e) if ok else None

    def _update_numpy(self, t: float, s: State, r: Reference) -> JerkCommand:
        self._check(s, r)
        e, _ = self.errors(t, s, r)
        u = -self.K @ e
        j_cmd = r.j + u[:3]
        R = s.R
        w_d, p_d = R.T @ r.omega, R.T @ r.psi
        psi_dot = (u[3:] - cross(s.psi, w_d) + cross(s.omega, cross(s.omega, w_d))
                   - 2.0 * cross(s.omega, p_d) + R.T @ r.zeta)
        jb, zb, fr, tr = self.wrench_rate(s, j_cmd, psi_dot)
        return JerkCommand(jb, zb, fr, tr, e)


class PID(_Base):
    """PID (section 4.3): acceleration-level PID (eq. 30) with feed-forward, differentiated to jerk
    numerically (eq. 31): j = (a_cmd(t) - a_cmd(t - dt)) / dt + k_track (a_cmd(t - dt) - a), d psi/dt
    likewise. Eq. (31) alone (k_track = 0) differentiates the command only: any part of it that
    saturation or actuator lag kept from being realised is lost for good (a 1 m step moved the vehicle
    by 0.1 m in 12 s). k_track (pid.k_track, 1/s) pulls the measured acceleration back onto the
    previous command."""

    def __init__(self, vehicle, k_p, k_p_i, k_v, k_R, k_R_i, k_omega, k_track=0.0, dt_nominal=0.01, **limits):
        super().__init__(vehicle, **limits)
        self.dt_nominal = dt_nominal
        self.k_track = float(k_track)
        self.gains = {k: np.asarray(v, float) for k, v in dict(k_p=k_p, k_p_i=k_p_i, k_v=k_v, k_R=k_R,
                                                                k_R_i=k_R_i, k_omega=k_omega).items()}
        self._gain_rows = np.ascontiguousarray(
            [np.broadcast_to(self.gains[k], 3) for k in ("k_p", "k_p_i", "k_v", "k_R", "k_R_i", "k_omega")])

    @classmethod
    def from_params(cls, vehicle, params):
        """The PID of a validated Params: the gains and k_track of its ``pid`` section, the nominal tick 1 /
        sim.control_rate (s) and the integrator limits controller.integrator_limit_*."""
        return cls(vehicle, **params.section("pid"), dt_nominal=1.0 / params["sim.control_rate"],
                   integrator_limit_position=params["controller.integrator_limit_position"],
                   integrator_limit_attitude=params["controller.integrator_limit_attitude"])

    def reset(self):
        """Clear the integrators, the last tick's time and the previous commands (the next tick differentiates from the
        measured accelerations)."""
        super().reset()
        self._prev = None

    def _update_compiled(self, dt, s, r):
        prev_a, prev_psi = (s.a, s.psi) if self._prev is None else self._prev
        ok, jb, zb, fr, tr, e, a_cmd, psi_cmd = compiled_kernels().pid_tick(
            self._gain_rows, prev_a, prev_psi, self.k_track, self.m, self._J_diag, self.r_com, self.g_W, s.p, s.v,
            s.a, s.R, s.omega, s.psi, r.p, r.v, r.a, r.R, r.omega, r.psi, self.e_pi, self.e_Ri, dt,
            dt if dt > 0.0 else float(self.dt_nominal), self.lim_p, self.lim_R)
        if not ok:
            return None
        self._prev = (a_cmd, psi_cmd)
        return JerkCommand(jb, zb, fr, tr, e)

    def _update_numpy(self, t: float, s: State, r: Reference) -> JerkCommand:
        self._check(s, r)
        e, dt = self.errors(t, s, r)
        g = self.gains
        e_p, e_pi, e_v, e_R, e_Ri, e_w = e[0:3], e[3:6], e[6:9], e[12:15], e[15:18], e[18:21]
        a_cmd = r.a - g["k_p"] * e_p - g["k_v"] * e_v - g["k_p_i"] * e_pi                    # world
        psi_cmd = s.R.T @ r.psi - g["k_R"] * e_R - g["k_omega"] * e_w - g["k_R_i"] * e_Ri   # body
        if self._prev is None:
            # start from the measured accelerations, so a first command that differs from them is
            # not lost to the differentiation
            self._prev = (s.a, s.psi)
        if dt <= 0.0:
            dt = self.dt_nominal
        k = self.k_track
        j_cmd = (a_cmd - self._prev[0]) / dt + k * (self._prev[0] - s.a)
        psi_dot = (psi_cmd - self._prev[1]) / dt + k * (self._prev[1] - s.psi)
        self._prev = (a_cmd, psi_cmd)
        jb, zb, fr, tr = self.wrench_rate(s, j_cmd, psi_dot)
        return JerkCommand(jb, zb, fr, tr, e)
