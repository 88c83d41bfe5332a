"""State estimation (paper sections 5.2-5.3, Fig. 11): an error-state EKF fusing mocap poses with the
IMU, and Savitzky-Golay acceleration estimates. Pure numpy/scipy, no rclpy.

Interface: ``predict(imu)`` for every IMU sample, ``correct(pose)`` for every mocap pose; both return
whether the input was used (anything invalid is dropped and counted, never propagated).

EKF
---
Nominal state: position p and velocity v (world ENU), attitude R_WB, accelerometer bias b_a and
gyroscope bias b_g (body). Error state (15): dp, dv, dtheta (body, R = R_hat Exp(dtheta)), db_a, db_g.
IMU model: f_m = R^T (a - g_W) + b_a + n_a, w_m = omega + b_g + n_g; biases are random walks.
Propagation between two samples: the attitude turns by their mean rate; each sample's specific force is
rotated with the attitude at its own time and the world acceleration taken linear between them; the
error covariance with the step's Jacobian F (checked against finite differences in the tests) and
Q = G Q_c G^T dt from the noise densities.
Mocap: z = (p + n_p, R Exp(n_theta)); innovation (z_p - p, Log(R^T z_R)), Joseph-form update.

Latency: a pose is stamped when it was measured and arrives later. The filter keeps the states and
covariances of the last estimator.buffer_time seconds of IMU samples; a pose is applied at the state
of its own stamp and the later IMU samples are propagated again (a delay-compensated filter).

Robustness: a pose whose normalised innovation squared exceeds estimator.outlier_chi2_threshold is
rejected and counted; estimator.outlier_reset_count consecutive rejections (a persistent offset) reset
the filter to the mocap pose at the pose's own time, in motion: the velocity is kept and corrected by the
growth of the rejected poses' innovations, the covariance opened, the later IMU samples propagated again
(counted in ``resets``). IMU samples beyond any sensor's range are
dropped like non-finite ones. Without mocap the filter coasts on the IMU
(state COASTING after coast_after, INVALID after invalid_after). When poses return after a dropout the
*published* estimate blends from the coasted one into the corrected one over reentry_blend_time
(exponentially), so it does not jump; the filter itself corrects at once.

Savitzky-Golay (section 5.3)
----------------------------
Over the last estimator.savgol_window IMU samples, the least-squares polynomial of the given order,
evaluated at the newest sample (pos = window - 1: causal, one-sided): the smoothed specific force
(-> world acceleration) and the derivative of the angular-velocity fit (angular acceleration). The
published angular velocity is the bias-corrected gyro itself (no smoothing lag).
``savgol_delay`` is the group delay of the smoother at low frequency, from its coefficients.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from tiltrotor_ros.core import compiled_kernels, shaped, so3

__all__ = ["ErrorStateEKF", "ImuMeasurement", "PoseMeasurement", "SavitzkyGolay", "EstimatorOutput",
           "Estimator", "STATE_INITIALIZING", "STATE_VALID", "STATE_COASTING", "STATE_INVALID"]

STATE_INITIALIZING, STATE_VALID, STATE_COASTING, STATE_INVALID = 0, 1, 2, 3


def _skew(v):
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


_exp, _log = so3.exp, so3.log
_I3, _I15 = np.eye(3), np.eye(15)


@dataclass(frozen=True)
class ImuMeasurement:
    """One IMU sample: its stamp (ns), the specific force (body, m/s^2) and the angular rate (body, rad/s)."""

    stamp_ns: int
    accel: np.ndarray   # specific force, body, m/s^2
    gyro: np.ndarray    # rad/s


@dataclass(frozen=True)
class PoseMeasurement:
    """One mocap pose: the time it was measured (ns), the position (world ENU, m, (3,)) and the attitude R_WB (3x3)."""

    stamp_ns: int       # measurement time
    position: np.ndarray
    R: np.ndarray


class SavitzkyGolay:
    """Causal Savitzky-Golay smoother and differentiator over a window of samples (uniform dt)."""

    def __init__(self, window: int, order: int, dt: float):
        if order >= window:
            raise ValueError(f"Savitzky-Golay order {order} must be below the window {window}")
        # weights for samples oldest..newest: the rows of the least-squares fit of c_0 + c_1 s + ... + c_p s^p
        # to the window, s the sample's offset from the newest (s = 0 there: c_0 the value, c_1 / dt the slope)
        fit = np.linalg.pinv(np.vander(np.arange(1.0 - window, 1.0), order + 1, increasing=True))
        self.c0, self.c1 = fit[0].copy(), fit[1] / dt if order >= 1 else np.zeros(window)
        self.window, self.dt = window, dt
        self.buf: deque = deque(maxlen=window)
        k = np.arange(window)[::-1]          # samples back from the newest
        self.delay = round(float((k * self.c0).sum() / self.c0.sum() * dt), 12) + 0.0    # no -0.0 of rounding

    def push(self, x: np.ndarray):
        """Append one sample (a full window drops its oldest)."""
        self.buf.append(np.asarray(x, float))

    def ready(self) -> bool:
        """Whether the window is full (the fit is used only then)."""
        return len(self.buf) == self.window

    def value(self) -> np.ndarray:
        """The fit's value at the newest sample; the newest sample itself until the window is full."""
        return self.c0 @ np.array(self.buf) if self.ready() else self.buf[-1]

    def derivative(self) -> np.ndarray:
        """The fit's derivative at the newest sample (the samples' unit per s); zeros until the window is full."""
        return self.c1 @ np.array(self.buf) if self.ready() else np.zeros_like(self.buf[-1])


@dataclass
class _Snapshot:
    stamp_ns: int
    p: np.ndarray
    v: np.ndarray
    R: np.ndarray
    ba: np.ndarray
    bg: np.ndarray
    P: np.ndarray
    imu: ImuMeasurement


class ErrorStateEKF:
    """The error-state EKF. Its propagation and correction run compiled (core/kernels.py ekf_propagate,
    ekf_update) while ``compiled`` is set; the numpy methods (``_propagate_numpy``, ``_update_numpy``) are the
    reference the kernels are tested against, and take inputs that are not float64 vectors."""

    compiled = True

    def __init__(self, *, accel_noise, gyro_noise, accel_bias_rw, gyro_bias_rw, pos_std, att_std,
                 gravity=9.81, buffer_time=0.5, init_bias_std=(0.1, 0.01)):
        self.g = np.array([0.0, 0.0, -gravity])
        self.Qc = np.diag(np.concatenate([np.full(3, accel_noise ** 2), np.full(3, gyro_noise ** 2),
                                          np.full(3, accel_bias_rw ** 2), np.full(3, gyro_bias_rw ** 2)]))
        self.Rm = np.diag(np.concatenate([np.full(3, pos_std ** 2), np.full(3, att_std ** 2)]))
        self.H = np.zeros((6, 15))
        self.H[0:3, 0:3] = np.eye(3)
        self.H[3:6, 6:9] = np.eye(3)
        # the noise Jacobian of a step (_propagate) but its velocity block, which depends on the attitude
        self._G = np.zeros((15, 12))
        self._G[6:9, 3:6] = -np.eye(3)
        self._G[9:12, 6:9] = np.eye(3)
        self._G[12:15, 9:12] = np.eye(3)
        self.buffer_ns = int(buffer_time * 1e9)
        self.init_bias_std = init_bias_std
        self.initialized = False
        self.hist: deque[_Snapshot] = deque()
        if self.compiled:
            compiled_kernels()               # compiled (or loaded) now, not in the first tick

    # ------------------------------------------------------------------ state
    def initialize(self, pose: PoseMeasurement, imu: ImuMeasurement | None):
        """Start the filter at ``pose``, at rest: zero velocity and biases, the start-up covariance (3 sigma of the
        mocap noise for position and attitude, 0.1 m/s for velocity, init_bias_std for the biases), stamped at
        ``imu`` (at the pose without one), with an empty history."""
        self.p, self.v, self.R = pose.position.copy(), np.zeros(3), pose.R.copy()
        self.ba, self.bg = np.zeros(3), np.zeros(3)
        sp, sa = np.sqrt(self.Rm[0, 0]), np.sqrt(self.Rm[3, 3])
        sba, sbg = self.init_bias_std
        self.P = np.diag(np.concatenate([np.full(3, (3 * sp) ** 2), np.full(3, 0.1 ** 2), np.full(3, (3 * sa) ** 2),
                                         np.full(3, sba ** 2), np.full(3, sbg ** 2)]))
        self.stamp_ns = pose.stamp_ns if imu is None else imu.stamp_ns
        self.last_imu = imu
        self.hist.clear()
        self.initialized = True

    def _propagate(self, prev: ImuMeasurement, cur: ImuMeasurement):
        """:meth:`_propagate_numpy`, compiled where it can be."""
        if self.compiled and shaped((3,), prev.accel, prev.gyro, cur.accel, cur.gyro):
            try:
                self.p, self.v, self.R, self.P = compiled_kernels().ekf_propagate(
                    self.p, self.v, self.R, self.ba, self.bg, self.P, self.Qc, self._G, self.g, prev.accel,
                    prev.gyro, cur.accel, cur.gyro, (cur.stamp_ns - prev.stamp_ns) * 1e-9)
            except TypeError:                # not float64 arrays: the numpy path converts them
                pass
            else:
                self.stamp_ns = cur.stamp_ns
                return
        self._propagate_numpy(prev, cur)

    def _propagate_numpy(self, prev: ImuMeasurement, cur: ImuMeasurement):
        """Propagate the nominal state and the error covariance from sample ``prev`` to ``cur``.

        The attitude turns by the mean bias-corrected rate; each sample's specific force is rotated into
        the world with the attitude *at its own time* (R at the start for ``prev``, R Exp(w dt) for
        ``cur``) and the world acceleration is taken linear over the interval (trapezoid for v, the exact
        double integral of a linear ramp for p). Rotating the interval's mean force with the start attitude
        instead leaves an error of about |f| |w| dt / 2 (0.05 m/s^2 at 1.2 rad/s on trajectory (c)) that
        is systematic over a turn; the filter, confident in its model, then gates every pose out.
        """
        dt = (cur.stamp_ns - prev.stamp_ns) * 1e-9
        f0 = prev.accel - self.ba
        f1 = cur.accel - self.ba
        w = 0.5 * (prev.gyro + cur.gyro) - self.bg
        R = self.R
        E = _exp(w * dt)
        R1 = R @ E
        a0 = R @ f0 + self.g
        a1 = R1 @ f1 + self.g
        self.p = self.p + self.v * dt + (a0 / 3.0 + a1 / 6.0) * dt * dt
        self.v = self.v + 0.5 * (a0 + a1) * dt
        self.R = R1
        # error-state Jacobian of that step (right perturbations R = R_hat Exp(dtheta) at the start)
        S0, S1 = _skew(f0), _skew(E @ f1)
        F = _I15.copy()
        F[0:3, 3:6] = _I3 * dt
        F[0:3, 6:9] = -R @ (S0 / 3.0 + S1 / 6.0) * dt * dt
        F[0:3, 9:12] = -(R / 3.0 + R1 / 6.0) * dt * dt
        F[3:6, 6:9] = -0.5 * R @ (S0 + S1) * dt
        F[3:6, 9:12] = -0.5 * (R + R1) * dt
        Jr = _I3 - 0.5 * _skew(w * dt)                 # right Jacobian of Exp(w dt), to first order
        RfJ = R1 @ _skew(f1) @ Jr * dt                 # d a1 / d bg (a1 through R1 = R Exp((w - bg) dt))
        F[0:3, 12:15] = RfJ * dt * dt / 6.0
        F[3:6, 12:15] = 0.5 * RfJ * dt
        F[6:9, 6:9] = E.T
        F[6:9, 12:15] = -Jr * dt
        G = self._G.copy()
        G[3:6, 0:3] = -0.5 * (R + R1)
        self.P = F @ self.P @ F.T + G @ self.Qc @ G.T * dt
        self.P = 0.5 * (self.P + self.P.T)
        self.stamp_ns = cur.stamp_ns

    def _snapshot(self, imu):
        return _Snapshot(imu.stamp_ns, self.p.copy(), self.v.copy(), self.R.copy(), self.ba.copy(), self.bg.copy(),
                         self.P.copy(), imu)

    def predict(self, imu: ImuMeasurement):
        """Propagate from the previous IMU sample to ``imu`` (the first sample only sets the time), keep a snapshot of
        the state at it and drop the snapshots older than buffer_time before it."""
        if self.last_imu is not None:
            self._propagate(self.last_imu, imu)
        else:
            self.stamp_ns = imu.stamp_ns
        self.last_imu = imu
        self.hist.append(self._snapshot(imu))
        while self.hist and self.hist[0].stamp_ns < imu.stamp_ns - self.buffer_ns:
            self.hist.popleft()

    def innovation(self, pose: PoseMeasurement):
        """(r, S, nis) of ``pose`` against the current state: the residual r (6,) = (z_p - p (world, m), Log(R^T z_R)
        (body, rad)), its covariance S (6, 6) and the normalised innovation squared r^T S^-1 r."""
        r = np.concatenate([pose.position - self.p, _log(self.R.T @ pose.R)])
        S = self.H @ self.P @ self.H.T + self.Rm
        return r, S, float(r @ np.linalg.solve(S, r))

    def _update(self, r, S):
        """:meth:`_update_numpy`, compiled where it can be."""
        if self.compiled:
            try:
                self.p, self.v, self.R, self.ba, self.bg, self.P = compiled_kernels().ekf_update(
                    self.p, self.v, self.R, self.ba, self.bg, self.P, self.H, self.Rm, r, S)
                return
            except TypeError:
                pass
        self._update_numpy(r, S)

    def _update_numpy(self, r, S):
        """The Kalman correction by the innovation r (6,) of covariance S (Joseph form)."""
        K = self.P @ self.H.T @ np.linalg.inv(S)
        dx = K @ r
        self.p = self.p + dx[0:3]
        self.v = self.v + dx[3:6]
        self.R = self.R @ _exp(dx[6:9])
        self.ba = self.ba + dx[9:12]
        self.bg = self.bg + dx[12:15]
        IKH = np.eye(15) - K @ self.H
        self.P = IKH @ self.P @ IKH.T + K @ self.Rm @ K.T

    def rewind_to(self, stamp_ns) -> int | None:
        """Restore the newest snapshot taken at or before ``stamp_ns`` (a pose between two IMU samples, or
        just after the newest, is applied at the sample before it); index into the history, None if the
        history does not reach back that far."""
        for i in range(len(self.hist) - 1, -1, -1):
            if self.hist[i].stamp_ns <= stamp_ns:
                s = self.hist[i]
                self.p, self.v, self.R, self.ba, self.bg, self.P = s.p.copy(), s.v.copy(), s.R.copy(), \
                    s.ba.copy(), s.bg.copy(), s.P.copy()
                self.stamp_ns = s.stamp_ns
                return i
        return None

    def replay_from(self, i: int):
        """After a correction at snapshot i: refresh it and propagate through the later samples again."""
        self.hist[i] = self._snapshot(self.hist[i].imu)
        for k in range(i + 1, len(self.hist)):
            self._propagate(self.hist[k - 1].imu, self.hist[k].imu)
            self.hist[k] = self._snapshot(self.hist[k].imu)
        self.last_imu = self.hist[-1].imu


@dataclass
class EstimatorOutput:
    """The published estimate at the newest IMU sample (Estimator.output): position and velocity (world ENU, m, m/s),
    attitude R_WB, angular velocity (body, rad/s), acceleration (world, m/s^2), angular acceleration (body, rad/s^2),
    the error covariance, the STATE_* validity, the time since the last applied pose (s) and the bias estimates
    (body, m/s^2 and rad/s)."""

    stamp_ns: int
    p: np.ndarray
    v: np.ndarray
    R: np.ndarray
    omega: np.ndarray          # body, bias-corrected
    accel_world: np.ndarray    # SG-smoothed, bias-corrected, gravity removed
    psi: np.ndarray            # SG angular acceleration, body
    P: np.ndarray              # 15 x 15 error covariance
    state: int
    time_since_mocap: float
    accel_bias: np.ndarray
    gyro_bias: np.ndarray


@dataclass
class Counters:
    """The Estimator's counts: IMU samples and poses received, poses rejected as outliers, inputs dropped as invalid
    (and the count per reason), filter resets, and the last pose's normalised innovation squared."""

    imu_received: int = 0
    mocap_received: int = 0
    mocap_rejected_outliers: int = 0
    messages_dropped_invalid: int = 0
    resets: int = 0
    last_nis: float = 0.0
    drop_reasons: dict = field(default_factory=dict)


class Estimator:
    """EKF + Savitzky-Golay with input checks, outlier gate, dropout handling and output blending."""

    def __init__(self, params):
        e = params.section("estimator")
        rate = params["sim.imu_rate"]
        self.ekf = ErrorStateEKF(accel_noise=e["accel_noise_density"], gyro_noise=e["gyro_noise_density"],
                                 accel_bias_rw=e["accel_bias_random_walk"], gyro_bias_rw=e["gyro_bias_random_walk"],
                                 pos_std=e["mocap_position_std"], att_std=e["mocap_attitude_std"],
                                 gravity=params["vehicle.gravity"], buffer_time=e["buffer_time"])
        self.sg_acc = SavitzkyGolay(e["savgol_window"], e["savgol_order"], 1.0 / rate)
        self.sg_gyr = SavitzkyGolay(e["savgol_window"], e["savgol_order"], 1.0 / rate)
        self.gate = e["outlier_chi2_threshold"]
        self.reset_count = e["outlier_reset_count"]
        self.coast_ns, self.invalid_ns = int(e["coast_after"] * 1e9), int(e["invalid_after"] * 1e9)
        self.blend_tau = e["reentry_blend_time"]
        self.align_at_rest = e["align_at_rest"]
        self.max_future_ns = int(e["max_future"] * 1e9)
        self.max_jump = e["reentry_max_jump"]
        # a finite sample beyond any IMU's range (an ADIS16448 measures +-18 g, +-1000 deg/s) is corrupt
        self.accel_limit, self.gyro_limit = 50.0 * params["vehicle.gravity"] + 1.0, 40.0
        self.pose_tolerance_ns = int(2e9 / rate)   # a pose up to two IMU periods ahead of the newest sample
        self._future_drops = 0
        self._last_imu_ns = None
        self._early_poses: list = []
        self.counters = Counters()
        self._consecutive_outliers = 0
        self._rejected: list = []          # (stamp, position innovation) of the consecutive rejected poses
        self._last_mocap_ns = None
        self._pending_pose = None        # first pose, waiting for an IMU sample to start the filter
        self._offset_p = np.zeros(3)      # published - filter, decays after a re-entry
        self._offset_theta = np.zeros(3)

    @property
    def savgol_delay(self) -> float:
        """Group delay of the Savitzky-Golay smoother at low frequency, s."""
        return self.sg_acc.delay

    def _drop(self, reason):
        self.last_drop = reason
        self.counters.messages_dropped_invalid += 1
        self.counters.drop_reasons[reason] = self.counters.drop_reasons.get(reason, 0) + 1
        return False

    # ------------------------------------------------------------------ inputs
    def predict(self, imu: ImuMeasurement) -> bool:
        """Take one IMU sample: checked (finite, within the sensor's range, stamped after the last one), fed to the
        smoothers and propagated (before the first pose the smoothers only; the filter starts on the first sample after
        it), then the poses that were ahead of it and are now due are applied. Whether it was used; a dropped sample is
        counted with its reason."""
        self.counters.imu_received += 1
        if not (np.all(np.isfinite(imu.accel)) and np.all(np.isfinite(imu.gyro))):
            return self._drop("imu non-finite")
        if np.abs(imu.accel).max() > self.accel_limit or np.abs(imu.gyro).max() > self.gyro_limit:
            return self._drop("imu beyond the sensor range")
        last = self._last_imu_ns          # also before the filter starts: the SG buffers take every sample
        if last is not None and imu.stamp_ns == last:
            return self._drop("imu duplicate stamp")
        if last is not None and imu.stamp_ns < last:
            return self._drop("imu out of order")
        if last is not None and imu.stamp_ns - last > self.max_future_ns:
            self._future_drops += 1
            if self._future_drops < self.reset_count:
                return self._drop("imu stamp too far in the future")
            # time really moved on (an IMU gap): restart the propagation and the smoothers from this
            # sample (the Savitzky-Golay coefficients assume even spacing; the history spans the gap)
            self.ekf.last_imu = None
            self.ekf.hist.clear()
            self.sg_acc.buf.clear()
            self.sg_gyr.buf.clear()
            if self.ekf.initialized:
                self.ekf.P[3:9, 3:9] += np.eye(6) * 1.0
        self._future_drops = 0
        self._last_imu_ns = imu.stamp_ns
        self.sg_acc.push(imu.accel)
        self.sg_gyr.push(imu.gyro)
        if not self.ekf.initialized:
            if self._pending_pose is not None:
                self.ekf.initialize(self._pending_pose, imu)
                if self.align_at_rest:
                    # at rest f_m = -R^T g_W + b_a and w_m = b_g (plus noise): the first sample's biases
                    self.ekf.ba = imu.accel + self._pending_pose.R.T @ self.ekf.g
                    self.ekf.bg = imu.gyro.copy()
                self.ekf.predict(imu)
                self._last_mocap_ns = self._pending_pose.stamp_ns
                self._pending_pose = None
            return True
        self.ekf.predict(imu)
        self._decay_offset((imu.stamp_ns - last) * 1e-9 if last is not None else 0.0)
        if self._early_poses:
            due = [q for q in self._early_poses if q.stamp_ns <= imu.stamp_ns + self.pose_tolerance_ns]
            self._early_poses = [q for q in self._early_poses if q.stamp_ns > imu.stamp_ns + self.pose_tolerance_ns]
            for q in due:
                self.counters.mocap_received -= 1      # counted when it first came
                self.correct(q)
        return True

    def correct(self, pose: PoseMeasurement) -> bool:
        """Take one mocap pose: checked (finite, a rotation, neither stale, duplicate, out of order nor too far in the
        future), gated on its normalised innovation, and applied at its own stamp with the later IMU samples
        propagated again. A first pose waits for an IMU sample to start the filter, one slightly ahead of the newest
        sample for the samples of its time. False when it is dropped or rejected as an outlier (reset_count
        rejections in a row reset the filter to it: True)."""
        self.counters.mocap_received += 1
        if not (np.all(np.isfinite(pose.position)) and np.all(np.isfinite(pose.R))):
            return self._drop("mocap non-finite")
        if abs(np.linalg.det(pose.R) - 1.0) > 1e-3:
            return self._drop("mocap attitude is not a rotation")
        if not self.ekf.initialized:
            self._pending_pose = pose
            return True
        newest = self.ekf.hist[-1].stamp_ns if self.ekf.hist else self.ekf.stamp_ns
        if pose.stamp_ns > newest + self.max_future_ns:
            return self._drop("mocap stamp in the future")
        if pose.stamp_ns > newest + self.pose_tolerance_ns:
            self._early_poses.append(pose)        # the IMU samples of its time are still on their way
            return True
        if not self.ekf.hist or pose.stamp_ns < self.ekf.hist[0].stamp_ns:
            return self._drop("mocap stale (older than the buffer)")
        if self._last_mocap_ns is not None and pose.stamp_ns <= self._last_mocap_ns:
            return self._drop("mocap duplicate or out of order")
        before = self._filter_pose()
        i = self.ekf.rewind_to(pose.stamp_ns)        # found: the stale check above guarantees it
        r, S, nis = self.ekf.innovation(pose)
        self.counters.last_nis = nis
        if nis > self.gate:
            self.counters.mocap_rejected_outliers += 1
            self._consecutive_outliers += 1
            self._rejected.append((pose.stamp_ns, r[0:3].copy()))
            if self._consecutive_outliers >= self.reset_count:
                self._reset_to(pose, i)
                return True
            self._restore_newest()
            return False
        self._consecutive_outliers = 0
        self._rejected.clear()
        coasted = self._last_mocap_ns is not None and pose.stamp_ns - self._last_mocap_ns > self.coast_ns
        self.ekf._update(r, S)
        self.ekf.replay_from(i)
        self._last_mocap_ns = pose.stamp_ns
        if coasted and self.blend_tau > 0:
            # blend the published estimate from where it was into the corrected one
            p_now, R_now = self._filter_pose()
            self._offset_p = before[0] - p_now + self._offset_p
            self._offset_theta = _log(R_now.T @ before[1] @ _exp(self._offset_theta))
        return True

    def _restore_newest(self):
        s = self.ekf.hist[-1]
        self.ekf.p, self.ekf.v, self.ekf.R, self.ekf.ba, self.ekf.bg, self.ekf.P = s.p.copy(), s.v.copy(), s.R.copy(), \
            s.ba.copy(), s.bg.copy(), s.P.copy()
        self.ekf.stamp_ns = s.stamp_ns

    def _reset_to(self, pose, i):
        """Re-start the filter on ``pose`` after a run of rejected poses, at the pose's own time (snapshot i,
        to which the filter is rewound), keeping it in motion, then propagate through the later samples.

        The rejected poses' position innovations z_k - p_hat(t_k) are the evidence: against a filter that
        was not corrected meanwhile they grow as dp + dv (t - t_k) (+ a dt^2 / 2), so their slope at the newest
        pose is the filter's velocity error (quadratic fit over three or more poses, linear over two, none
        over one: a jump of the mocap itself leaves the filter's velocity right). The velocity becomes
        v_hat + dv, the biases are kept, and the covariance opens to the start-up values, with a velocity
        sigma of at least 0.1 m/s and the size of the correction, so the next poses pass the gate.
        """
        ekf = self.ekf
        t = np.array([(s - pose.stamp_ns) * 1e-9 for s, _ in self._rejected])
        r = np.array([x for _, x in self._rejected])
        dv = np.zeros(3)
        if len(t) >= 2 and np.ptp(t) > 0:
            deg = 2 if len(t) >= 3 else 1
            coef = np.polynomial.polynomial.polyfit(t, r, deg)      # (deg + 1, 3), lowest power first
            dv = coef[1]                                             # slope at the newest pose (t = 0)
        ba, bg, v = ekf.ba.copy(), ekf.bg.copy(), ekf.v + dv
        imu = ekf.hist[i].imu
        hist = list(ekf.hist)
        ekf.initialize(pose, imu)
        ekf.hist.extend(hist)
        ekf.v, ekf.ba, ekf.bg = v, ba, bg
        sv = max(0.1, float(np.abs(dv).max()))
        ekf.P[3:6, 3:6] = np.eye(3) * sv ** 2
        ekf.replay_from(i)
        self.counters.resets += 1
        self._consecutive_outliers = 0
        self._rejected.clear()
        self._last_mocap_ns = pose.stamp_ns
        self._offset_p[:] = 0.0
        self._offset_theta[:] = 0.0

    def _filter_pose(self):
        return self.ekf.p.copy(), self.ekf.R.copy()

    def _decay_offset(self, dt):
        """Exponential decay of the published offset, at most max_jump (m) of position per sample."""
        if self.blend_tau > 0 and dt > 0:
            k = np.exp(-dt / self.blend_tau)
            step = self._offset_p * (1.0 - k)
            n = np.linalg.norm(step)
            if n > self.max_jump:
                step *= self.max_jump / n
            self._offset_p = self._offset_p - step
            self._offset_theta *= k

    # ------------------------------------------------------------------ output
    def output(self) -> EstimatorOutput | None:
        """The estimate at the newest IMU sample (None before the filter has started)."""
        if not self.ekf.initialized or self.ekf.last_imu is None:
            return None
        ekf = self.ekf
        since = ekf.stamp_ns - (self._last_mocap_ns if self._last_mocap_ns is not None else ekf.stamp_ns)
        state = STATE_VALID if since <= self.coast_ns else STATE_COASTING if since <= self.invalid_ns else STATE_INVALID
        R = ekf.R @ _exp(self._offset_theta)
        f = self.sg_acc.value() - ekf.ba
        omega = ekf.last_imu.gyro - ekf.bg
        out = EstimatorOutput(stamp_ns=ekf.stamp_ns, p=ekf.p + self._offset_p, v=ekf.v.copy(), R=R, omega=omega,
                              accel_world=ekf.R @ f + ekf.g, psi=self.sg_gyr.derivative(), P=ekf.P.copy(),
                              state=state, time_since_mocap=since * 1e-9, accel_bias=ekf.ba.copy(),
                              gyro_bias=ekf.bg.copy())
        parts = (out.p, out.v, out.R, out.omega, out.accel_world, out.psi, out.P)
        # one sum over every entry (NaN and Inf carry through it); a sum that overflows is looked at entry by entry
        if not math.isfinite(sum(x.sum() for x in parts)) and not all(np.all(np.isfinite(x)) for x in parts):
            raise FloatingPointError("estimator produced a non-finite estimate; this is a bug")
        return out
