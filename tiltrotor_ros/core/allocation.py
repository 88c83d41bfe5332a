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
  and the arm opposite it at a time, and in quiet flight only (see _unwinding_arms).

Additions to the paper's allocation, each a parameter (params/controller.yaml) and each found by
flying the paper's aggressive trajectories (cartwheel (e), roll flip (f), pitch flip (g); docs/fidelity.md
has their ablations):
- target feed-forward (allocation.target_feed_forward): u* also contains the rate at which the optimum
  itself moves with the requested wrench rate, d(w*, alpha*)/dt, from the optimum one tick ahead. Without
  it the efficient configuration trails any manoeuvre faster than v_alpha = 1 rad/s (pitch flip: tilts
  0.5 rad behind alpha*, then every servo at its rate limit where the force passes -z_B). Where an arm's
  share of the load vanishes its optimal tilt is ill-defined and its feed-forward fades out (SHARE_LO).
- transit (allocation.transit_angle, transit_rate): when an arm's share passes zero its optimal tilt jumps
  by ~pi (arms 2 and 5 at 90 deg roll: their thrust can only act in the x_B-z_B plane). Such an arm (and
  the arm opposite it) is unloaded (rotors to w_min, removed from the optimum of the others) and turned to
  its new tilt at transit_rate, its tilt rate imposed rather than preferred (the primary task would
  otherwise hold it), then takes its load again: one pair at a time, only when the others can hold the
  wrench, never together with an unwinding.
- quiet unwinding (allocation.unwinding_max_force_rate, unwinding_quiet_time): a pair is unloaded for
  unwinding only while the low-pass filtered requested force rate is small (and gives up above twice it).
- lag compensation (allocation.lag_compensation): the commands sent lead the integrated ones by the
  first-order lags of the rotors and servos (vehicle.*_time_constant), so that the actuators, not only
  the commands, follow the allocation (:meth:`DifferentialAllocator.lead_time`).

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
al. 2018 for its own). It removes the two nominal singular families (ln kappa 38.1 and 34.1, round-off,
-> 3.38 at b = 0.1 rad, below the ~4.2 of a generic configuration) but not every singular configuration:
for a pure force the pseudo-inverse makes opposite arms' thrust axes parallel (alpha*_(i+3) = -alpha*_i),
the alternating bias keeps them so, and A_alpha still loses a force direction on a curve of force
directions where the three independent axes are coplanar (tests; docs/fidelity.md). Envelope maxima on a
grid (Fig. 9's 34.2 -> 4.19 and 33.6 -> 5.77; 38.1 -> 6.4 and 7.0 here) depend on how close the grid
comes to that curve and to the exact singular directions.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgesv as _dgesv

from tiltrotor_ros.core import compiled_kernels
from tiltrotor_ros.core.vehicle import Vehicle, check_vector

#: an arm's share of the load (its squared speed over the carrying arms' mean) below which its tilt
#: feed-forward is zero, and the span over which it grows to full
SHARE_LO, SHARE_SPAN = 0.2, 0.3
__all__ = ["DifferentialAllocator", "AllocationResult", "differential_matrix", "wrap_angle", "alpha_bias",
           "fault_columns", "stuck_least_norm", "fault_command"]


def wrap_angle(a):
    """Angle(s) wrapped into (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a, float), 2 * np.pi)


def differential_matrix(vehicle: Vehicle, omega, alpha) -> np.ndarray:
    """A_tilde (6 x 18) = A_rotor DeltaA(omega, alpha) (eq. 32)."""
    omega = check_vector(omega, vehicle.n_rotors, "omega")
    alpha = check_vector(alpha, vehicle.n_arms, "alpha")
    return _differential(vehicle, omega, *vehicle.rotor_trig(alpha))


def _differential(vehicle: Vehicle, omega, s, c) -> np.ndarray:
    """:func:`differential_matrix` from the rotors' (sin, cos) of their tilts (Vehicle.rotor_trig)."""
    A_lat, A_ver = vehicle._A_lat, vehicle._A_ver
    d_omega = A_lat * (2 * omega * s) + A_ver * (2 * omega * c)                 # (6, 12)
    per_rotor_alpha = A_lat * (omega ** 2 * c) - A_ver * (omega ** 2 * s)       # (6, 12)
    # each arm's column sums its rotors' (rotor j is on arm j mod n)
    d_alpha = per_rotor_alpha.reshape(6, vehicle.rotors_per_arm, vehicle.n_arms).sum(axis=1)
    return np.concatenate([d_omega, d_alpha], axis=1)


def solve(M, b):
    """x of M x = b for a square M (LAPACK dgesv, as np.linalg.solve, called directly: a quarter of its time
    on these 6 x 6 systems, measured), or None where M is singular."""
    _, _, x, info = _dgesv(M, b)
    return x if info == 0 else None


def least_norm(A, b) -> np.ndarray:
    """The least-norm x of A x = b for a wide A (m < n) of full row rank, x = A^T (A A^T)^-1 b: what
    ``np.linalg.lstsq`` returns then, from an m x m solve instead of an SVD (a quarter to a third of its time
    on the allocator's 6 x 12 matrices, measured).
    Where A A^T is singular, or so ill-conditioned that x misses b by more than 1e-9 of |b| (the squared
    condition number of the normal equations), lstsq's answer instead."""
    y = solve(A @ A.T, b)
    if y is not None:
        x = A.T @ y
        r = A @ x - b
        if r.dot(r) <= 1e-18 * max(b.dot(b), 1e-300):
            return x
    return np.linalg.lstsq(A, b, rcond=None)[0]


def alpha_bias(vehicle: Vehicle, force_body, angle: float) -> np.ndarray:
    """Tilt bias (rad, per arm) against rank-reduction singularities; see the module doc."""
    return _bias_signs(vehicle.n_arms) * angle * _bias_scale(check_vector(force_body, 3, "force_body"))


def _bias_signs(n: int) -> np.ndarray:
    return np.where(np.arange(n) % 2 == 0, 1.0, -1.0)


def _bias_scale(f) -> float:
    """s = |2 (f_hat . z_B)^2 - 1| of the body force f (3,) (1 for a vanishing force)."""
    n = math.sqrt(f.dot(f))
    fz = f[2] / n if n > 1e-9 else 1.0
    return abs(2.0 * fz * fz - 1.0)


def fault_columns(vehicle: Vehicle, rotor_ok, tilt_ok, alpha, arms):
    """The static allocation over the healthy actuators of the arms in the mask ``arms`` (those with a
    healthy rotor): (M (6, 2 t + s), tilting arms (t), stuck arms (s)). Columns: each tilting arm's
    (lateral, vertical) squared speed of its healthy rotors (they share one speed), then each stuck arm's
    squared speed along its axis at its tilt ``alpha[i]``. A stopped rotor contributes nothing, so an arm
    with one rotor left has a column half as strong whose drag torque no longer cancels."""
    n = vehicle.n_arms
    alive = np.array([rotor_ok[vehicle.arm_rotor == i].any() for i in range(n)])
    use = alive & np.asarray(arms, bool)
    A = (vehicle.A_rotor * np.repeat(rotor_ok, 2)).reshape(6, vehicle.rotors_per_arm, n, 2).sum(axis=1)
    tilting = [int(i) for i in np.flatnonzero(use & tilt_ok)]
    stuck = [int(i) for i in np.flatnonzero(use & ~np.asarray(tilt_ok, bool))]
    cols = [A[:, i, :] for i in tilting] + [(A[:, i, 0] * np.sin(alpha[i]) + A[:, i, 1] * np.cos(alpha[i]))[:, None]
                                            for i in stuck]
    return (np.hstack(cols) if cols else np.zeros((6, 0))), tilting, stuck


def stuck_least_norm(W, M, n_free: int, pinvs: dict | None = None) -> np.ndarray:
    """Least-norm solutions X (N, m) of M x = w for the wrenches W (N, 6) with x[n_free:] >= 0 (the stuck arms'
    thrusts): the pseudo-inverse solution where it keeps them >= 0, else the least-norm one among those with
    some of them at their bound 0 and the rest solved again (every such choice tried: 2^s - 1 for s stuck
    arms; exact, by the optimality conditions of the problem). Where no choice reproduces w, the
    pseudo-inverse solution (the caller clamps). ``pinvs``: a cache of the pseudo-inverses, by the tuple of
    the stuck columns set to 0, valid for this M only."""
    pinvs = {} if pinvs is None else pinvs
    W = np.asarray(W, float)

    def pinv(drop):
        if drop not in pinvs:
            keep = np.ones(M.shape[1], bool)
            keep[[n_free + c for c in drop]] = False
            P = np.zeros((M.shape[1], 6))
            P[keep] = np.linalg.pinv(M[:, keep])
            pinvs[drop] = P
        return pinvs[drop]

    X = W @ pinv(()).T
    bad = (X[:, n_free:] < 0.0).any(axis=1)
    if not bad.any():
        return X
    s = M.shape[1] - n_free
    best, norm = X.copy(), np.full(len(W), np.inf)
    tol = 1e-9 * (1.0 + np.linalg.norm(W, axis=1))
    for r in range(1, s + 1):
        for drop in itertools.combinations(range(s), r):
            Y = W @ pinv(drop).T
            yy = np.einsum("ij,ij->i", Y, Y)
            ok = bad & (Y[:, n_free:].min(axis=1) >= -1e-12) & (np.linalg.norm(Y @ M.T - W, axis=1) <= tol)
            better = ok & (yy < norm)
            best[better], norm[better] = Y[better], yy[better]
    return best


def fault_command(vehicle: Vehicle, rotor_ok, alpha, x, tilting, stuck):
    """(rotor speeds (kn,), tilts (n,)) of a solution ``x`` over fault_columns' layout: each tilting arm at the
    angle of its (lateral, vertical) vector, the others at ``alpha``; stopped rotors at 0; a stuck arm's
    thrust clamped at 0."""
    a = np.array(alpha, float)
    sq = np.zeros(vehicle.n_arms)
    t = 2 * len(tilting)
    for c, i in enumerate(tilting):
        a[i] = np.arctan2(x[2 * c], x[2 * c + 1])
        sq[i] = np.hypot(x[2 * c], x[2 * c + 1])
    for c, i in enumerate(stuck):
        sq[i] = max(x[t + c], 0.0)
    return np.where(rotor_ok, np.sqrt(sq)[vehicle.arm_rotor], 0.0), a


@dataclass(frozen=True)
class AllocationResult:
    """What DifferentialAllocator.step gives for one tick: the commands to send, the applied actuator rates u (rotor
    accelerations, rad/s^2, then tilt rates, rad/s), boolean masks of the rotors at a speed bound (w_min, w_max) or
    the acceleration bound and of the arms at the tilt-rate bound, which null-space tasks were active, the rate
    errors left by saturation and figures of the new command."""

    omega: np.ndarray               # rotor speed commands to send (12,), rad/s (led by the lag compensation)
    alpha: np.ndarray               # tilt commands to send (6,), rad (unwrapped; led likewise)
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


#: DifferentialAllocator.observe's default: the actuators were driven with the command sent last
LAST = object()


class DifferentialAllocator:
    """Integrates actuator rates from wrench-rate commands; holds the commanded (w_c, alpha_c)."""

    def __init__(self, vehicle: Vehicle, *, k_alpha: float, v_alpha: float, v_omega: float,
                 rotor_acceleration_max: float, tilt_rate_max: float, efficient_configuration=True,
                 unwinding=True, singularity_bias=True, bias_angle=0.1, k_wrench=10.0,
                 lag_compensation=(0.0, 0.0), unwinding_max_force_rate=float("inf"), unwinding_quiet_time=0.2,
                 feed_forward=True, transit_angle=1.0, transit_rate=5.0, null_space="project",
                 fault_detection=False, actuator_time_constants=(0.0, 0.0), rotor_fault_tolerance=50.0,
                 tilt_fault_tolerance=0.05, fault_detection_time=0.03, compiled=True):
        self.v = vehicle
        # cost weights of eq. (34); the solution uses their inverse (see the module doc)
        self.W = np.concatenate([np.ones(vehicle.n_rotors), np.full(vehicle.n_arms, k_alpha)])
        self._W_inv = 1.0 / self.W
        self.v_alpha, self.v_omega = v_alpha, v_omega
        self.acc_max, self.tilt_rate_max = rotor_acceleration_max, tilt_rate_max
        self.efficient, self.unwinding, self.bias = efficient_configuration, unwinding, singularity_bias
        self.bias_angle = bias_angle
        self._bias_step = _bias_signs(vehicle.n_arms) * bias_angle   # alpha_bias over its scale
        self.k_wrench = k_wrench
        self.arrived_tol = 0.05                                     # rad
        self.omega = None
        self.alpha = None
        self._unwinding = np.zeros(vehicle.n_arms, bool)
        self._settled = True
        self.settle_tol = 0.02 * vehicle.w_max                       # rad/s
        self.lag = tuple(float(x) for x in lag_compensation)         # (rotor, tilt) time constants, s
        self.unwind_rate_max = float(unwinding_max_force_rate)       # N/s
        self.quiet_time = float(unwinding_quiet_time)                # s
        self.force_rate_filtered = 0.0                               # N/s, low-pass of |requested d f/dt|
        self.feed_forward = bool(feed_forward) and efficient_configuration
        self._pinv_cache: dict = {}
        self.transit_angle, self.transit_rate = float(transit_angle), float(transit_rate)
        self._transit = np.zeros(vehicle.n_arms, bool)
        self._transit_goal = np.zeros(vehicle.n_arms)
        self.transit = self._transit.copy()
        self.share = np.ones(vehicle.n_arms)
        if null_space not in ("project", "eq36"):
            raise ValueError(f"null_space must be 'project' or 'eq36', got {null_space!r}")
        self.eq36 = null_space == "eq36"
        # actuator health (see observe): healthy masks, the time each exclusion began (s, nan: healthy)
        self.fault_detection = bool(fault_detection)
        self.actuator_tau = tuple(float(x) for x in actuator_time_constants)    # (rotor, tilt), s
        self.rotor_tol, self.tilt_tol = float(rotor_fault_tolerance), float(tilt_fault_tolerance)
        self.detection_time = float(fault_detection_time)
        self.rotor_ok = np.ones(vehicle.n_rotors, bool)
        self.tilt_ok = np.ones(vehicle.n_arms, bool)
        self._faulty = False           # not (rotor_ok and tilt_ok all True); only exclude() changes them
        self.rotor_excluded_since = np.full(vehicle.n_rotors, np.nan)
        self.tilt_excluded_since = np.full(vehicle.n_arms, np.nan)
        self._model = None             # (rotor speeds, tilts) the actuators should have now, from the commands
        self._observed_t = None
        self._sent = None              # the commands sent on the last step
        self._over_w = np.zeros(vehicle.n_rotors)      # s each residual has been above its tolerance
        self._over_a = np.zeros(vehicle.n_arms)
        self._fault_pinv: dict = {}
        # the compiled tick (kernels.allocator_tick) serves healthy flight with the projected null space; these
        # methods remain the reference it is tested against, and serve the rest
        self.compiled = bool(compiled)
        self._pinvs = None
        if self.compiled:
            compiled_kernels()               # compiled (or loaded) now, not in the first tick

    def _subset_pinvs(self):
        """The pseudo-inverses of the group matrix over every subset of the arms, by bit mask (zero rows for the
        arms left out), for kernels.allocator_tick: 2^n of them, once."""
        v, n = self.v, self.v.n_arms
        pinvs = np.zeros((2 ** n, 2 * n, 6))
        for m in range(1, 2 ** n):
            cols = np.repeat([(m >> i) & 1 == 1 for i in range(n)], 2)
            pinvs[m][cols] = v._A_pinv if cols.all() else np.linalg.pinv(v.A[:, cols])
        return pinvs

    def _kernel_config(self, dt: float) -> np.ndarray:
        """kernels.allocator_tick's configuration vector (in the order of its C_* indices), from the attributes as
        they are now, for a tick of dt."""
        v, (tau_w, tau_a) = self.v, self.lag
        return np.array((
            v.c_f, v.w_min, v.w_max, self.v_alpha, self.v_omega, self.acc_max, self.tilt_rate_max, self.k_wrench,
            self.unwind_rate_max, self.transit_angle, self.transit_rate, self.arrived_tol, self.settle_tol,
            self.bias, self.efficient, self.unwinding, self.feed_forward,
            _lead(tau_w, dt) if tau_w > 0.0 else 0.0, _lead(tau_a, dt) if tau_a > 0.0 else 0.0,
            _decay(self.quiet_time, dt) if self.quiet_time > 0.0 else -1.0, SHARE_LO, SHARE_SPAN), float)

    @classmethod
    def from_params(cls, vehicle, params):
        """The allocator of ``vehicle`` (core/vehicle.py) with the ``allocation`` section of a validated Params: the
        vehicle's tilt rate limit and its rotor and servo time constants (the lag compensation's only when
        allocation.lag_compensation is set)."""
        a = params.section("allocation")
        return cls(vehicle, k_alpha=a["k_alpha"], v_alpha=a["v_alpha"], v_omega=a["v_omega"],
                   rotor_acceleration_max=a["rotor_acceleration_max"], tilt_rate_max=vehicle.tilt_rate_max,
                   efficient_configuration=a["efficient_configuration"], unwinding=a["unwinding"],
                   singularity_bias=a["singularity_bias"], bias_angle=a["singularity_bias_angle"],
                   k_wrench=a["k_wrench"],
                   lag_compensation=((vehicle.rotor_time_constant, vehicle.tilt_time_constant)
                                     if a["lag_compensation"] else (0.0, 0.0)),
                   unwinding_max_force_rate=a["unwinding_max_force_rate"],
                   unwinding_quiet_time=a["unwinding_quiet_time"],
                   feed_forward=a["target_feed_forward"], transit_angle=a["transit_angle"],
                   transit_rate=a["transit_rate"], null_space=a["null_space"],
                   fault_detection=a["fault_detection"],
                   actuator_time_constants=(vehicle.rotor_time_constant, vehicle.tilt_time_constant),
                   rotor_fault_tolerance=a["fault_rotor_speed_tolerance"],
                   tilt_fault_tolerance=a["fault_tilt_tolerance"], fault_detection_time=a["fault_detection_time"])

    def reset(self, omega, alpha):
        """Start from rotor speeds ``omega`` (kn,) rad/s and tilts ``alpha`` (n,) rad: they become the commanded state
        and their wrench the intended one; unwinding, transits, the filtered force rate and the actuator model of
        observe start afresh, the excluded actuators stay excluded. ShapeError / NonFiniteError for a bad input."""
        self.omega = check_vector(omega, self.v.n_rotors, "omega").copy()
        self.alpha = check_vector(alpha, self.v.n_arms, "alpha").copy()
        self._unwinding[:] = False
        self._transit[:] = False
        self.force_rate_filtered = 0.0
        self.wrench_intended = self.v.wrench(self.omega, self.alpha)
        self._model, self._sent, self._observed_t = None, None, None

    # ------------------------------------------------------------------ actuator health
    @property
    def faulty(self) -> bool:
        """Whether any actuator is excluded from the allocation."""
        return self._faulty

    def exclude(self, rotors=(), tilts=(), t: float = float("nan")) -> None:
        """Take rotors (0-based) out of the allocation as stopped (no thrust, speed 0) and tilts as stuck at
        their current angle, from time ``t`` s; the null-space optimum, the tasks and the primary task then
        use the others only. Latched for the rest of the run."""
        for j in rotors:
            if self.rotor_ok[j]:
                self.rotor_ok[j] = False
                self.rotor_excluded_since[j] = t
                self.omega[j] = 0.0
        for i in tilts:
            if self.tilt_ok[i]:
                self.tilt_ok[i] = False
                self.tilt_excluded_since[i] = t
        self._faulty = not (self.rotor_ok.all() and self.tilt_ok.all())
        # the intended wrench is kept: the others make up for what the excluded actuators no longer give
        # (the k_wrench pull of step), instead of waiting for the controller to see the error
        self._fault_pinv.clear()

    def observe(self, t: float, rotor_speed, tilt_angle, applied=LAST) -> tuple[list, list]:
        """Health from what the Pixhawk side reports (ESC speeds and servo angles, measured at ``t`` s;
        called once per tick, before the tick's step): each actuator is compared with a model of it driven
        by the commands flown (first-order lags vehicle.*_time_constant, the servo's rate limit). A rotor whose
        speed, or a servo whose angle, stays beyond its tolerance of the model for
        allocation.fault_detection_time is excluded (:meth:`exclude`): a rotor as stopped, a servo as stuck
        at the measured angle. Returns the (rotors, tilts) excluded now. Off unless fault_detection.

        ``applied`` is the command (rotor speeds (12,), tilts (6,)) the actuators were driven with since the
        last observation: by default (LAST) the one this allocator sent last (lockstep, where every command is
        flown in its tick); the plant says which it flew (ActuatorState.command_stamp) when that can differ (real
        time: a late command is not flown in its tick). None: no command of this allocator was flown (the
        failsafe flew its own, or the command is unknown): nothing is judged, the model restarts from the
        measurement, so a late or missing command is never taken for a fault.

        A rotor that loses thrust but keeps turning (a damaged propeller) is not seen: its speed is right."""
        w = check_vector(rotor_speed, self.v.n_rotors, "rotor_speed")
        a = check_vector(tilt_angle, self.v.n_arms, "tilt_angle")
        dt = t - self._observed_t if self._observed_t is not None else 0.0
        self._observed_t = t
        if applied is LAST:
            applied = self._sent
        if not self.fault_detection or applied is None or self._model is None or dt <= 0.0:
            self._model = (w.copy(), a.copy())
            if applied is None:
                self._over_w, self._over_a = np.zeros_like(self._over_w), np.zeros_like(self._over_a)
            return [], []
        (mw, ma), (cw, ca) = self._model, applied
        tau_w, tau_a = self.actuator_tau
        kw = _decay(tau_w, dt) if tau_w > 0 else 0.0
        mw = cw + (mw - cw) * kw
        step = (ca - ma) * ((1.0 - _decay(tau_a, dt)) if tau_a > 0 else 1.0)
        ma = ma + step.clip(-self.tilt_rate_max * dt, self.tilt_rate_max * dt)
        self._over_w = np.where(np.abs(w - mw) > self.rotor_tol, self._over_w + dt, 0.0)
        self._over_a = np.where(np.abs(a - ma) > self.tilt_tol, self._over_a + dt, 0.0)
        rotors = [int(j) for j in np.flatnonzero((self._over_w >= self.detection_time - 1e-9) & self.rotor_ok)]
        tilts = [int(i) for i in np.flatnonzero((self._over_a >= self.detection_time - 1e-9) & self.tilt_ok)]
        if tilts:
            self.alpha[tilts] = a[tilts]                 # stuck where it is
        if rotors or tilts:
            self.exclude(rotors, tilts, t)
        # the model runs on the commands alone (not re-anchored to the measurements: a servo stuck near its
        # command would otherwise never be more than one tick's motion off); a healthy actuator follows the
        # same commands with the same stable lag, so the two stay together
        self._model = (mw, ma)
        return rotors, tilts

    def _optimum_faulty(self, wrench, arms):
        """The pseudo-inverse optimum over the healthy actuators (fault_columns): a stopped rotor contributes
        nothing, a stuck servo's arm only its thrust along its fixed axis, an arm without a healthy rotor is
        left out. Where the pseudo-inverse would make a stuck arm's thrust negative, the least-norm solution
        with the stuck thrusts >= 0 (stuck_least_norm), so that the wrench is still reproduced instead of the
        negative thrust being clamped away."""
        v = self.v
        use = np.ones(v.n_arms, bool) if arms is None else arms
        key = (tuple(use), tuple(self.tilt_ok), tuple(np.round(self.alpha[~self.tilt_ok], 12)))
        if key not in self._fault_pinv:            # the matrix, its layout and its pseudo-inverses
            self._fault_pinv[key] = (*fault_columns(v, self.rotor_ok, self.tilt_ok, self.alpha, use), {})
        M, tilting, stuck, pinvs = self._fault_pinv[key]
        x = stuck_least_norm(wrench[None], M, 2 * len(tilting), pinvs)[0]
        return fault_command(v, self.rotor_ok, self.alpha, x, tilting, stuck)

    def optimum(self, wrench, arms=None):
        """The pseudo-inverse optimum (eq. 15) of ``wrench`` over the arms in the mask ``arms`` (all by
        default): (w* (12,), alpha* (6,)) with alpha* in (-pi, pi]; excluded arms get alpha* = their current
        tilt and w* = 0. Over all arms the singularity bias is added (and w* re-solved at the biased tilts)."""
        v = self.v
        wrench = np.asarray(wrench, dtype=float)
        if self.faulty:
            return self._optimum_faulty(wrench, None if arms is None or arms.all() else arms)
        if arms is None or arms.all():
            w_star, a_star = v._allocate(wrench)
            if self.bias:
                a_star = a_star + self._bias_step * _bias_scale(wrench[:3])        # alpha_bias
                Omega = least_norm(v.A_alpha_trig(*v.rotor_trig(a_star)), wrench)
                w_star = np.sqrt(np.maximum(Omega, 0.0))
            return w_star, a_star
        key = tuple(bool(x) for x in arms)
        if key not in self._pinv_cache:
            cols = np.repeat(arms, 2)
            self._pinv_cache[key] = (cols, np.linalg.pinv(v.A[:, cols]))
        cols, pinv = self._pinv_cache[key]
        u = np.zeros(2 * v.n_arms)
        u[cols] = pinv @ wrench
        u = u.reshape(v.n_arms, 2)
        a_star = np.where(arms, np.arctan2(u[:, 0], u[:, 1]), self.alpha)
        w_star = np.sqrt(np.hypot(u[:, 0], u[:, 1]) / v.rotors_per_arm)[v.arm_rotor]
        return w_star, a_star

    def target(self, wrench=None, wrench_rate=None, dt=0.0):
        """Null-space targets at the current command: (w* (12,), alpha* (6,), unwinding mask (6,), bias on,
        feed-forward rates (18,): how fast those targets move with ``wrench_rate``, zero without it).

        Arms wound beyond +-pi (with unwinding on) take alpha* in (-pi, pi] and their rotors w_min, so
        they turn back with little thrust ("rotor speeds are ramped down to avoid force inversion",
        section 6.4); the others take the optimum of the arms that carry the load (all, or all but the
        unwinding ones) on the turn each is on.
        """
        v = self.v
        wrench = v.wrench(self.omega, self.alpha) if wrench is None else wrench
        if self.eq36:
            return self._target_eq36(wrench)
        unwind = self._unwinding_arms()
        w_full, a_full = self.optimum(wrench)                     # every arm, with the singularity bias
        near_full = self.alpha + wrap_angle(a_full - self.alpha)  # same turn as the arm is on
        if self.transit_angle > 0.0:
            # an arm in transit keeps the goal it chose on entering (on the turn nearest then), following the
            # optimum's motion from there: re-choosing the nearest turn every tick flips its direction as the
            # gap passes pi, and the arm chatters between +-tilt_rate_max
            if self._transit.any():
                goal = np.where(self._transit, self._transit_goal + wrap_angle(a_full - self._transit_goal),
                                near_full)
            else:
                goal = near_full
            gap = np.abs(goal - self.alpha)
            if self._transit.any():
                self._transit &= ~unwind & (gap > self.arrived_tol * 4.0)
            self._transit_goal = goal
            if not unwind.any():
                self._start_transit(gap, wrench)
        else:
            self._transit[:] = False
            self._transit_goal = near_full
        transit = self._transit.copy()
        carry = ~transit                   # unwinding arms stay in the optimum: only they move meanwhile
        if carry.all():
            w_star, a_star = w_full, a_full
        else:
            w_star, a_star = self.optimum(wrench, carry)
        share = self._share(w_star, carry)
        ff = np.zeros(v.n_rotors + v.n_arms)
        if wrench_rate is not None and dt > 0.0 and self.feed_forward:
            ff = self._target_rates(wrench, wrench_rate, dt, carry, w_star, a_star, share)
        every = bool(carry.all())
        bias_on = self.bias and every and not self.faulty
        if every:                          # a_star is a_full: its turn-nearest angles are near_full's
            a_target = near_full
        else:
            a_target = np.where(carry, self.alpha + wrap_angle(a_star - self.alpha), self._transit_goal)
        if unwind.any():
            a_target = np.where(unwind, wrap_angle(a_full), a_target)
            # an arm stays in the unwinding task until it has arrived (not merely until |alpha| < pi)
            done = unwind & (np.abs(a_target - self.alpha) < self.arrived_tol)
            if done.any():
                self._unwinding[done] = False
                unwind = unwind & ~done
        unloaded = unwind | transit
        if unloaded.any():
            w_star = np.where(unloaded.take(v.arm_rotor), v.w_min, w_star)
        w_star = w_star.clip(v.w_min, v.w_max)
        if not unwind.any():
            self._settled = bool(np.abs(w_star - self.omega).max() < self.settle_tol)
        self.share = share
        self.transit = transit
        return w_star, a_target, unwind, bias_on, ff

    def _target_eq36(self, wrench):
        """Eq. (36) as printed (allocation.null_space: eq36), for comparison: one task for every arm, its target
        the pseudo-inverse optimum itself, alpha* in (-pi, pi] (so a wound arm is pulled back: unwinding is
        this same task, with unwinding on), w* the optimum's speeds; no sequential rule, no unloading, no
        transit, no feed-forward."""
        v = self.v
        w_star, a_star = self.optimum(wrench)
        a_target = wrap_angle(a_star) if self.unwinding else self.alpha + wrap_angle(a_star - self.alpha)
        unwind = (np.abs(self.alpha) > np.pi) if self.unwinding else np.zeros(v.n_arms, bool)
        self.transit = np.zeros(v.n_arms, bool)
        self.share = np.ones(v.n_arms)
        return (np.clip(w_star, v.w_min, v.w_max), a_target, unwind, self.bias,
                np.zeros(v.n_rotors + v.n_arms))

    def _start_transit(self, gap, wrench):
        """Put the arm whose efficient tilt jumped furthest (beyond transit_angle), and the arm opposite it if
        its tilt jumped too, into transit, when the other arms can hold the wrench alone (their optimum within
        0.95 w_max): one pair at a time, like the unwinding, for the same reason (measured: four arms in
        transit at once in the cartwheel left two to carry 42 N, and the vehicle was lost)."""
        v, n = self.v, self.v.n_arms
        jumped = (gap > self.transit_angle) & ~self._transit & self.tilt_ok
        if self._transit.any():
            # a pair is in transit: only its other arm may join it
            k = int(np.flatnonzero(self._transit)[0])
            jumped &= np.isin(np.arange(n), [k, (k + n // 2) % n])
        if not jumped.any():
            return
        i = int(np.argmax(np.where(jumped, gap, -1.0)))
        pair = self._transit.copy()
        pair[i] = True
        if n % 2 == 0 and jumped[(i + n // 2) % n]:
            pair[(i + n // 2) % n] = True
        w_rest, _ = self.optimum(wrench, ~pair)
        if np.max(w_rest[~pair[v.arm_rotor]]) <= 0.95 * v.w_max:
            self._transit = pair

    def _share(self, w_star, arms):
        """How much of the load each arm carries in the optimum, as 0..1: 0 below SHARE_LO of the mean
        squared speed of the carrying arms, 1 above SHARE_LO + SHARE_SPAN (0 for the others)."""
        v = self.v
        T = (w_star ** 2).reshape(v.rotors_per_arm, v.n_arms).sum(axis=0)    # rotor j is on arm j mod n
        if not arms.any():
            return T * 0.0
        every = arms.all()
        share = ((T / max(T.mean() if every else T[arms].mean(), 1e-12) - SHARE_LO) / SHARE_SPAN).clip(0.0, 1.0)
        return share if every else np.where(arms, share, 0.0)

    def _target_rates(self, wrench, wrench_rate, dt, arms, w_star, a_star, share):
        """Rates at which the optimum of the carrying arms moves when the wrench changes at ``wrench_rate``
        (finite difference over one tick). An arm's tilt feed-forward fades out as its share of the thrust
        vanishes (below 0.5 of the mean, to zero at 0.2): there its optimal tilt is ill-defined (its whole
        force projects to nothing, e.g. arms 2 and 5 at 90 deg roll) and jumps by up to pi."""
        v = self.v
        every = arms.all()
        w1, a1 = self.optimum(wrench + wrench_rate * dt, None if every else arms)
        ff_a = (wrap_angle(a1 - a_star) / dt * share).clip(-self.tilt_rate_max, self.tilt_rate_max)
        # rotors: only where the optimum lies inside the speed limits at both ends (a clamped target does not move)
        inside = (np.minimum(w1, w_star) > v.w_min) & (np.maximum(w1, w_star) < v.w_max)
        ff_w = np.where(inside if every else arms.take(v.arm_rotor) & inside,
                        ((w1 - w_star) / dt).clip(-self.acc_max, self.acc_max), 0.0)
        return np.concatenate([ff_w, ff_a if every else np.where(arms, ff_a, 0.0)])

    def _unwinding_arms(self) -> np.ndarray:
        """Arms to unwind now: the first wound arm (|alpha| > pi) and the arm opposite it if wound too.

        Sequential on purpose: unloading more than an opposite pair can leave too little thrust to hover
        (four arms of 2 x 11 N cannot be unloaded at once with m g = 41.9 N), and the projection onto the
        null space then stalls every arm half-way (measured: four arms stuck at 6.25 rad). The paper saw
        sequential unwinding emerge (section 6.4); here it is the rule.

        In quiet flight only: a pair starts when the low-pass filtered (time constant unwinding_quiet_time)
        magnitude of the requested force rate is below unwinding_max_force_rate, and gives up (takes its
        load again, on the turn it is on) when it exceeds twice that. Unloading a third of the thrust in the
        middle of a flip, where the force turns at ~150 N/s in the body frame, lost the pitch flip (g)
        (0.29 m off, 21 deg); the paper's roll flip also unwinds only after the flip (section 6.4).
        """
        if not self.unwinding:
            self._unwinding[:] = False
            return self._unwinding.copy()
        if self._unwinding.any() and self.force_rate_filtered > 2.0 * self.unwind_rate_max:
            self._unwinding[:] = False          # a manoeuvre began: the pair takes its load again
        quiet = self.force_rate_filtered < self.unwind_rate_max and not self._transit.any()
        if not self._unwinding.any() and quiet:
            wound = (np.abs(self.alpha) > np.pi) & self.tilt_ok     # a stuck servo cannot unwind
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

    def preferred_rates(self, dt, wrench=None, wrench_rate=None):
        """u* of eq. (36): toward the targets at v_omega / v_alpha, plus the rates at which the targets
        themselves move (the feed-forward of :meth:`target`; eq. (36) has no such term, and without it the
        efficient configuration falls behind any manoeuvre faster than v_alpha: in the pitch flip (g) the
        tilts lagged alpha* by 0.5 rad and saturated at the rate limit where the force passes -z_B). The
        direction of (x* - x) is kept (scaled so that its largest entry moves at v) rather than taking the
        sign of each entry: a per-entry sign can point straight out of the null space and stall (measured:
        four wound arms stopped at 6.2 rad)."""
        v = self.v
        w_t, a_t, unwind, bias_on, ff = self.target(wrench, wrench_rate, dt)
        if self.eq36:
            # sign(x* - x) v entry by entry (the last step closes the gap rather than overshooting it)
            u = np.zeros(v.n_rotors + v.n_arms)
            if self.efficient or self.unwinding:
                d_a, d_w = a_t - self.alpha, w_t - self.omega
                u[v.n_rotors:] = np.sign(d_a) * np.minimum(self.v_alpha, np.abs(d_a) / dt)
                u[:v.n_rotors] = np.sign(d_w) * np.minimum(self.v_omega, np.abs(d_w) / dt)
            return u, bool(unwind.any()), bias_on
        transit = self.transit
        if unwind.any():
            # while a pair unwinds only it moves in the null space: the efficient-configuration targets of the
            # others belong to the configuration after the unwinding and would fight it
            u, arms = np.zeros_like(ff), unwind
        else:
            u, arms = ff.copy(), ~transit & np.full(v.n_arms, self.efficient)
        arms = arms & self.tilt_ok
        rotors = (arms | transit).take(v.arm_rotor) & self.rotor_ok
        d = a_t - self.alpha
        u[v.n_rotors:] += self._toward(d if arms.all() else np.where(arms, d, 0.0), self.v_alpha, dt)
        if transit.any():
            # an arm in transit carries (almost) nothing: it turns at the transit rate, arm by arm
            u[v.n_rotors:] += np.where(transit, np.sign(d) * np.minimum(self.transit_rate, np.abs(d) / dt), 0.0)
        d = w_t - self.omega
        u[:v.n_rotors] += self._toward(d if rotors.all() else np.where(rotors, d, 0.0), self.v_omega, dt)
        if self.faulty:                          # an excluded actuator has no rate (nor feed-forward)
            u[:v.n_rotors] = np.where(self.rotor_ok, u[:v.n_rotors], 0.0)
            u[v.n_rotors:] = np.where(self.tilt_ok, u[v.n_rotors:], 0.0)
        return u, bool(unwind.any()), bias_on

    @staticmethod
    def lead_time(tau: float, dt: float) -> float:
        """How far ahead of the integrated command a first-order actuator (time constant tau) must be
        commanded over a tick of dt for it to arrive at that command at the tick's end, having started on
        the previous one while the command ramps: the held command c = x_k + L u with L = dt / (1 - e^-dt/tau),
        i.e. x_(k+1) + (L - dt) u (the exact step of the actuator's discrete model; 0 for tau = 0)."""
        return dt / -np.expm1(-dt / tau) - dt if tau > 0.0 else 0.0

    def commands(self, rates, dt):
        """The commands to send for the integrated (w_c, alpha_c) and the rates that led there: with lag
        compensation each is led by its actuator's lead time (rotor commands kept in [w_min, w_max])."""
        n, (tau_w, tau_a) = self.v.n_rotors, self.lag
        omega = self.omega + _lead(tau_w, dt) * rates[:n] if tau_w > 0.0 else self.omega
        alpha = self.alpha + _lead(tau_a, dt) * rates[n:] if tau_a > 0.0 else self.alpha
        return omega.clip(self.v.w_min, self.v.w_max), alpha

    def step(self, wrench_rate, dt: float) -> AllocationResult:
        """One control tick: rates for ``wrench_rate`` (6,: N/s, N m/s), saturated, integrated over dt."""
        if self.omega is None:
            raise RuntimeError("DifferentialAllocator.step before reset(omega, alpha)")
        wd = check_vector(wrench_rate, 6, "wrench_rate")
        if self.compiled and not self.faulty and not self.eq36:
            try:
                return self._step_compiled(wd, dt)
            except TypeError:                    # a state array of another type (the kernel ran nothing)
                pass
        v = self.v
        force_rate = math.sqrt(wd[:3].dot(wd[:3]))
        if self.quiet_time > 0.0:
            k = _decay(self.quiet_time, dt)
            self.force_rate_filtered = k * self.force_rate_filtered + (1.0 - k) * force_rate
        else:
            self.force_rate_filtered = force_rate
        # the intended wrench integrates the requests; a finite step along the (linear) rates misses it
        # at second order, and k_wrench pulls the commanded wrench back so that the misses do not add up
        sin, cos = v.rotor_trig(self.alpha)              # the current tilts' terms, for both matrices
        current = v.A_alpha_trig(sin, cos) @ (self.omega * self.omega)   # once per tick: also the tasks' input
        correction = self.k_wrench * (self.wrench_intended - current)
        self.wrench_intended = self.wrench_intended + wd * dt
        wd = wd + correction
        A_t = _differential(v, self.omega, sin, cos)
        u_star, unwinding, bias_on = self.preferred_rates(dt, current, wd)
        # the tilts of arms in transit are not free: they turn at their preferred rate (the primary task would
        # otherwise hold them to make the force its rotors at w_min can hardly make), the rest realises wd
        every = not self.transit.any() and not self.faulty
        if every:
            # column-major, like A_t[:, free] (numpy lays out such a selection so): the products below then
            # run through the same BLAS kernels, with the same rounding, as on the general path
            A_f = np.asfortranarray(A_t)
            AW = A_f * self._W_inv
        else:
            free = np.ones(v.n_rotors + v.n_arms, bool)
            free[v.n_rotors:] = ~self.transit & self.tilt_ok
            free[:v.n_rotors] = self.rotor_ok
            A_f = A_t[:, free]
            AW = A_f * self._W_inv[free]
        M, rhs = AW @ A_f.T, wd - A_t @ u_star
        lam = solve(M, rhs)
        if lam is None:                           # every rotor at rest: A_tilde has lost rank
            lam = np.linalg.lstsq(M, rhs, rcond=None)[0]
        if every:
            u = u_star + AW.T @ lam
        else:
            u = u_star.copy()
            u[free] += AW.T @ lam
        # saturate the rates, then the speeds they integrate to
        n = v.n_rotors
        acc_sat = np.abs(u[:n]) > self.acc_max
        tilt_sat = np.abs(u[n:]) > self.tilt_rate_max
        u[:n] = u[:n].clip(-self.acc_max, self.acc_max)
        u[n:] = u[n:].clip(-self.tilt_rate_max, self.tilt_rate_max)
        omega = self.omega + u[:n] * dt
        speed_sat = ((omega <= v.w_min) | (omega >= v.w_max)) & self.rotor_ok
        omega = omega.clip(v.w_min, v.w_max)
        if self.faulty:
            omega = np.where(self.rotor_ok, omega, 0.0)       # a stopped rotor stays stopped
        u[:n] = (omega - self.omega) / dt
        self.omega, self.alpha = omega, self.alpha + u[n:] * dt
        err = wd - A_t @ u
        cmd_omega, cmd_alpha = self.commands(u, dt)
        self._sent = (cmd_omega, cmd_alpha.copy())
        sin, cos = v.rotor_trig(self.alpha)              # the new tilts', for the two figures
        return AllocationResult(
            omega=cmd_omega, alpha=cmd_alpha.copy(), rates=u,
            rotor_speed_saturated=speed_sat, rotor_acceleration_saturated=acc_sat, tilt_rate_saturated=tilt_sat,
            efficient_active=self.efficient and not unwinding, unwinding_active=unwinding,
            bias_active=bias_on and self.efficient and not unwinding, force_rate_error=math.sqrt(err[:3].dot(err[:3])),
            torque_rate_error=math.sqrt(err[3:].dot(err[3:])),
            condition_number=v.condition_of(v.A_alpha_trig(sin, cos)),
            force_efficiency=v.force_efficiency_trig(self.omega, sin, cos))

    def _step_compiled(self, wd, dt: float) -> AllocationResult:
        """:meth:`step` by kernels.allocator_tick (healthy actuators, the projected null space)."""
        v, K = self.v, compiled_kernels()
        if self._pinvs is None:
            self._pinvs = self._subset_pinvs()
        (self.omega, self.alpha, u, cmd_omega, cmd_alpha, speed_sat, acc_sat, tilt_sat, unwinding, bias_on,
         force_err, torque_err, condition, efficiency, self.force_rate_filtered, self.wrench_intended, self._settled,
         self.share, self.transit) = K.allocator_tick(
            self._kernel_config(dt), self._pinvs, v._A_lat, v._A_ver, v.arm_rotor, v._rotor_lat, v._rotor_up,
            self._W_inv, self._bias_step, self.omega, self.alpha, self.wrench_intended, self._unwinding, self._transit,
            self._transit_goal, float(self.force_rate_filtered), bool(self._settled), wd, float(dt))
        self._sent = (cmd_omega, cmd_alpha.copy())
        return AllocationResult(
            omega=cmd_omega, alpha=cmd_alpha, rates=u, rotor_speed_saturated=speed_sat,
            rotor_acceleration_saturated=acc_sat, tilt_rate_saturated=tilt_sat,
            efficient_active=self.efficient and not unwinding, unwinding_active=unwinding,
            bias_active=bias_on and self.efficient and not unwinding, force_rate_error=force_err,
            torque_rate_error=torque_err, condition_number=condition, force_efficiency=efficiency)


# Per-tick constants, kept per (tau, dt): the tick is nearly always the same length (a few in real time).
@functools.lru_cache(maxsize=64)
def _decay(tau: float, dt: float) -> float:
    """e^(-dt / tau)."""
    return float(np.exp(-dt / tau))


@functools.lru_cache(maxsize=64)
def _lead(tau: float, dt: float) -> float:
    """DifferentialAllocator.lead_time(tau, dt)."""
    return float(DifferentialAllocator.lead_time(tau, dt))
