"""Controllers and differential allocation against independent formulations, then in closed loop with
the plant core (ground-truth state)."""

import numpy as np
import pytest
from scipy.linalg import solve_continuous_lyapunov
from scipy.spatial.transform import Rotation

from tiltrotor_ros.core.allocation import (DifferentialAllocator, alpha_bias, differential_matrix, least_norm,
                                          solve, wrap_angle)
from tiltrotor_ros.controllers import make_controller
from tiltrotor_ros.core.control import LQRI, Reference, State, attitude_error
from tiltrotor_ros.core.vehicle import Vehicle
from tiltrotor_ros.runtime.errors import NonFiniteError, ShapeError
from tiltrotor_ros.sim import loop, metrics


# ---------------------------------------------------------------- differential allocation
def test_differential_matrix_is_the_jacobian_of_the_wrench(omav):
    rng = np.random.default_rng(0)
    for _ in range(20):
        w, a = rng.uniform(200, 1250, 12), rng.uniform(-7, 7, 6)
        x, h = np.concatenate([w, a]), 1e-5
        f = lambda x: omav.wrench(x[:12], x[12:])  # noqa: E731
        J = np.array([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(18)]).T
        assert np.abs(differential_matrix(omav, w, a) - J).max() < 1e-6 * np.abs(J).max()


def test_least_norm_is_lstsqs_answer_and_falls_back_where_the_normal_equations_fail(omav):
    rng = np.random.default_rng(3)
    for _ in range(50):                      # the allocator's matrices at random tilts, random wrenches
        A, b = omav.A_alpha(rng.uniform(-7, 7, 6)), rng.normal(0, 20, 6)
        ref = np.linalg.lstsq(A, b, rcond=None)[0]
        assert np.abs(least_norm(A, b) - ref).max() <= 1e-9 * np.abs(ref).max()
    # the least-norm property itself: adding any null-space vector of A only makes the solution longer
    A, b = omav.A_alpha(rng.uniform(-3, 3, 6)), rng.normal(0, 20, 6)
    x, N = least_norm(A, b), np.linalg.svd(A)[2][6:].T          # (12, 6) basis of A's null space
    assert np.abs(N.T @ x).max() < 1e-9 * np.abs(x).max()
    assert np.abs(least_norm(A, np.zeros(6))).max() == 0.0
    # rank lost (two equal rows: A A^T singular) and nearly lost (the normal equations miss b): lstsq's answer
    S = A.copy()
    S[5] = S[4]
    b = S @ rng.normal(0, 1, 12)
    assert np.array_equal(least_norm(S, b), np.linalg.lstsq(S, b, rcond=None)[0])
    S[5] = S[4] + 1e-9 * rng.normal(0, 1, 12)
    assert np.abs(S @ least_norm(S, b) - b).max() <= np.abs(S @ np.linalg.lstsq(S, b, rcond=None)[0] - b).max() + 1e-12
    # the square solve under both: numpy's answer, and None (not an exception) for a singular matrix
    M = A @ A.T
    assert np.abs(M @ solve(M, b) - b).max() < 1e-9 * np.abs(b).max()
    assert np.abs(solve(M, b) - np.linalg.solve(M, b)).max() < 1e-12 * np.abs(np.linalg.solve(M, b)).max()
    assert solve(np.zeros((6, 6)), b) is None


def allocator(omav, params, **over):
    a = DifferentialAllocator.from_params(omav, params)
    for k, v in over.items():
        setattr(a, k, v)
    return a


def test_unsaturated_allocation_reproduces_the_wrench_rate(omav, params):
    rng = np.random.default_rng(1)
    al = allocator(omav, params)
    w0, a0 = omav.hover()
    for _ in range(20):
        al.reset(w0 + rng.uniform(-5, 5, 12), a0 + rng.uniform(-0.02, 0.02, 6))
        wd = rng.uniform(-5, 5, 6)
        A_t = differential_matrix(omav, al.omega, al.alpha)
        r = al.step(wd, 0.01)
        assert not r.rotor_acceleration_saturated.any() and not r.tilt_rate_saturated.any()
        assert np.abs(A_t @ r.rates - wd).max() < 1e-9
        assert r.force_rate_error < 1e-9 and r.torque_rate_error < 1e-9


def test_null_space_motion_leaves_the_wrench_unchanged(omav):
    rng = np.random.default_rng(2)
    w, a = omav.hover()
    w, a = w + rng.uniform(-30, 30, 12), a + rng.uniform(-0.4, 0.4, 6)
    A_t = differential_matrix(omav, w, a)
    N = np.eye(18) - np.linalg.pinv(A_t) @ A_t
    u = N @ (rng.normal(0, 1, 18) * np.concatenate([np.full(12, 100.0), np.ones(6)]))
    assert np.abs(A_t @ u).max() < 1e-9 * np.abs(u).max()
    # and a small finite step along it changes the wrench only at second order
    dt = 1e-6
    dw = omav.wrench(w + u[:12] * dt, a + u[12:] * dt) - omav.wrench(w, a)
    assert np.abs(dw).max() < 1e-9


def test_unwinding_four_wound_arms_holds_the_wrench(omav, params):
    al = allocator(omav, params)
    w0, a0 = omav.hover()
    wound = a0 + np.array([2 * np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi, 0, 0])
    al.reset(w0, wound)
    target = omav.wrench(w0, wound)
    worst, ever_unwinding = 0.0, False
    for _ in range(6000):                       # 60 s at 100 Hz; v_alpha = 1 rad/s, one pair at a time
        r = al.step(np.zeros(6), 0.01)
        ever_unwinding |= r.unwinding_active
        worst = max(worst, np.abs(omav.wrench(r.omega, r.alpha) - target).max())
    assert ever_unwinding
    assert np.all(np.abs(al.alpha) <= np.pi)
    assert worst < 0.01 * np.abs(target).max()


def test_without_unwinding_wound_arms_stay_wound(omav, params):
    al = allocator(omav, params, unwinding=False)
    w0, a0 = omav.hover()
    al.reset(w0, a0 + np.array([2 * np.pi, 0, 0, 0, 0, 0]))
    for _ in range(300):
        al.step(np.zeros(6), 0.01)
    assert abs(al.alpha[0] - 2 * np.pi) < 0.5


def log_kappa(omav, a):
    s = np.linalg.svd(omav.A_alpha(a), compute_uv=False)
    return float(np.log(s[0] / s[-1]))


def biased_tilts(omav, f, b):
    _, a = omav.allocate(np.concatenate([f, np.zeros(3)]))
    return a + alpha_bias(omav, f, b) if b else a


def test_singularity_bias_removes_the_nominal_singular_configurations(omav, params):
    """Fig. 9's singular families: every thrust in the x_B-y_B plane (a force exactly in the plane) or along z_B.
    There A_alpha (6 x 12, eq. 37, natural log) is singular to round-off (ln kappa 38.1 and 34.1); with the bias
    b = 0.1 rad it is better conditioned (3.38) than a generic configuration (the drag floor, ~4.2)."""
    b = params["allocation.singularity_bias_angle"]
    for f in ([1.0, 0.3, 0.0], [0.0, 0.0, 1.0], [-0.2, 1.0, 0.0]):
        f = omav.weight * np.asarray(f)
        assert log_kappa(omav, biased_tilts(omav, f, 0.0)) > 30.0
        assert log_kappa(omav, biased_tilts(omav, f, b)) < 4.0
    generic = omav.weight * np.array([0.4, 0.3, 0.8])
    assert log_kappa(omav, biased_tilts(omav, generic, 0.0)) > 4.0


def test_singularity_bias_leaves_a_singular_curve_on_the_envelope(omav, params):
    """What the bias does not do (and why Fig. 9's 4.19 / 5.77 are not reproduced): for a pure force the
    pseudo-inverse makes opposite arms' thrust axes parallel (alpha*_(i+3) = -alpha*_i), and the alternating
    bias keeps them parallel, so A_alpha still loses a force direction wherever the three independent axes are
    coplanar, det[n1 n2 n3] = 0: one equation on the 2-D envelope, a curve. Found here by root-finding along one
    meridian of the y_B-hover envelope (m g (y_B + u), |u| = 1), where ln kappa is again at round-off level.
    Grid maxima (38.1 -> 6.4 / 7.0 on a 40-point latitude-longitude grid) depend on whether the grid meets that
    curve: on randomly rotated grids the biased maximum is no lower than the unbiased one."""
    from scipy.optimize import brentq
    b = params["allocation.singularity_bias_angle"]
    rng = np.random.default_rng(5)
    f = rng.normal(size=3)
    _, a = omav.allocate(np.concatenate([f, np.zeros(3)]))
    assert np.allclose(a[3:], -a[:3], atol=1e-12)
    n = omav.thrust_axes(biased_tilts(omav, f, b))
    assert np.allclose(n[:3], n[3:6], atol=1e-12)

    def u_at(lat, lon=2.9):
        return np.array([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])

    def det(lat):
        force = omav.weight * (np.array([0, 1, 0]) + u_at(lat))
        return np.linalg.det(omav.thrust_axes(biased_tilts(omav, force, b))[:3])
    assert det(0.2) * det(0.4) < 0
    lat0 = brentq(det, 0.2, 0.4, xtol=1e-15)
    assert log_kappa(omav, biased_tilts(omav, omav.weight * (np.array([0, 1, 0]) + u_at(lat0)), b)) > 30.0


def test_wrap_angle():
    assert np.allclose(wrap_angle([0.0, np.pi, -np.pi, 3 * np.pi, 2 * np.pi + 0.1]), [0, np.pi, np.pi, np.pi, 0.1])


# ---------------------------------------------------------------- LQRI / PID math
def test_lqri_riccati_solution_and_cost(omav, params):
    c = LQRI.from_params(omav, params)
    res = c.A.T @ c.P + c.P @ c.A - c.P @ c.B @ np.linalg.solve(c.Rw, c.B.T @ c.P) + c.Q
    assert np.abs(res).max() < 1e-8 * max(1.0, np.abs(c.P).max())
    assert np.all(np.linalg.eigvals(c.A - c.B @ c.K).real < 0)
    # independent: the cost of the closed loop from e0 is e0' X e0 with X from a Lyapunov equation
    Acl = c.A - c.B @ c.K
    X = solve_continuous_lyapunov(Acl.T, -(c.Q + c.K.T @ c.Rw @ c.K))
    assert np.allclose(X, c.P, rtol=1e-6, atol=1e-8 * np.abs(c.P).max())


def random_state(rng):
    R = Rotation.random(random_state=rng).as_matrix()
    return State(rng.normal(0, 1, 3), rng.normal(0, 1, 3), rng.normal(0, 2, 3), R, rng.normal(0, 1, 3),
                 rng.normal(0, 2, 3))


def random_reference(rng):
    return Reference(rng.normal(0, 1, 3), rng.normal(0, 1, 3), rng.normal(0, 1, 3), rng.normal(0, 1, 3),
                     Rotation.random(random_state=rng).as_matrix(), rng.normal(0, 1, 3), rng.normal(0, 1, 3),
                     rng.normal(0, 1, 3))


@pytest.mark.parametrize("kind", ["lqri", "pid"])
def test_wrench_rate_realises_the_commanded_jerk(omav, params, kind):
    """Rigid body, by finite differences: wrench (f, tau) + rates over a tiny dt gives the commanded
    linear jerk and d psi/dt, with psi = J^-1 (tau - omega x J omega - r x f) and a = R f / m + g."""
    rng = np.random.default_rng(3)
    m, J = omav.mass, np.diag(omav.inertia)
    g = np.array([0, 0, -omav.gravity])
    ctl = make_controller(omav, params.with_overrides({"controller.type": kind}))
    for _ in range(10):
        s, r = random_state(rng), random_reference(rng)
        ctl.reset()
        c = ctl.update(0.0, s, r)
        f = m * s.R.T @ (s.a - g)
        tau = J @ s.psi + np.cross(s.omega, J @ s.omega)
        h = 1e-7
        R2 = s.R @ Rotation.from_rotvec(s.omega * h).as_matrix()
        f2, tau2, w2 = f + c.force_rate * h, tau + c.torque_rate * h, s.omega + s.psi * h
        a2 = R2 @ f2 / m + g
        psi2 = np.linalg.solve(J, tau2 - np.cross(w2, J @ w2))
        jerk_world = (a2 - s.a) / h
        assert np.allclose(s.R.T @ jerk_world, c.jerk_body, rtol=1e-5, atol=1e-4)
        psi_dot = (psi2 - s.psi) / h
        assert np.allclose(psi_dot + np.cross(s.omega, s.psi), c.angular_jerk_body, rtol=1e-5, atol=1e-4)


def test_angular_error_definitions_are_consistent(params, omav):
    """d e_omega / dt equals e_psi along a smooth motion (finite differences): the model of eq. (44)."""
    ctl = LQRI.from_params(omav, params)
    t = np.linspace(0.0, 1.0, 2001)
    dt = t[1] - t[0]
    w = lambda t: np.array([np.sin(t), 0.5 * np.cos(2 * t), 0.3 * t])          # noqa: E731  body rate
    wd = lambda t: np.array([0.2 * t, np.sin(3 * t), -0.4])                     # noqa: E731  ref rate (world)
    R, Rd = np.eye(3), Rotation.from_rotvec([0.3, -0.2, 0.1]).as_matrix()
    e_w, e_psi = [], []
    for tk in t:
        psi = (w(tk + 1e-6) - w(tk - 1e-6)) / 2e-6
        psid = (wd(tk + 1e-6) - wd(tk - 1e-6)) / 2e-6
        ctl.reset()
        e = ctl.update(tk, State(np.zeros(3), np.zeros(3), np.zeros(3), R, w(tk), psi),
                       Reference(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), Rd, wd(tk), psid,
                                 np.zeros(3))).error
        e_w.append(e[18:21])
        e_psi.append(e[21:24])
        R = R @ Rotation.from_rotvec(w(tk + dt / 2) * dt).as_matrix()
        Rd = Rotation.from_rotvec(wd(tk + dt / 2) * dt).as_matrix() @ Rd
    de = np.gradient(np.array(e_w), dt, axis=0)
    assert np.abs(de[5:-5] - np.array(e_psi)[5:-5]).max() < 2e-3


def test_attitude_error_small_angle():
    R = Rotation.from_rotvec([0.01, -0.02, 0.005]).as_matrix()
    assert np.allclose(attitude_error(R, np.eye(3)), [0.01, -0.02, 0.005], atol=1e-5)


def test_non_finite_inputs_are_refused(omav, params):
    ctl = LQRI.from_params(omav, params)
    s = State(np.zeros(3), np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3))
    bad = Reference.hold([np.nan, 0, 1], np.eye(3))
    with pytest.raises(NonFiniteError):
        ctl.update(0.0, s, bad)
    with pytest.raises(NonFiniteError):
        ctl.update(0.0, State(np.zeros(3), np.array([np.inf, 0, 0]), np.zeros(3), np.eye(3), np.zeros(3),
                              np.zeros(3)), Reference.hold([0, 0, 1], np.eye(3)))


_STATE_FIELDS = ("p", "v", "a", "omega", "psi")
_REF_FIELDS = ("p", "v", "a", "j", "omega", "psi", "zeta")


def _state(**kw):
    base = dict(p=np.zeros(3), v=np.zeros(3), a=np.zeros(3), R=np.eye(3), omega=np.zeros(3), psi=np.zeros(3))
    return State(**(base | kw))


def _reference(**kw):
    z = np.zeros(3)
    base = dict(p=np.array([0.0, 0.0, 1.0]), v=z, a=z, j=z, R=np.eye(3), omega=z, psi=z, zeta=z)
    return Reference(**(base | kw))


@pytest.mark.parametrize("bad", [np.array([0.0, np.nan, 0.0]), np.array([np.inf, 0.0, 0.0]), np.zeros(4)],
                         ids=["nan", "inf", "shape"])
def test_every_bad_input_field_is_refused_by_name(omav, params, bad):
    """The checks of State and Reference look at all their entries at once; each bad field is still named."""
    ctl = LQRI.from_params(omav, params)
    for f in _STATE_FIELDS:
        with pytest.raises((NonFiniteError, ShapeError), match=rf"state\.{f} "):
            ctl.update(0.0, _state(**{f: bad}), _reference())
    for f in _REF_FIELDS:
        with pytest.raises((NonFiniteError, ShapeError), match=rf"reference\.{f} "):
            ctl.update(0.0, _state(), _reference(**{f: bad}))
    if bad.shape == (3,):                      # the same non-finite value in R
        R = np.eye(3)
        R[1, 2] = bad[~np.isfinite(bad)][0]
    else:
        R = np.zeros((3, 4))
    for s, r, name in ((_state(R=R), _reference(), "state"), (_state(), _reference(R=R), "reference")):
        with pytest.raises(NonFiniteError, match=rf"{name}\.R "):
            ctl.update(0.0, s, r)


def test_inputs_whose_sum_overflows_are_still_accepted(omav, params):
    """Finite entries whose sum overflows to inf (the one-sum check's blind spot) are looked at one by one."""
    big = np.array([1.5e308, 1.5e308, 0.0])
    State.check(_state(v=big, a=big))
    Reference.check(_reference(omega=big, zeta=big))
    # and sequences (not arrays) still go through the per-field check
    State.check(_state(p=[0.0, 0.0, 1.0]))


def test_unstable_weights_are_refused(omav, params):
    with pytest.raises(ValueError, match="R 6 positive"):
        LQRI(omav, np.ones(24), np.zeros(6), integrator_limit_position=1.0, integrator_limit_attitude=1.0)


# ---------------------------------------------------------------- closed loop with the plant core
def fly(params, ref, seconds):
    ticks, _ = loop.simulate(params, seconds, lambda t: ref)
    return metrics.tracking_errors(ticks)


@pytest.mark.parametrize("kind", ["lqri", "pid"])
def test_closed_loop_hover(params, kind):
    p = params.with_overrides({"controller.type": kind})
    pos, att = fly(p, Reference.hold([0.0, 0.0, 1.0], np.eye(3)), 10.0)
    assert np.sqrt((pos ** 2).sum(1).mean()) < 5e-3
    assert np.rad2deg(np.sqrt((att ** 2).sum(1).mean())) < 0.2


@pytest.mark.parametrize("kind", ["lqri", "pid"])
def test_closed_loop_one_metre_step_settles(params, kind):
    p = params.with_overrides({"controller.type": kind})
    pos, att = fly(p, Reference.hold([1.0, 0.0, 1.0], np.eye(3)), 20.0)
    assert np.abs(pos[0, 0] + 1.0) < 1e-3                      # it really started 1 m away
    last = pos[-200:]                                           # the final 2 s
    assert np.abs(last).max() < 0.02
    assert np.rad2deg(np.abs(att[-200:]).max()) < 1.0


def test_allocation_with_every_rotor_at_rest_does_not_fail(params):
    p = params.with_overrides({"vehicle.rotor_speed_min": 0.0})
    v = Vehicle.from_params(p)
    al = DifferentialAllocator.from_params(v, p)
    al.reset(np.zeros(12), np.zeros(6))
    r = al.step(np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]), 0.01)
    assert np.all(np.isfinite(r.omega)) and np.all(np.isfinite(r.alpha))


def test_weights_without_a_riccati_solution_are_refused_with_the_reason(omav, params):
    bad = params.with_overrides({"lqri.k_p_i": (0.0, 0.0, 0.0), "lqri.k_p": (0.0, 0.0, 0.0)})
    with pytest.raises(ValueError, match="LQRI"):
        LQRI.from_params(omav, bad)
