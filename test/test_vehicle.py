"""Vehicle model core against independent formulations.

The core builds its matrices from arm frames (rot_z @ rot_y, cross products). The tests here use
other routes to the same physics: scipy's Rotation for the frames and a per-rotor sum of force and
moment vectors, the printed closed form of eq. (57), hover balance by hand, and known singular cases.
"""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tiltrotor_ros.core.vehicle import Vehicle, check_vector, cross, cross_rows
from tiltrotor_ros.runtime.errors import NonFiniteError, ShapeError


def random_vehicle(rng, n=6, k=2):
    return Vehicle(mass=3.0, inertia=[0.1, 0.1, 0.15], arm_length=rng.uniform(0.2, 0.5),
                   arm_angles=rng.uniform(-np.pi, np.pi, n), arm_inclinations=rng.uniform(-1.2, 1.2, n),
                   c_f=rng.uniform(5e-6, 1e-5), c_d=rng.uniform(0.005, 0.05),
                   spin=rng.choice([-1.0, 1.0], k * n), w_min=100.0, w_max=1200.0, rotors_per_arm=k)


def wrench_by_summing_rotors(v: Vehicle, omega, alpha):
    """Each rotor's thrust and drag vectors and their moments about O_B, summed (scipy rotations)."""
    f_tot, tau_tot = np.zeros(3), np.zeros(3)
    for j in range(v.n_rotors):
        i = j % v.n_arms
        # arm frame: yaw gamma about z, then the arm raised by beta (rotation -beta about the new y)
        R_arm = Rotation.from_euler("ZY", [v.arm_angles[i], -v.arm_inclinations[i]])
        R_rotor = R_arm * Rotation.from_rotvec([alpha[i], 0.0, 0.0])   # tilt about the arm's x axis
        n = R_rotor.apply([0.0, 0.0, 1.0])
        r = R_arm.apply([v.arm_length, 0.0, 0.0])
        thrust = v.c_f * omega[j] ** 2
        f = thrust * n
        f_tot += f
        tau_tot += np.cross(r, f) - v.spin[j] * v.c_d * thrust * n
    return np.concatenate([f_tot, tau_tot])


def eq57_columns(c_f, c_d, l, gamma, beta, s):
    """Eq. (57) as printed (s_j read as s_i): lateral and vertical column of one rotor."""
    sg, cg, sb, cb = np.sin(gamma), np.cos(gamma), np.sin(beta), np.cos(beta)
    lat = [sg, -cg, 0.0, -s * c_d * sg + l * sb * cg, s * c_d * cg + l * sb * sg, -l * cb]
    ver = [-sb * cg, -sb * sg, cb, l * sg + s * c_d * sb * cg, -l * cg + s * c_d * sb * sg, -s * c_d * cb]
    return c_f * np.array(lat), c_f * np.array(ver)


def test_instantaneous_allocation_equals_per_rotor_sum():
    rng = np.random.default_rng(1)
    for trial in range(50):
        v = random_vehicle(rng, n=int(rng.integers(1, 9)), k=int(rng.integers(1, 3)))
        omega = rng.uniform(0.0, v.w_max, v.n_rotors)
        alpha = rng.uniform(-4 * np.pi, 4 * np.pi, v.n_arms)   # wound arms included
        expected = wrench_by_summing_rotors(v, omega, alpha)
        got = v.A_alpha(alpha) @ omega ** 2
        assert np.allclose(got, expected, rtol=0, atol=1e-9 * max(1.0, np.abs(expected).max())), trial
        assert np.allclose(v.wrench(omega, alpha), expected, rtol=0, atol=1e-9 * max(1.0, np.abs(expected).max()))


def test_omav_allocation_equals_per_rotor_sum(omav):
    rng = np.random.default_rng(2)
    for _ in range(100):
        omega = rng.uniform(omav.w_min, omav.w_max, 12)
        alpha = rng.uniform(-2 * np.pi, 2 * np.pi, 6)
        expected = wrench_by_summing_rotors(omav, omega, alpha)
        assert np.max(np.abs(omav.wrench(omega, alpha) - expected)) < 1e-9


def test_static_matrix_matches_printed_eq57():
    rng = np.random.default_rng(3)
    v = random_vehicle(rng, n=6, k=2)
    for j in range(v.n_rotors):
        i = j % v.n_arms
        lat, ver = eq57_columns(v.c_f, v.c_d, v.arm_length, v.arm_angles[i], v.arm_inclinations[i], v.spin[j])
        assert np.allclose(v.A_rotor[:, 2 * j], lat, atol=1e-15)
        assert np.allclose(v.A_rotor[:, 2 * j + 1], ver, atol=1e-15)


def test_group_matrix_of_counter_rotating_pairs_has_no_drag(omav):
    # OMAV: the two rotors of an arm spin oppositely, so equal speeds cancel their drag torques: per
    # unit of the group's squared speed the group matrix is eq. (57) with c_d = 0.
    for i in range(6):
        lat, ver = eq57_columns(omav.c_f, 0.0, omav.arm_length, omav.arm_angles[i], 0.0, 1.0)
        assert np.allclose(omav.A[:, 2 * i], lat, atol=1e-15)
        assert np.allclose(omav.A[:, 2 * i + 1], ver, atol=1e-15)
    assert omav.A.shape == (6, 12) and omav.A_rotor.shape == (6, 24)


def test_level_hover_is_twelve_equal_speeds_at_zero_tilt(omav):
    omega, alpha = omav.hover()
    m, g, c_f = 4.27, 9.81, 7.1e-6           # Table 4, written out independently of params/
    w_hand = np.sqrt(m * g / (12 * c_f))     # c_f w^2 * 12 = m g
    assert np.allclose(omega, w_hand, rtol=1e-12)
    assert np.allclose(np.mod(alpha + np.pi, 2 * np.pi) - np.pi, 0.0, atol=1e-12)
    assert np.isclose(c_f * omega[0] ** 2 * 12, m * g, rtol=1e-12)
    assert np.allclose(omav.wrench(omega, alpha), [0, 0, m * g, 0, 0, 0], atol=1e-9)
    assert omav.force_efficiency(omega, alpha) == pytest.approx(1.0, abs=1e-12)


def test_hover_in_any_attitude_balances_gravity(omav):
    for R in Rotation.random(20, random_state=4):
        omega, alpha = omav.hover(R.as_matrix())
        f_world = R.apply(omav.wrench(omega, alpha)[:3])
        assert np.allclose(f_world, [0, 0, omav.weight], atol=1e-9)
        assert np.allclose(omav.wrench(omega, alpha)[3:], 0.0, atol=1e-9)


def test_pseudo_inverse_round_trip(omav):
    rng = np.random.default_rng(5)
    for _ in range(100):
        # an achievable wrench: from random actuators with equal speeds on the two rotors of each arm
        w_group = rng.uniform(omav.w_min, omav.w_max, 6)
        omega0 = np.concatenate([w_group, w_group])
        target = omav.wrench(omega0, rng.uniform(-np.pi, np.pi, 6))
        omega, alpha = omav.allocate(target)
        assert np.allclose(omav.wrench(omega, alpha), target, atol=1e-9 * np.abs(target).max())
        assert np.all(np.abs(alpha) <= np.pi)


def test_pseudo_inverse_is_minimum_norm_and_reports_limits(omav):
    # minimum-norm: the group components are orthogonal to the null space of A
    target = np.array([3.0, -2.0, 45.0, 0.5, -0.4, 0.2])
    omega, alpha = omav.allocate(target)
    group_sq = omega[:6] ** 2 * 2
    u = np.stack([group_sq * np.sin(alpha), group_sq * np.cos(alpha)], axis=1).ravel()
    _, s, Vt = np.linalg.svd(omav.A)
    null = Vt[6:]
    assert np.max(np.abs(null @ u)) < 1e-9 * np.abs(u).max()
    assert omav.within_limits(omega)
    huge, _ = omav.allocate([0.0, 0.0, 500.0, 0.0, 0.0, 0.0])   # 500 N > 12 x 11.1 N
    assert not omav.within_limits(huge)


def test_condition_number_of_known_cases(omav):
    # all tilts 0: every thrust is vertical, so no lateral force can be made -> rank 4, kappa = inf
    assert omav.condition_number(np.zeros(6)) == float("inf")
    # all tilts 90 deg: every thrust lies in the x-y plane, no vertical force -> rank loss as well
    assert omav.condition_number(np.full(6, np.pi / 2)) == float("inf")
    # alternating tilts: full rank; kappa^2 is the eigenvalue ratio of A_alpha A_alpha^T
    alpha = np.deg2rad(30.0) * np.array([1, -1, 1, -1, 1, -1])
    Aa = omav.A_alpha(alpha)
    ev = np.linalg.eigvalsh(Aa @ Aa.T)
    assert np.isfinite(omav.condition_number(alpha))
    assert omav.condition_number(alpha) == pytest.approx(np.sqrt(ev[-1] / ev[0]), rel=1e-9)


def test_force_efficiency_of_symmetric_tilt(omav):
    # every arm tilted by the same angle a about its own axis: the lateral components of a hexagon of
    # arms cancel, the vertical ones add -> eta_f = cos(a)
    for a in (0.2, 0.7, 1.2):
        omega = np.full(12, 800.0)
        assert omav.force_efficiency(omega, np.full(6, a)) == pytest.approx(np.cos(a), rel=1e-12)
    assert omav.force_efficiency(np.zeros(12), np.zeros(6)) == 0.0


@pytest.mark.parametrize("call", [
    lambda v: v.wrench(np.zeros(11), np.zeros(6)),
    lambda v: v.wrench(np.zeros(12), np.zeros(5)),
    lambda v: v.A_alpha(np.zeros((6, 1))),
    lambda v: v.allocate(np.zeros(5)),
    lambda v: v.hover(np.eye(4)),
])
def test_wrong_shapes_raise_shape_error(omav, call):
    with pytest.raises(ShapeError, match="shape"):
        call(omav)


@pytest.mark.parametrize("call", [
    lambda v: v.wrench(np.full(12, np.nan), np.zeros(6)),
    lambda v: v.A_alpha([0, 0, np.inf, 0, 0, 0]),
    lambda v: v.allocate([0, 0, np.nan, 0, 0, 0]),
    lambda v: v.force_efficiency(np.zeros(12), [np.nan] * 6),
])
def test_non_finite_inputs_raise(omav, call):
    with pytest.raises(NonFiniteError, match="NaN or Inf"):
        call(omav)


def test_bad_construction_is_refused():
    good = dict(mass=1.0, inertia=[0.1, 0.1, 0.1], arm_length=0.3, arm_angles=[0.0, 2.0], arm_inclinations=[0, 0],
                c_f=1e-5, c_d=0.01, spin=[1, -1, -1, 1], w_min=0.0, w_max=100.0)
    Vehicle(**good)
    with pytest.raises(ValueError, match="w_min"):
        Vehicle(**{**good, "w_min": 200.0})
    with pytest.raises(ValueError, match="spin"):
        Vehicle(**{**good, "spin": [1, 0, 1, 1]})
    with pytest.raises(ShapeError, match="spin"):
        Vehicle(**{**good, "spin": [1, -1, 1]})
    with pytest.raises(ValueError, match="mass"):
        Vehicle(**{**good, "mass": -1.0})
    with pytest.raises(ShapeError, match="at least one arm"):
        Vehicle(**{**good, "arm_angles": [], "arm_inclinations": [], "spin": []})


def test_cross_and_cross_rows_are_numpys_cross_to_the_bit_and_check_vector_survives_an_overflowing_sum():
    rng = np.random.default_rng(3)
    for scale in (1e-9, 1.0, 1e6):
        for a, b in zip(rng.normal(0, scale, (500, 3)), rng.normal(0, scale, (500, 3))):
            assert cross(a, b).tobytes() == np.cross(a, b).tobytes()
        a, b = rng.normal(0, scale, (12, 3)), rng.normal(0, scale, (12, 3))
        assert cross_rows(a, b).tobytes() == np.cross(a, b).tobytes()
    assert cross([1, 0, 0], (0.0, 1.0, 0.0)).tolist() == [0.0, 0.0, 1.0]
    huge = [1e308, 1e308, -1e308]                      # finite, but the sum overflows to inf (numpy says so)
    with pytest.warns(RuntimeWarning, match="overflow"):
        assert check_vector(huge, 3, "huge").tolist() == huge
    with pytest.raises(NonFiniteError, match="index 1"):
        check_vector([1e308, np.nan, 1e308], 3, "v")
    with pytest.raises(NonFiniteError, match="index 2"):
        check_vector([0.0, 1.0, -np.inf], 3, "v")
