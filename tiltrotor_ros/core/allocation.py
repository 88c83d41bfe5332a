"""Differential actuator allocation (OMAV paper section 4.4, eqs. 32-37), pure numpy.

Rotor speeds w (12) and tilt angles alpha (6) produce w_B = A_rotor Omega_tilde(w, alpha) (vehicle.py).
Its time derivative is linear in the actuator rates u = [dw/dt (12); dalpha/dt (6)]:

    d w_B / dt = A_rotor DeltaA(w, alpha) u = A_tilde u,                       (eq. 32)
    DeltaA rows of rotor j on arm i: d(w_j^2 sin a_i) = 2 w_j sin a_i dw_j + w_j^2 cos a_i da_i,
                                     d(w_j^2 cos a_i) = 2 w_j cos a_i dw_j - w_j^2 sin a_i da_i.

Weighted least-norm solution around a preferred u* (eq. 34, W = blkdiag(I12, k_alpha I6)):

    minimise (u - u*)^T W (u - u*)  s.t.  A_tilde u = d w_B/dt
    u = u* + W^-1 A_tilde^T (A_tilde W^-1 A_tilde^T)^-1 (d w_B/dt - A_tilde u*).

Eq. (35) as printed has W where eq. (34)'s objective needs W^-1; read literally it makes tilt rates
k_alpha = 1000 times *cheaper*, so that nearly every wrench change is made by the slow, rate-limited
servos (measured: zero rotor acceleration for a unit roll-torque rate, and the null-space pattern
drifting to ln kappa ~ 8 after a 1 m step). The objective of eq. (34) is followed: k_alpha penalises
tilt rates, whose numbers are ~100x smaller than rotor accelerations for the same wrench change.

Null-space tasks choose u* (eq. 36): the pseudo-inverse optimum (w*, alpha*) of the current wrench
(eq. 15) is the target; u* moves toward it at v_omega (rotor accelerations) and v_alpha (tilt rates).
Eq. (36) takes sign(x* - x) v entry by entry; here the direction of x* - x is kept and scaled so that
its largest entry moves at v (see preferred_rates for why).
- efficient configuration: target tilts are the optimum's angles taken on the turn each arm is on
  (alpha_c + wrap(alpha* - alpha_c)): no arm is unwound;
- unwinding: arms with |alpha_c| > pi take alpha* in (-pi, pi] itself and their rotors w_min, so they
  turn back through whole turns with little thrust while the primary task holds the wrench; one arm
  and the arm opposite it at a time (see _unwinding_arms).

Rank-reduction singularity handling (alpha_bias, section 4.4 and Fig. 9). A_alpha loses rank when the
thrust axes of all groups lose their spread: (1) all thrusts parallel to z_B (hover force along z_B:
every arm at alpha = 0): no lateral force can be changed by rotor speeds alone; (2) all thrusts in the
x_B-y_B plane (desired force in that plane: every arm at +-90 deg): no vertical force. Rotating every
arm about its own axis by the same small angle b, in alternating senses (+b on arms 1, 3, 5, -b on 2, 4, 6)
restores the spread: in case (1) the thrusts get lateral components of alternating sign, in case (2)
vertical components of alternating sign; with hexagonal symmetry the extra components cancel in the
sum, so the wrench is unchanged to first order and the cost is internal force (eta_f ~ cos b). The
bias is scaled by how close the desired force direction f_hat (body) is to either family,
s = |2 (f_hat . z_B)^2 - 1| (1 at f_hat = +-z_B and in the x-y plane, 0 at 45 deg elevation), so
alpha_bias_i = (-1)^i b s, added to alpha* (this project's derivation; the paper refers to Bodie et
al. 2018 for its own).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tiltrotor_ros.core.vehicle import Vehicle, check_vector

__all__ = ["DifferentialAllocator", "AllocationResult", "differential_matrix", "wrap_angle", "alpha_bias"]


def wrap_angle(a):
    """Angle(s) wrapped into (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a, float), 2 * np.pi)


def differential_matrix(vehicle: Vehicle, omega, alpha) -> np.ndarray:
    """A_tilde (6 x 18) = A_rotor DeltaA(omega, alpha) (eq. 32)."""
    omega = check_vector(omega, vehicle.n_rotors, "omega")
    alpha = check_vector(alpha, vehicle.n_arms, "alpha")
    a = alpha[vehicle.arm_rotor]
    s, c = np.sin(a), np.cos(a)
    A_lat, A_ver = vehicle.A_rotor[:, 0::2], vehicle.A_rotor[:, 1::2]
    d_omega = A_lat * (2 * omega * s) + A_ver * (2 * omega * c)                 # (6, 12)
    per_rotor_alpha = A_lat * (omega ** 2 * c) - A_ver * (omega ** 2 * s)       # (6, 12)
    d_alpha = np.zeros((6, vehicle.n_arms))
    np.add.at(d_alpha.T, vehicle.arm_rotor, per_rotor_alpha.T)
    return np.hstack([d_omega, d_alpha])


def alpha_bias(vehicle: Vehicle, force_body, angle: float) -> np.ndarray:
    """Tilt bias (rad, per arm) against rank-reduction singularities; see the module doc."""
    f = check_vector(force_body, 3, "force_body")
    n = np.linalg.norm(f)
    fz = f[2] / n if n > 1e-9 else 1.0
    scale = abs(2.0 * fz * fz - 1.0)
    signs = np.where(np.arange(vehicle.n_arms) % 2 == 0, 1.0, -1.0)
    return signs * angle * scale


@dataclass(frozen=True)
class AllocationResult:
    omega: np.ndarray               # new rotor speed commands (12,), rad/s
    alpha: np.ndarray               # new tilt commands (6,), rad (unwrapped)
    rates: np.ndarray               # applied actuator rates (18,) after saturation
    rotor_speed_saturated: np.ndarray
    rotor_acceleration_saturated: np.ndarray
    tilt_rate_saturated: np.ndarray
    efficient_active: bool
    unwinding_active: bool
    bias_active: bool
    force_rate_error: float         # |requested - achieved| after saturation, N/s
    torque_rate_error: float        # N m/s
    condition_number: float         # kappa(A_alpha) at the new tilts
    force_efficiency: float         # eta_f at the new command


class DifferentialAllocator:
    """Integrates actuator rates from wrench-rate commands; holds the commanded (w_c, alpha_c)."""

    def __init__(self, vehicle: Vehicle, *, k_alpha: float, v_alpha: float, v_omega: float,
                 rotor_acceleration_max: float, tilt_rate_max: float, efficient_configuration=True,
                 unwinding=True, singularity_bias=True, bias_angle=0.1, k_wrench=10.0):
        self.v = vehicle
        # cost weights of eq. (34); the solution uses their inverse (see the module doc)
        self.W = np.concatenate([np.ones(vehicle.n_rotors), np.full(vehicle.n_arms, k_alpha)])
        self._W_inv = 1.0 / self.W
        self.v_alpha, self.v_omega = v_alpha, v_omega
        self.acc_max, self.tilt_rate_max = rotor_acceleration_max, tilt_rate_max
        self.efficient, self.unwinding, self.bias = efficient_configuration, unwinding, singularity_bias
        self.bias_angle = bias_angle
        self.k_wrench = k_wrench
        self.arrived_tol = 0.05                                     # rad
        self.omega = None
        self.alpha = None
        self._unwinding = np.zeros(vehicle.n_arms, bool)
        self._settled = True
        self.settle_tol = 0.02 * vehicle.w_max                       # rad/s

    @classmethod
    def from_params(cls, vehicle, params):
        a = params.section("allocation")
        return cls(vehicle, k_alpha=a["k_alpha"], v_alpha=a["v_alpha"], v_omega=a["v_omega"],
                   rotor_acceleration_max=a["rotor_acceleration_max"], tilt_rate_max=params["vehicle.tilt_rate_max"],
                   efficient_configuration=a["efficient_configuration"], unwinding=a["unwinding"],
                   singularity_bias=a["singularity_bias"], bias_angle=a["singularity_bias_angle"],
                   k_wrench=a["k_wrench"])

    def reset(self, omega, alpha):
        self.omega = check_vector(omega, self.v.n_rotors, "omega").copy()
        self.alpha = check_vector(alpha, self.v.n_arms, "alpha").copy()
        self._unwinding[:] = False
        self.wrench_intended = self.v.wrench(self.omega, self.alpha)

    def target(self, wrench=None):
        """Null-space targets at the current command: (w* (12,), alpha* (6,), unwinding mask (6,), bias on).

        Arms wound beyond +-pi (with unwinding on) take alpha* in (-pi, pi] and their rotors w_min, so
        they turn back with little thrust ("rotor speeds are ramped down to avoid force inversion",
        section 6.4); the others take the optimum on the turn they are on.
        """
        v = self.v
        wrench = v.wrench(self.omega, self.alpha) if wrench is None else wrench
        w_star, a_star = v.allocate(wrench)
        bias_on = False
        if self.bias:
            b = alpha_bias(v, wrench[:3], self.bias_angle)
            a_star = a_star + b
            bias_on = bool(np.any(b != 0.0))
        near = self.alpha + wrap_angle(a_star - self.alpha)       # same turn as the arm is on
        unwind = self._unwinding_arms()
        a_target = np.where(unwind, wrap_angle(a_star), near)
        # an arm stays in the unwinding task until it has arrived (not merely until |alpha| < pi)
        done = unwind & (np.abs(a_target - self.alpha) < self.arrived_tol)
        if done.any():
            self._unwinding[done] = False
            unwind = unwind & ~done
        if bias_on:
            # the speeds that make the current wrench at the biased tilts (a consistent target)
            Omega = np.linalg.lstsq(v.A_alpha(a_target), wrench, rcond=None)[0]
            w_star = np.sqrt(np.clip(Omega, 0.0, None))
        w_star = np.clip(np.where(unwind[v.arm_rotor], v.w_min, w_star), v.w_min, v.w_max)
        if not unwind.any():
            self._settled = bool(np.abs(w_star - self.omega).max() < self.settle_tol)
        return w_star, a_target, unwind, bias_on

    def _unwinding_arms(self) -> np.ndarray:
        """Arms to unwind now: the first wound arm (|alpha| > pi) and the arm opposite it if wound too.

        Sequential on purpose: unloading more than an opposite pair can leave too little thrust to hover
        (four arms of 2 x 11 N cannot be unloaded at once with m g = 41.9 N), and the projection onto the
        null space then stalls every arm half-way (measured: four arms stuck at 6.25 rad). The paper saw
        sequential unwinding emerge (section 6.4); here it is the rule.
        """
        if not self.unwinding:
            self._unwinding[:] = False
            return self._unwinding.copy()
        if not self._unwinding.any():
            wound = np.abs(self.alpha) > np.pi
            # the next pair waits until the rotors are back at their efficient speeds (the pair just
            # unwound comes back from w_min), so no more than one pair is unloaded at a time
            if wound.any() and self._settled:
                i = int(np.flatnonzero(wound)[0])
                self._unwinding[i] = True
                n = self.v.n_arms
                if n % 2 == 0 and wound[(i + n // 2) % n]:
                    self._unwinding[(i + n // 2) % n] = True
        return self._unwinding.copy()

    @staticmethod
    def _toward(delta, speed, dt):
        """Rate vector along ``delta`` whose largest entry is ``speed`` (or that closes delta in one step)."""
        big = np.abs(delta).max() if delta.size else 0.0
        if speed <= 0.0 or big == 0.0:
            return np.zeros_like(delta)
        return delta * (speed / max(big, speed * dt))

    def preferred_rates(self, dt, wrench=None):
        """u* of eq. (36): toward the targets at v_omega / v_alpha. The direction of (x* - x) is kept
        (scaled so that its largest entry moves at v) rather than taking the sign of each entry: a
        per-entry sign can point straight out of the null space and stall (measured: four wound arms
        stopped at 6.2 rad)."""
        v = self.v
        w_t, a_t, unwind, bias_on = self.target(wrench)
        u = np.zeros(v.n_rotors + v.n_arms)
        # while arms unwind, only they move in the null space: the efficient-configuration targets of
        # the others belong to the configuration after the unwinding and would fight it
        arms = unwind if unwind.any() else np.full(v.n_arms, self.efficient)
        rotors = arms[v.arm_rotor]
        u[v.n_rotors:] = self._toward(np.where(arms, a_t - self.alpha, 0.0), self.v_alpha, dt)
        u[:v.n_rotors] = self._toward(np.where(rotors, w_t - self.omega, 0.0), self.v_omega, dt)
        return u, bool(np.any(unwind)), bias_on

    def step(self, wrench_rate, dt: float) -> AllocationResult:
        """One control tick: rates for ``wrench_rate`` (6,: N/s, N m/s), saturated, integrated over dt."""
        if self.omega is None:
            raise RuntimeError("DifferentialAllocator.step before reset(omega, alpha)")
        wd = check_vector(wrench_rate, 6, "wrench_rate")
        v = self.v
        # the intended wrench integrates the requests; a finite step along the (linear) rates misses it
        # at second order, and k_wrench pulls the commanded wrench back so that the misses do not add up
        current = v.wrench(self.omega, self.alpha)       # once per tick: also the null-space tasks' input
        correction = self.k_wrench * (self.wrench_intended - current)
        self.wrench_intended = self.wrench_intended + wd * dt
        wd = wd + correction
        A_t = differential_matrix(v, self.omega, self.alpha)
        u_star, unwinding, bias_on = self.preferred_rates(dt, current)
        AW = A_t * self._W_inv
        M, rhs = AW @ A_t.T, wd - A_t @ u_star
        try:
            lam = np.linalg.solve(M, rhs)
        except np.linalg.LinAlgError:             # every rotor at rest: A_tilde has lost rank
            lam = np.linalg.lstsq(M, rhs, rcond=None)[0]
        u = u_star + AW.T @ lam
        # saturate the rates, then the speeds they integrate to
        n = v.n_rotors
        acc_sat = np.abs(u[:n]) > self.acc_max
        tilt_sat = np.abs(u[n:]) > self.tilt_rate_max
        u[:n] = np.clip(u[:n], -self.acc_max, self.acc_max)
        u[n:] = np.clip(u[n:], -self.tilt_rate_max, self.tilt_rate_max)
        omega = self.omega + u[:n] * dt
        speed_sat = (omega <= v.w_min) | (omega >= v.w_max)
        omega = np.clip(omega, v.w_min, v.w_max)
        u[:n] = (omega - self.omega) / dt
        self.omega, self.alpha = omega, self.alpha + u[n:] * dt
        err = wd - A_t @ u
        return AllocationResult(
            omega=self.omega.copy(), alpha=self.alpha.copy(), rates=u,
            rotor_speed_saturated=speed_sat, rotor_acceleration_saturated=acc_sat, tilt_rate_saturated=tilt_sat,
            efficient_active=self.efficient and not unwinding, unwinding_active=unwinding,
            bias_active=bias_on and self.efficient and not unwinding, force_rate_error=float(np.linalg.norm(err[:3])),
            torque_rate_error=float(np.linalg.norm(err[3:])),
            condition_number=v.condition_number(self.alpha),
            force_efficiency=v.force_efficiency(self.omega, self.alpha))
