"""The FAST-Hex's regulator: PD with feed-forward at the wrench level, inverted through the allocation (no rclpy).

The FAST-Hex paper flies its vehicle closed loop with "the nonlinear controller of [13, Sect. IV-A], tailored to
system (18)" ([13]: the FAST-Hex's modelling-and-control paper by Ryll, Bicego and Franchi). That controller is
an exact inversion: the wrench that makes the rigid body (eq. 1) follow a desired linear and angular
acceleration, and the thrusts that give it, u = F(alpha, beta)^-1 wrench. This module is that law, written for
this project:

- desired acceleration a* = a_d + K_v (v_d - v) + K_p (p_d - p) (world), force f_W = m (a* + g e3);
- attitude error e_R = vee(R_d^T R - R^T R_d) / 2, rate error e_w = w - R^T w_d (body; w_d is the
  reference's angular velocity, world frame), angular acceleration w* = R^T dw_d/dt - K_R e_R - K_w e_w and
  torque tau = J w* + w x J w;
- fully actuated (rank F = 6): u = F^-1 [R^T f_W; tau], the body follows the reference's attitude;
- the conventional hexarotor (alpha = beta = 0, rank 4: every thrust along z_B): the force can only be
  along z_B, so the desired attitude is the one whose z axis is f_W / |f_W| with the reference's heading
  (the usual hierarchical law), the collective thrust is f_W . R e3 and u is the least-norm solution of the
  four rows [z force; torque].

Thrusts must lie in [c_f w_min^2, c_f w_max^2]: when the exact solution leaves that range (a thrust below 0: a
minimum-energy optimum rides that bound), the thrusts are the bounded least-squares approximation of the wrench, the
torque weighted above the force (the attitude first), not the exact solution clipped (which would turn the
vehicle). The rotor speeds are sqrt(u / c_f). Units: SI, rad."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tiltrotor_ros.core import so3
from tiltrotor_ros.core.control import vee
from tiltrotor_ros.runtime.errors import ParameterError

__all__ = ["Gains", "Regulator", "RegulatorOutput", "full_rank"]

_E3 = np.array([0.0, 0.0, 1.0])
#: a wrench no bounded thrusts make exactly is approximated with the torque rows this many times the force rows
TORQUE_WEIGHT = 100.0


def full_rank(F, rtol: float = 1e-9) -> bool:
    """Whether the allocation ``F`` (6, 6) has full rank (smallest singular value above ``rtol`` of the largest)."""
    s = np.linalg.svd(F, compute_uv=False)
    return bool(s[-1] > rtol * s[0])


@dataclass(frozen=True)
class Gains:
    """Diagonal gains: K_p 1/s^2, K_v 1/s (world axes), K_R 1/s^2, K_w 1/s (body axes)."""

    kp: np.ndarray
    kv: np.ndarray
    kR: np.ndarray
    kw: np.ndarray

    @classmethod
    def from_params(cls, params) -> "Gains":
        """The gains of parameters regulator.* (params/controller.yaml)."""
        g = params.section("regulator")
        return cls(*(np.asarray(g[k], float) for k in ("position_gain", "velocity_gain", "attitude_gain",
                                                       "rate_gain")))


@dataclass(frozen=True)
class RegulatorOutput:
    """One answer: rotor speeds (6,) rad/s, thrusts (6,) N, the wrench asked for [f; tau] (body), the attitude
    flown to (R_d), the position and attitude errors (m, rad) and whether a thrust was clipped."""

    speeds: np.ndarray
    thrusts: np.ndarray
    wrench: np.ndarray
    R_d: np.ndarray
    position_error: float
    attitude_error: float
    saturated: bool


class Regulator:
    """The law of the module docstring for a rigid body of ``mass`` (kg), principal ``inertia`` (3,) kg m^2 and
    ``gravity`` (m/s^2) whose rotors give f = c_f w^2 within [w_min, w_max] rad/s."""

    def __init__(self, mass, inertia, gravity, c_f, w_min, w_max, gains: Gains):
        self.m, self.J, self.g = float(mass), np.asarray(inertia, float), float(gravity)
        self.c_f = float(c_f)
        self.u_min, self.u_max = self.c_f * w_min ** 2, self.c_f * w_max ** 2
        if self.u_min >= self.u_max:
            raise ParameterError(f"the rotors' thrust range [{self.u_min:g}, {self.u_max:g}] N is empty")
        self.gains = gains

    def update(self, state, ref, F) -> RegulatorOutput:
        """The answer for ``state`` (core/control.py State: world p, v; R_WB; body omega) tracking ``ref``
        (core/control.py Reference) with the allocation ``F`` (6, 6) of the tilt flown now."""
        k = self.gains
        e_p = ref.p - state.p
        a = ref.a + k.kv * (ref.v - state.v) + k.kp * e_p
        f_w = self.m * (a + self.g * _E3)
        R = state.R
        full = full_rank(F)
        if full:
            R_d = ref.R
        else:
            R_d = _thrust_attitude(f_w, ref.R)
        e_R = 0.5 * vee(R_d.T @ R - R.T @ R_d)
        w = state.omega
        e_w = w - R.T @ ref.omega
        w_dot = R.T @ ref.psi - k.kR * e_R - k.kw * e_w
        tau = self.J * w_dot + np.cross(w, self.J * w)
        if full:
            wrench = np.concatenate([R.T @ f_w, tau])
            u = np.linalg.solve(F, wrench)
        else:
            thrust = float(f_w @ (R @ _E3))
            wrench = np.concatenate([[0.0, 0.0, thrust], tau])
            u = np.linalg.lstsq(F[2:], wrench[2:], rcond=None)[0]
        saturated = bool(np.any(u < self.u_min) or np.any(u > self.u_max))
        if saturated:
            u = self._bounded(F if full else F[2:], wrench if full else wrench[2:])
        return RegulatorOutput(np.sqrt(u / self.c_f), u, wrench, R_d, float(np.linalg.norm(e_p)),
                               so3.angle(R_d.T @ R), saturated)

    def _bounded(self, F, wrench) -> np.ndarray:
        """The thrusts within [u_min, u_max] closest to ``wrench`` (bounded least squares), the torque rows weighted
        TORQUE_WEIGHT times the force rows (in N and N m): near a bound the attitude is kept first."""
        from scipy.optimize import lsq_linear

        k = F.shape[0] - 3
        w = np.concatenate([np.ones(k), np.full(3, TORQUE_WEIGHT)])
        return np.clip(lsq_linear(w[:, None] * F, w * wrench, bounds=(self.u_min, self.u_max), method="bvls").x,
                       self.u_min, self.u_max)


def _thrust_attitude(f_w, R_ref) -> np.ndarray:
    """The attitude whose z axis is along ``f_w`` and whose x axis is the reference's heading projected on the
    plane normal to it (world frame)."""
    n = float(np.linalg.norm(f_w))
    b3 = f_w / n if n > 1e-9 else _E3
    b1 = R_ref[:, 0] - (R_ref[:, 0] @ b3) * b3
    if np.linalg.norm(b1) < 1e-6:                    # heading along the thrust: take the reference's y instead
        b1 = np.cross(R_ref[:, 1], b3)
    b1 /= np.linalg.norm(b1)
    return np.column_stack([b1, np.cross(b3, b1), b3])
