"""A geometric tracking controller on SE(3) for a fully actuated vehicle, at the level of the body wrench.

The OMAV's built-in controllers (tiltrotor_ros: LQRI, PID) work on the jerk: their output is the rate of change
of the acceleration. This one works on the wrench: a PD law with feed-forward and a small position integral
gives the body force and torque the vehicle should have now, with the attitude error on SO(3) of Lee, Leok and
McClamroch (2010); the graph's allocator wants a wrench *rate*, so the command is the feed-forward rate of the
reference plus a first-order pull of the measured wrench (from the estimated accelerations) toward the wanted
one, at the rate ``k_track``.

Frames: world ENU, body FLU; the body's angular velocity and acceleration in body components, the reference's
in world components (tiltrotor_msgs/FullStateReference). Gravity acts along world -z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def hat(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def vee(S):
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


@dataclass
class Gains:
    """Per unit mass (position) and per unit inertia (attitude): the closed loops are m- and J-independent."""

    k_p: float = 25.0          # 1/s^2: position (natural frequency 5 rad/s)
    k_v: float = 10.0          # 1/s: velocity (damping ratio 1)
    k_i: float = 5.0           # 1/s^3: position integral
    k_R: float = 100.0         # 1/s^2: attitude (10 rad/s)
    k_w: float = 20.0          # 1/s: angular velocity
    k_track: float = 20.0      # 1/s: rate at which the measured wrench is pulled onto the wanted one (the
    #                            measured wrench comes from the estimated accelerations: 40 1/s diverges on
    #                            their noise and delay, 30 holds)
    integral_limit: float = 0.3  # m s, per axis


@dataclass
class Output:
    jerk_body: np.ndarray      # m/s^3, body: the linear jerk this wrench rate gives
    angular_jerk_body: np.ndarray  # rad/s^3, body
    force_rate: np.ndarray     # N/s, body
    torque_rate: np.ndarray    # N m/s, body
    position_error: float      # m
    attitude_error: float      # rad


class SE3Controller:
    def __init__(self, mass, inertia, com_offset=(0.0, 0.0, 0.0), gravity=9.81, gains: Gains | None = None):
        self.m = float(mass)
        self.J = np.diag(np.asarray(inertia, float))
        self.J_inv = np.linalg.inv(self.J)
        self.r = np.asarray(com_offset, float)
        self.g_W = np.array([0.0, 0.0, -float(gravity)])
        self.k = gains or Gains()
        self.e_i = np.zeros(3)
        self.t = None

    def wrench(self, R, omega, a_W, psi):
        """The body wrench (force, torque) that gives the accelerations ``a_W`` (world) and ``psi`` (body) in
        the state R, omega (rigid body: m a = R f + m g, J psi + omega x J omega = tau - r_com x f)."""
        f = self.m * R.T @ (a_W - self.g_W)
        tau = self.J @ psi + np.cross(omega, self.J @ omega) + np.cross(self.r, f)
        return f, tau

    def update(self, t, p, v, a, R, omega, psi, ref) -> Output:
        """One tick: the state (position, velocity, acceleration in world; attitude; body rates and angular
        acceleration) and the reference ``ref`` (attributes p, v, a, j, R, omega, psi, zeta; world)."""
        k = self.k
        dt = 0.0 if self.t is None else max(0.0, t - self.t)
        self.t = t
        e_p, e_v = p - ref.p, v - ref.v
        self.e_i = np.clip(self.e_i + e_p * dt, -k.integral_limit, k.integral_limit)
        a_cmd = ref.a - k.k_p * e_p - k.k_v * e_v - k.k_i * self.e_i
        e_R = 0.5 * vee(ref.R.T @ R - R.T @ ref.R)
        w_d = R.T @ ref.omega                                  # the reference rate, body components
        e_w = omega - w_d
        psi_cmd = R.T @ ref.psi - np.cross(omega, w_d) - k.k_R * e_R - k.k_w * e_w
        f_want, tau_want = self.wrench(R, omega, a_cmd, psi_cmd)
        f_now, tau_now = self.wrench(R, omega, a, psi)
        # the reference's own rate (d/dt of m R^T (a_d - g) and of J R^T psi_d, to first order) and the pull
        f_rate = self.m * R.T @ ref.j - np.cross(omega, f_want) + k.k_track * (f_want - f_now)
        tau_rate = self.J @ (R.T @ ref.zeta) + k.k_track * (tau_want - tau_now)
        # the jerks this wrench rate gives (for the record; the allocator takes the rates)
        jerk = (f_rate + np.cross(omega, f_now)) / self.m
        zeta = self.J_inv @ tau_rate
        angle = float(np.arccos(np.clip((np.trace(ref.R.T @ R) - 1.0) / 2.0, -1.0, 1.0)))
        return Output(jerk, zeta, f_rate, tau_rate, float(np.linalg.norm(e_p)), angle)
