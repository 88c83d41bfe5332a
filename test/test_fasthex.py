"""FAST-Hex vehicle model (tiltrotor_ros/studies/fasthex/model.py) against independent formulations.

The module builds F(alpha, beta) from the geometry (eqs. 2-4, its own rotation matrices). The tests use
other routes: the closed form printed as eq. (5) (typed in below), eq. (6) and remark 2 for det F,
scipy's Rotation for a per-propeller sum of forces and moments, the OMAV vehicle layer for beta = 0,
the electrical power e i of eqs. (12)/(14) against the b-polynomial (16), and hover energies by hand
from Table I.
"""

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tiltrotor_ros.studies.fasthex.model import FastHex, FastHexParams, load_params
from tiltrotor_ros.runtime.errors import NonFiniteError, ParameterError

L = 0.315                     # Table I
CF, CTAU = 9.902e-4, 1.896e-5
CFT = CTAU / CF


@pytest.fixture(scope="module")
def hexa():
    return FastHex(load_params())


def F_eq5(a, b, l=L, c=CFT):
    """Eq. (5) exactly as printed (with V, W below it)."""
    sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
    V = l * ca + c * sa
    W = l * sa - c * ca
    r = math.sqrt(3.0) / 2.0
    return np.array([
        [sb, sb / 2 - r * cb * sa, -sb / 2 + r * cb * sa, -sb, -sb / 2 - r * cb * sa, sb / 2 + r * cb * sa],
        [-cb * sa, r * sb + cb * sa / 2, r * sb + cb * sa / 2, -cb * sa, -r * sb + cb * sa / 2, -r * sb + cb * sa / 2],
        [ca * cb] * 6,
        [c * sb, -c * sb / 2 + r * V * cb, -c * sb / 2 + r * V * cb, c * sb, -c * sb / 2 - r * V * cb,
         -c * sb / 2 - r * V * cb],
        [-V * cb, -r * c * sb - V * cb / 2, r * c * sb + V * cb / 2, V * cb, -r * c * sb + V * cb / 2,
         r * c * sb - V * cb / 2],
        [-W * cb, W * cb, -W * cb, W * cb, -W * cb, W * cb]])


def det_eq6(a, b, l=L, c=CFT):
    V = l * math.cos(a) + c * math.sin(a)
    W = l * math.sin(a) - c * math.cos(a)
    return -54 * math.cos(a) * math.cos(b) ** 2 * (V * math.sin(a) * math.cos(b) ** 2 + c * math.sin(b) ** 2) ** 2 * W


# ---------------------------------------------------------------------------------- allocation
def test_allocation_from_geometry_equals_printed_eq5(hexa):
    rng = np.random.default_rng(0)
    for a, b in rng.uniform(-math.pi, math.pi, (200, 2)):
        np.testing.assert_allclose(hexa.allocation(a, b), F_eq5(a, b), atol=1e-13)


def test_det_equals_eq6_and_remark2(hexa):
    rng = np.random.default_rng(1)
    for a, b in rng.uniform(-math.pi, math.pi, (200, 2)):
        d = np.linalg.det(hexa.allocation(a, b))
        assert d == pytest.approx(det_eq6(a, b), rel=1e-9, abs=1e-15)
        assert hexa.det_closed_form(a, b) == pytest.approx(det_eq6(a, b), rel=1e-12, abs=1e-18)
    for a in rng.uniform(-1.5, 1.5, 20):        # remark 2, beta = 0
        V, W = L * math.cos(a) + CFT * math.sin(a), L * math.sin(a) - CFT * math.cos(a)
        assert np.linalg.det(hexa.allocation(a, 0.0)) == pytest.approx(
            -54 * V ** 2 * W * math.cos(a) * math.sin(a) ** 2, rel=1e-9, abs=1e-15)
    for b in rng.uniform(-1.5, 1.5, 20):        # remark 2, alpha = 0
        assert np.linalg.det(hexa.allocation(0.0, b)) == pytest.approx(
            54 * CFT ** 3 * math.cos(b) ** 2 * math.sin(b) ** 4, rel=1e-7, abs=1e-15)


def test_wrench_equals_sum_of_propeller_forces_and_moments(hexa):
    """A per-propeller sum with scipy rotations: thrust f R e3 at l Rz e1, drag (-1)^(i-1) c f R e3."""
    rng = np.random.default_rng(2)
    for _ in range(20):
        a, b = rng.uniform(-1.5, 1.5, 2)
        u = rng.uniform(0.0, 10.0, 6)
        force, torque = np.zeros(3), np.zeros(3)
        for i in range(1, 7):
            Rz = Rotation.from_euler("z", (i - 1) * math.pi / 3)
            R = Rz * Rotation.from_euler("x", (-1) ** (i - 1) * a) * Rotation.from_euler("y", b)
            f = u[i - 1] * R.apply([0.0, 0.0, 1.0])
            pos = L * Rz.apply([1.0, 0.0, 0.0])
            force += f
            torque += np.cross(pos, f) + (-1) ** (i - 1) * CFT * f
        np.testing.assert_allclose(hexa.allocation(a, b) @ u, np.concatenate([force, torque]), atol=1e-12)


def test_beta0_matches_the_omav_vehicle_layer(hexa):
    v = hexa.as_vehicle()
    for a in np.linspace(-1.5, 1.5, 13):
        np.testing.assert_allclose(v.A_alpha(hexa.alternating_alpha(a)) / hexa.p.c_f, hexa.allocation(a, 0.0),
                                   atol=1e-12)


def test_equal_thrusts_give_a_pure_vertical_force(hexa):
    for a, b in [(0.3, 0.2), (math.radians(55), math.radians(15)), (-1.2, 0.7)]:
        w = hexa.allocation(a, b) @ np.ones(6)
        np.testing.assert_allclose(w[[0, 1, 3, 4, 5]], 0.0, atol=1e-13)
        assert w[2] == pytest.approx(6 * math.cos(a) * math.cos(b))


# ---------------------------------------------------------------------------------- singularities
def test_critical_angles(hexa):
    assert math.degrees(hexa.alpha_case4()) == pytest.approx(3.4785, abs=5e-5)
    assert math.degrees(hexa.alpha_case31()) == pytest.approx(-86.5215, abs=5e-5)
    m17 = FastHex(FastHexParams(drag_coefficient=1.7e-2 * CF, drag_to_thrust_printed=1.7e-2))
    assert math.degrees(m17.alpha_case4()) == pytest.approx(3.0892, abs=5e-5)
    assert m17.rank(m17.alpha_case4(), 0.0) == 5
    # V and W vanish there (the definitions below eq. 5)
    assert abs(hexa.W(hexa.alpha_case4())) < 1e-15 and abs(hexa.V(hexa.alpha_case31())) < 1e-15


@pytest.mark.parametrize("a_deg, b_deg, rank", [
    (90.0, 0.0, 5), (-90.0, 0.0, 5), (90.0, 33.0, 5),           # case 1
    (0.0, 90.0, 4), (25.0, -90.0, 4), (-70.0, 90.0, 4),          # case 2
    (0.0, 0.0, 4), (180.0, 0.0, 4),                              # case 3.2
])
def test_rank_at_singular_cases(hexa, a_deg, b_deg, rank):
    a, b = math.radians(a_deg), math.radians(b_deg)
    assert hexa.rank(a, b) == rank
    assert hexa.underactuation_degree(a, b) == 6 - rank
    assert abs(np.linalg.det(hexa.allocation(a, b))) < 1e-14


def test_rank_at_torque_singularities_and_which_rows_vanish(hexa):
    a4, a31 = hexa.alpha_case4(), hexa.alpha_case31()
    F4 = hexa.allocation(a4, 0.0)
    assert hexa.rank(a4, 0.0) == 5 and np.allclose(F4[5], 0.0, atol=1e-15)      # no torque about z_B
    F31 = hexa.allocation(a31, 0.0)
    assert hexa.rank(a31, 0.0) == 4 and np.allclose(F31[3:5], 0.0, atol=1e-15)  # no roll/pitch torque
    F0 = hexa.allocation(0.0, 0.0)
    assert np.allclose(F0[:2], 0.0)                                           # no lateral force


def test_case3_curve_has_rank_4(hexa):
    for a_deg in (-80.0, -60.0, -30.0, -5.0):
        a = math.radians(a_deg)
        b = hexa.beta_case3(a)
        # eq. (7) holds and the rank drops by two on both branches
        assert hexa.V(a) * math.sin(a) * math.cos(b) ** 2 + CFT * math.sin(b) ** 2 == pytest.approx(0.0, abs=1e-15)
        assert hexa.rank(a, b) == 4 and hexa.rank(a, -b) == 4
        assert hexa.rank(a, b + 0.05) == 6
    with pytest.raises(ValueError, match="eq. \\(7\\)"):
        hexa.beta_case3(math.radians(30.0))


def test_full_rank_away_from_the_singular_set(hexa):
    for a_deg in (-60.0, -20.0, 1.0, 10.0, 55.0, 85.0):
        assert hexa.underactuation_degree(math.radians(a_deg), 0.0) == 0
    assert hexa.rank(math.radians(55.0), math.radians(15.0)) == 6


# ---------------------------------------------------------------------------------- BLDC energy
def hand_b():
    """b1..b9 from Table I by hand (eq. 16), with w in rad/s."""
    KE = 9.5493 / 760.0
    KT = KE
    R, Tf, Df = 0.07, 4e-2, 2e-4
    Jt = 0.05 * 0.0175 ** 2 + 0.25 * 2 * 0.007 * (0.1524 - 0.004) ** 2
    ct = CTAU
    return [R * Tf ** 2 / KT ** 2, Tf / KT * (2 * R * Df / KT + KE),
            Df / KT * (R * Df / KT + KE) + 2 * R * Tf * ct / KT ** 2, ct / KT * (2 * R * Df / KT + KE),
            R * ct ** 2 / KT ** 2, 2 * R * Jt * Tf / KT ** 2, R * Jt ** 2 / KT ** 2,
            Jt / KT * (2 * R * Df / KT + KE), 2 * R * Jt * ct / KT ** 2]


def test_b_coefficients_and_b_polynomial_equal_e_times_i(hexa):
    np.testing.assert_allclose(hexa.b, hand_b(), rtol=1e-12)
    assert hexa.p.J_t == pytest.approx(9.2391e-5, rel=1e-4)
    rng = np.random.default_rng(3)
    w = rng.uniform(0, 750, 500)
    wd = rng.uniform(-5e4, 5e4, 500)
    # e i straight from eqs. (12) and (14), independent of the b's
    KE = 9.5493 / 760.0
    i = (4e-2 + CTAU * w ** 2 + 2e-4 * w + hexa.p.J_t * wd) / KE
    e = 0.07 * i + KE * w
    np.testing.assert_allclose(hexa.power_eq16(w, wd), e * i, rtol=1e-10)
    np.testing.assert_allclose(hexa.motor_power(w, wd), e * i, rtol=1e-12)


def test_hover_energy_by_hand(hexa):
    """A 15 s level hover at constant speed: sqrt(m g / (6 c_f)) and 6 T (b1 + b2 w + ... + b5 w^4)."""
    w = math.sqrt(2.4 * 9.8066 / (6 * CF))
    assert hexa.hover_speed_level() == pytest.approx(w, rel=1e-12)
    assert w == pytest.approx(62.940, abs=1e-3)
    b = hand_b()
    by_hand = 6 * 15.0 * (b[0] + b[1] * w + b[2] * w ** 2 + b[3] * w ** 3 + b[4] * w ** 4)
    assert by_hand == pytest.approx(1374.07, abs=0.01)
    t = np.linspace(0.0, 15.0, 151)
    assert hexa.energy(t, np.full((151, 6), w)) == pytest.approx(by_hand, rel=1e-12)
    assert hexa.energy(t, np.full((151, 6), w), cost="eq17") == pytest.approx(by_hand, rel=1e-12)
    assert hexa.hover_energy(15.0, w) == pytest.approx(by_hand, rel=1e-12)
    # the thrust balances the weight at that speed (eq. 9a, 6 rotors, level)
    assert 6 * CF * w ** 2 == pytest.approx(2.4 * 9.8066)


def test_remark3_cost17_equals_energy_when_end_speeds_match(hexa):
    t = np.linspace(0.0, 2.0, 20001)
    same = 300 + 100 * np.sin(np.pi * t)[:, None] * np.linspace(0.5, 1.0, 6)[None, :]  # w(0) = w(2)
    wd = 100 * np.pi * np.cos(np.pi * t)[:, None] * np.linspace(0.5, 1.0, 6)[None, :]
    assert hexa.energy(t, same, wd) == pytest.approx(hexa.energy(t, same, wd, cost="eq17"), rel=1e-7)
    ramp = 200 + 150 * t[:, None] * np.ones((1, 6))                                     # w(0) != w(2)
    wd = np.full_like(ramp, 150.0)
    e15 = hexa.energy(t, ramp, wd)
    e17 = hexa.energy(t, ramp, wd, cost="eq17")
    assert e15 == pytest.approx(e17 + hexa.boundary_energy(ramp[0], ramp[-1]), rel=1e-7)


def test_unit_convention_evidence(hexa):
    """The paper's hover speed 2 pi sqrt(m g / (6 c_f)) is the level hover of the rev/s reading."""
    rev = FastHex(load_params(coefficient_speed_unit="rev/s"))
    assert rev.hover_speed_level() == pytest.approx(hexa.hover_speed_paper_formula(), rel=1e-12)
    assert hexa.hover_speed_paper_formula() == pytest.approx(395.483, rel=1e-4)
    assert rev.p.c_f == pytest.approx(CF / (4 * math.pi ** 2))
    assert rev.c_f_tau == hexa.c_f_tau                  # the geometry does not depend on the convention


# ---------------------------------------------------------------------------------- parameters and input
def test_default_file_loads_table1(hexa):
    p = hexa.p
    assert (p.mass, p.arm_length, p.thrust_coefficient, p.speed_max) == (2.4, 0.315, 9.902e-4, 750.0)
    assert p.mission.boundary_rotor_speed == 356.047 and p.mission.target_position == (4.0, 6.0, 8.0)
    x0, xf = p.mission.boundary_states()
    assert np.all(x0[:12] == 0) and np.all(x0[12:] == 356.047)
    assert xf[[0, 2, 4]].tolist() == [4.0, 6.0, 8.0] and xf[10] == pytest.approx(math.pi / 4)


def _write(tmp_path, text):
    f = tmp_path / "fh.yaml"
    f.write_text(text)
    return f


def _default_text():
    return (Path(__file__).resolve().parents[1] / "params" / "fasthex" / "fasthex.yaml").read_text()


def test_missing_file_names_the_file(tmp_path):
    with pytest.raises(ParameterError, match="not found.*params/fasthex/fasthex.yaml"):
        load_params(tmp_path / "nope.yaml")


def test_malformed_yaml_and_wrong_layout(tmp_path):
    with pytest.raises(ParameterError, match="not valid YAML"):
        load_params(_write(tmp_path, "/**:\n  ros__parameters: [\n"))
    with pytest.raises(ParameterError, match="ros__parameters: fasthex"):
        load_params(_write(tmp_path, "fasthex:\n  mass: 2.0\n"))


@pytest.mark.parametrize("old, new, match", [
    ("mass: 2.4 ", "mass: -2.4 ", "fasthex.mass.*out of range"),
    ("mass: 2.4 ", "mass: .nan ", "fasthex.mass.*finite"),
    ("mass: 2.4 ", "mas: 2.4 ", "unknown key"),
    ("speed_min: 0.0 ", "speed_min: 800.0 ", "speed_min must be below speed_max"),
    ('coefficient_speed_unit: "rad/s"', 'coefficient_speed_unit: "rpm"', "coefficient_speed_unit.*allowed"),
    ("inertia: [1.1549e-2, 1.1368e-2, 1.9444e-2]", "inertia: [1.0, 2.0]", "fasthex.inertia.*exactly 3"),
    ("drag_coefficient: 1.896e-5 ", "drag_coefficient: 3.0e-5 ", "disagrees with the printed c_f"),
    ("boundary_rotor_speed: 356.047", "boundary_rotor_speed: 900.0", "boundary_rotor_speed"),
])
def test_bad_values_are_refused_with_file_and_key(tmp_path, old, new, match):
    text = _default_text()
    assert old in text
    f = _write(tmp_path, text.replace(old, new))
    with pytest.raises(ParameterError, match=match) as e:
        load_params(f)
    assert str(f) in str(e.value)


def test_non_finite_angles_are_refused(hexa):
    with pytest.raises(NonFiniteError, match="alpha"):
        hexa.allocation(float("nan"), 0.0)
    with pytest.raises(NonFiniteError, match="beta"):
        hexa.rank(0.0, float("inf"))


# ---------------------------------------------------------------------------------- attitude kinematics
from tiltrotor_ros.studies.fasthex import model as fh  # noqa: E402


def _zyx(phi, theta, psi) -> Rotation:
    """scipy's R = Rz(psi) Ry(theta) Rx(phi) (intrinsic z-y'-x'')."""
    return Rotation.from_euler("ZYX", [psi, theta, phi])


def test_conversions_against_scipy():
    rng = np.random.default_rng(7)
    for phi, theta, psi in rng.uniform([-3, -1.5, -3], [3, 1.5, 3], (50, 3)):
        R = _zyx(phi, theta, psi)
        np.testing.assert_allclose(fh.euler_to_R(phi, theta, psi), R.as_matrix(), atol=1e-14)
        q = fh.euler_to_quat(phi, theta, psi)
        x, y, z, w = R.as_quat()                       # scipy: scalar last
        assert np.allclose(q, [w, x, y, z], atol=1e-14) or np.allclose(q, [-w, -x, -y, -z], atol=1e-14)
        np.testing.assert_allclose(fh.quat_to_R(q), R.as_matrix(), atol=1e-14)
        np.testing.assert_allclose(fh.quat_to_euler(q), [phi, theta, psi], atol=1e-9)
        a, b = Rotation.random(2, random_state=int(rng.integers(1 << 30)))
        qa, qb = (np.roll(r.as_quat(), 1) for r in (a, b))
        np.testing.assert_allclose(fh.quat_to_R(fh.quat_multiply(qa, qb)), (a * b).as_matrix(), atol=1e-14)


def test_euler_rate_matrix_against_finite_differences_of_scipy_rotations():
    """omega_B from a central difference of scipy rotations along a straight line in (phi, theta, psi):
    R(-h)^-1 R(h) = exp(2 h [omega_B]x) + O(h^3); T maps it back onto the angle rates, W = T^-1."""
    rng = np.random.default_rng(8)
    h = 1e-5
    for _ in range(50):
        ang = rng.uniform([-3, -1.4, -3], [3, 1.4, 3])      # |theta| < 80 deg
        rates = rng.uniform(-2, 2, 3)
        Rm, Rp = (_zyx(*(ang + s * h * rates)) for s in (-1, 1))
        omega = (Rm.inv() * Rp).as_rotvec() / (2 * h)
        T = fh.euler_rates_matrix(ang[0], ang[1])
        np.testing.assert_allclose(T @ omega, rates, rtol=0, atol=1e-7)
        np.testing.assert_allclose(fh.body_rates_matrix(ang[0], ang[1]) @ rates, omega, rtol=0, atol=1e-7)
        np.testing.assert_allclose(T @ fh.body_rates_matrix(ang[0], ang[1]), np.eye(3), atol=1e-12)


@pytest.fixture(scope="module")
def tumble(hexa):
    """2 s with constant, unequal rotor speeds at alpha = 30, beta = 10 deg: a constant body torque spins
    the FAST-Hex up to two roll turns, 63 deg of pitch and 120 deg of yaw. Integrated with the 18-state
    model under both kinematics and with the quaternion model; the reference attitude is scipy's
    Rotation integrated step by step with the body rates: R_{k+1} = R_k exp(omega(t_k + dt/2) dt)."""
    from scipy.integrate import solve_ivp

    a, b = math.radians(30), math.radians(10)
    F = hexa.allocation(a, b)
    wh = hexa.hover_speed_level(a, b)
    w = wh * np.array([1.036, 0.982, 1.0, 1.018, 0.97, 1.0])
    x0 = np.zeros(18)
    x0[6], x0[8], x0[10] = 0.2, -0.1, 0.3
    x0[[7, 9, 11]] = [0.5, -0.3, 0.8]
    x0[12:] = w
    T = 2.0
    kw = dict(method="DOP853", rtol=1e-11, atol=1e-11, dense_output=True)
    run = {k: solve_ivp(lambda t, x, k=k: hexa.dynamics(x, np.zeros(6), F[:3], F[3:], k), (0, T), x0, **kw)
           for k in ("paper", "euler")}
    quat = solve_ivp(lambda t, s: hexa.dynamics_quaternion(s, np.zeros(6), F[:3], F[3:]), (0, T),
                     fh.to_quaternion_state(x0), **kw)
    dt = 2e-4
    R = _zyx(*x0[[6, 8, 10]])
    for t in np.arange(0, T - 1e-12, dt):
        R = R * Rotation.from_rotvec(run["euler"].sol(t + dt / 2)[[7, 9, 11]] * dt)
    return run, quat, R, T


def test_body_rates_do_not_depend_on_the_kinematics(tumble):
    run, quat, _, T = tumble
    np.testing.assert_allclose(run["paper"].y[[7, 9, 11], -1], run["euler"].y[[7, 9, 11], -1], rtol=0, atol=1e-8)
    np.testing.assert_allclose(quat.y[10:13, -1], run["euler"].y[[7, 9, 11], -1], rtol=0, atol=1e-8)
    assert np.abs(run["euler"].y[[7, 9, 11], -1]).max() > 2.0        # rad/s: it does spin up


def test_euler_and_quaternion_models_follow_scipy_rotation_integration(tumble):
    run, quat, R_ref, T = tumble
    e = run["euler"].y[:, -1]
    assert np.abs(run["euler"].y[8]).max() < math.radians(80)
    assert np.ptp(run["euler"].y[10]) > math.radians(90) and np.abs(run["euler"].y[6]).max() > math.radians(45)
    ang = lambda R: np.linalg.norm((R.inv() * R_ref).as_rotvec())      # noqa: E731
    assert ang(_zyx(*e[[6, 8, 10]])) < 1e-6
    q = quat.y[6:10, -1]
    assert ang(Rotation.from_quat(np.roll(q, -1))) < 1e-6
    assert abs(np.linalg.norm(q) - 1.0) < 1e-9
    # the same rigid body: positions and velocities of the Euler-angle and quaternion models agree
    np.testing.assert_allclose(quat.y[0:6, -1], e[[0, 2, 4, 1, 3, 5]], rtol=0, atol=1e-7)
    # eq. (18) as printed integrates the body rates as angle rates: far off at these angles
    p = run["paper"].y[:, -1]
    tt = np.linspace(0, T, 20001)
    np.testing.assert_allclose(p[[6, 8, 10]], run["paper"].y[[6, 8, 10], 0] + np.trapezoid(
        run["paper"].sol(tt)[[7, 9, 11]], tt, axis=1), atol=1e-6)
    assert math.degrees(ang(_zyx(*p[[6, 8, 10]]))) > 20.0
    assert np.linalg.norm(p[[0, 2, 4]] - e[[0, 2, 4]]) > 0.1


def test_quaternion_norm_is_pulled_back_to_one(hexa):
    """A quaternion started off the unit sphere decays back to it; R_B uses q / |q| all along."""
    from scipy.integrate import solve_ivp

    F = hexa.allocation(0.0, 0.0)
    s0 = fh.to_quaternion_state(np.r_[np.zeros(12), np.full(6, hexa.hover_speed_level())])
    s0[6:10] *= 1.05
    s0[10:13] = [0.3, -0.2, 1.0]
    res = solve_ivp(lambda t, s: hexa.dynamics_quaternion(s, np.zeros(6), F[:3], F[3:]), (0, 5), s0,
                    method="DOP853", rtol=1e-10, atol=1e-10)
    n = np.linalg.norm(res.y[6:10], axis=0)
    assert n[0] == pytest.approx(1.05) and abs(n[-1] - 1.0) < 1e-3 and np.all(np.diff(n) <= 1e-12)
    with pytest.raises(ValueError, match="kinematics"):
        hexa.dynamics(np.zeros(18), np.zeros(6), F[:3], F[3:], "quaternions")
