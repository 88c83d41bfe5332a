"""The compiled per-tick kernels (core/kernels.py) against the numpy methods they stand in for, tick by tick
through the allocator's transit and unwinding and the controllers' closed loop, and their linear algebra
against analytic answers."""

import numpy as np
import pytest

from tiltrotor_ros.core import kernels
from tiltrotor_ros.core import params as P
from tiltrotor_ros.core import so3
from tiltrotor_ros.core.allocation import DifferentialAllocator
from tiltrotor_ros.controllers import make_controller
from tiltrotor_ros.core.control import State
from tiltrotor_ros.runtime.errors import NonFiniteError
from tiltrotor_ros.sim.loop import figure_eight
from tiltrotor_ros.sim.plant import Plant

RESULT_FIELDS = ("omega", "alpha", "rates", "rotor_speed_saturated", "rotor_acceleration_saturated",
                 "tilt_rate_saturated", "efficient_active", "unwinding_active", "bias_active", "force_rate_error",
                 "torque_rate_error", "condition_number", "force_efficiency")
STATE_FIELDS = ("omega", "alpha", "transit", "share", "_settled", "_unwinding", "_transit", "_transit_goal",
                "force_rate_filtered", "wrench_intended")


def _close(x, y, tol):
    x, y = np.asarray(x, float), np.asarray(y, float)
    return x.shape == y.shape and bool(np.all(np.abs(x - y) <= tol * (1.0 + np.abs(x))))


def test_allocator_tick_is_the_numpy_step_through_transit_and_unwinding(omav, params):
    """Both allocators take the same wrench rates: the force of a roll flip (2 rad/s about x_B for 3.2 s, which
    sends arms 2 and 5 through transit), then holding still with two arms wound a turn (which unwinds them), with
    a random torque rate throughout. Every output and every piece of state agrees at every tick to 1e-7 relative
    (round-off: the kernel sums in another order than BLAS)."""
    ref = DifferentialAllocator.from_params(omav, params)
    ref.compiled = False
    fast = DifferentialAllocator.from_params(omav, params)
    w, a = omav.hover()
    for al in (ref, fast):
        al.reset(w, a + np.array([2 * np.pi, 0, 0, 2 * np.pi, 0, 0]))
    rng = np.random.default_rng(1)
    dt, rate, flip_ticks = 0.01, 2.0, 320
    seen_transit = seen_unwinding = 0
    for k in range(1000):
        th, th_prev = (rate * (k + 1) * dt, rate * k * dt) if k < flip_ticks else (rate * flip_ticks * dt,) * 2
        f_next = omav.weight * np.array([0.0, np.sin(th), np.cos(th)])
        f_now = omav.weight * np.array([0.0, np.sin(th_prev), np.cos(th_prev)])
        wd = np.concatenate([(f_next - f_now) / dt, rng.normal(0.0, 0.2, 3)])
        r1, r2 = ref.step(wd, dt), fast.step(wd, dt)
        for f in RESULT_FIELDS:
            assert _close(getattr(r1, f), getattr(r2, f), 1e-7), (k, f, getattr(r1, f), getattr(r2, f))
        for f in STATE_FIELDS:
            assert _close(getattr(ref, f), getattr(fast, f), 1e-7), (k, f, getattr(ref, f), getattr(fast, f))
        seen_transit += bool(ref.transit.any())
        seen_unwinding += r1.unwinding_active
    assert seen_transit > 50 and seen_unwinding > 50, (seen_transit, seen_unwinding)


@pytest.mark.parametrize("kind", ["lqri", "pid"])
def test_compiled_controllers_are_the_numpy_ones_in_closed_loop(kind):
    """A fast figure-eight (6 s period) flown on ground truth: the compiled controller and the numpy one see the
    same states and references at every tick and give the same jerk commands and errors to 1e-12."""
    params = P.load().with_overrides({"controller.type": kind})
    plant = Plant.from_params(params)
    ref_ctl, fast_ctl = make_controller(plant.vehicle, params), make_controller(plant.vehicle, params)
    ref_ctl.compiled = False
    al = DifferentialAllocator.from_params(plant.vehicle, params)
    o = plant.observe()
    al.reset(o.rotor_speed, o.tilt_angle)
    for _ in range(600):
        s = State(o.position, o.velocity, o.acceleration, so3.matrix_xyzw(o.quat_xyzw), o.angular_velocity,
                  o.angular_acceleration)
        ref = figure_eight(o.t, period=6.0)
        a, b = ref_ctl.update(o.t, s, ref), fast_ctl.update(o.t, s, ref)
        for f in ("jerk_body", "angular_jerk_body", "force_rate", "torque_rate", "error"):
            assert _close(getattr(a, f), getattr(b, f), 1e-12), (f, getattr(a, f), getattr(b, f))
        res = al.step(np.concatenate([a.force_rate, a.torque_rate]), 0.01)
        plant.set_command(res.omega, res.alpha)
        o = plant.advance()
    assert np.linalg.norm(o.position - ref.p) < 0.1            # it flew the figure


def test_other_inputs_take_the_numpy_path_and_bad_ones_are_named(omav, params):
    """float32 inputs are not compiled for (no new signature appears): they take the numpy path and give the answer
    of float64 inputs, as do strided ones (compiled). Read-only views are compiled for. A NaN is refused naming its
    field, as by the numpy path, and leaves the integrators alone."""
    ctl = make_controller(omav, params)
    ref = figure_eight(1.0)
    s = State(np.array([0.1, 0.0, 1.0]), np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3))
    ctl.update(0.0, s, ref)
    signatures = list(kernels.lqri_tick.signatures)
    ctl.update(0.01, s, ref)
    expected = ctl.update(0.02, s, ref).torque_rate
    ctl.reset()
    ctl.update(0.0, s, ref)
    ctl.update(0.01, s, ref)
    R_strided = np.asfortranarray(np.eye(3))
    odd = State(s.p.astype(np.float32), s.v, s.a, R_strided, np.zeros(6)[::2], s.psi)
    got = ctl.update(0.02, odd, ref).torque_rate
    assert np.allclose(got, expected, rtol=1e-6, atol=1e-9)
    assert list(kernels.lqri_tick.signatures) == signatures
    # the wire layer's read-only views go to the kernel as they are (the numpy path is not taken)
    views = State(*(np.frombuffer(np.asarray(x, float).tobytes()).reshape(np.shape(x)) for x in
                    (s.p, s.v, s.a, s.R, s.omega, s.psi)))
    assert not views.p.flags.writeable

    def numpy_path(*_):
        raise AssertionError("the numpy path was taken")
    ctl._update_numpy = numpy_path
    ctl.update(0.03, views, ref)
    del ctl._update_numpy
    before = ctl.e_pi.copy()
    bad = State(s.p, s.v, np.array([0.0, np.nan, 0.0]), s.R, s.omega, s.psi)
    with pytest.raises(NonFiniteError, match=r"state\.a"):
        ctl.update(0.04, bad, ref)
    assert np.array_equal(ctl.e_pi, before)


def test_singular_values_against_matrices_made_from_them():
    """A = U diag(s) V^T with random orthonormal U (6 x 6), V (12 x 6) and s spread over up to 13 decades: the
    Jacobi singular values are s to eps |s_max| (what the stored A can carry), and the condition number is
    LAPACK's where it is below 1e8."""
    rng = np.random.default_rng(0)
    for _ in range(300):
        U = np.linalg.qr(rng.normal(size=(6, 6)))[0]
        V = np.linalg.qr(rng.normal(size=(12, 6)))[0]
        s = np.sort(10.0 ** rng.uniform(-rng.uniform(0.0, 10.0), 3.0, 6))[::-1]
        A = (U * s) @ V.T
        got = kernels.singular_values(A)
        assert np.max(np.abs(got - s)) <= 8 * np.finfo(float).eps * s[0], (got, s)
        if s[0] / s[-1] < 1e8:
            lapack = np.linalg.svd(A, compute_uv=False)
            assert abs(kernels.condition(A) / (lapack[0] / lapack[-1]) - 1.0) < 1e-6


def test_condition_number_of_the_vehicle_matches_the_svd(omav):
    """At the two singular families (every arm at 0 or at 90 deg) both say inf; elsewhere the same figure."""
    assert kernels.condition(omav.A_alpha(np.zeros(6))) == np.inf == omav.condition_number(np.zeros(6))
    assert kernels.condition(omav.A_alpha(np.full(6, np.pi / 2))) == np.inf
    for alpha in np.random.default_rng(2).uniform(-3.0, 3.0, (20, 6)):
        assert kernels.condition(omav.A_alpha(alpha)) == pytest.approx(omav.condition_number(alpha), rel=1e-9)


def test_solve_and_least_norm():
    """solve returns x of M x = b for a known x, and reports an exactly singular M; least_norm's x reproduces b
    and is orthogonal to the null space of A (the least-norm solution)."""
    rng = np.random.default_rng(3)
    for _ in range(100):
        M = rng.normal(size=(6, 6))
        x = rng.normal(size=6)
        got, ok = kernels.solve(M, M @ x)
        assert ok and np.allclose(got, x, rtol=1e-8, atol=1e-8 * np.linalg.cond(M))
        A = rng.normal(size=(6, 12))
        b = rng.normal(size=6)
        y = kernels.least_norm(A, b)
        null = np.linalg.svd(A)[2][6:]                   # rows spanning the null space of A
        assert np.allclose(A @ y, b, atol=1e-10) and np.abs(null @ y).max() < 1e-10
    M = rng.normal(size=(6, 6))
    M[3] = 0.0
    assert not kernels.solve(M, np.ones(6))[1]


def test_compiled_ekf_is_the_numpy_one_over_a_flight(params):
    """Two estimators take the same IMU samples and poses of a flown figure-eight (corrections with rewinds and
    replays included): the compiled propagation and correction give the numpy ones' estimate and covariance
    at every sample, to 1e-9."""
    from tiltrotor_ros.core.estimator import Estimator, ImuMeasurement, PoseMeasurement
    from tiltrotor_ros.sim.loop import simulate

    ticks, _ = simulate(params, 3.0, lambda t: figure_eight(t, period=6.0))
    ref, fast = Estimator(params), Estimator(params)
    ref.ekf.compiled = False
    compared = 0
    for tick in ticks:
        o = tick.obs
        for est in (ref, fast):
            for s in o.mocap:
                est.correct(PoseMeasurement(s.stamp_ns, s.position, so3.matrix_xyzw(s.quat_xyzw)))
            for s in o.imu:
                est.predict(ImuMeasurement(s.stamp_ns, s.accel, s.gyro))
        a, b = ref.output(), fast.output()
        assert (a is None) == (b is None)
        if a is not None:
            for f in ("p", "v", "R", "omega", "accel_world", "P", "accel_bias", "gyro_bias"):
                assert _close(getattr(a, f), getattr(b, f), 1e-9), (f, getattr(a, f), getattr(b, f))
            compared += 1
    assert compared > 250 and ref.counters.mocap_received > 50 and ref.counters.mocap_rejected_outliers == 0
