"""Trajectories: the position spline against its defining conditions and the minimum-snap property
(by quadrature, independent of the closed form); the attitude against finite differences; the
shipped library loads; every kind of bad waypoint file is refused with file, waypoint and problem."""

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from tiltrotor_ros.core import params as P
from tiltrotor_ros.core.trajectory import _septic_basis, _spline, check_feasible, library, load_trajectory
from tiltrotor_ros.core.vehicle import Vehicle
from tiltrotor_ros.errors import ParameterError


def write(tmp_path, waypoints, name="user.yaml", **extra):
    f = tmp_path / name
    f.write_text(yaml.safe_dump({"name": "t", "waypoints": waypoints, **extra}))
    return f


def test_spline_interpolates_is_c6_and_at_rest():
    rng = np.random.default_rng(0)
    times = np.cumsum(np.concatenate([[0.0], rng.uniform(0.5, 3.0, 5)]))
    pts = rng.uniform(-1, 1, (6, 3))
    c = _spline(times, pts)
    T = np.diff(times)
    val = lambda k, tau, d: np.array([_septic_basis(tau, d) @ c[k, ax] for ax in range(3)]) / T[k] ** d  # noqa
    for k in range(5):
        assert np.allclose(val(k, 0.0, 0), pts[k]) and np.allclose(val(k, 1.0, 0), pts[k + 1])
    for k in range(4):
        for d in range(1, 7):
            assert np.allclose(val(k, 1.0, d), val(k + 1, 0.0, d), atol=1e-6 * max(1, np.abs(val(k, 1.0, d)).max()))
    for d in (1, 2, 3):
        assert np.allclose(val(0, 0.0, d), 0, atol=1e-9) and np.allclose(val(4, 1.0, d), 0, atol=1e-9)


def snap_cost(c, T, n=400):
    tau = (np.arange(n) + 0.5) / n
    total = 0.0
    for k in range(len(T)):
        s = np.array([[_septic_basis(x, 4) @ c[k, ax] for ax in range(3)] for x in tau]) / T[k] ** 4
        total += (s ** 2).sum() * T[k] / n
    return total


def test_spline_has_the_least_snap_of_all_c3_splines_through_the_points():
    times = np.array([0.0, 1.5, 3.0, 5.0])
    pts = np.array([[0, 0, 1], [1, 0.5, 1.2], [0.2, -0.4, 1.5], [0, 0, 1]], float)
    c = _spline(times, pts)
    T = np.diff(times)
    best = snap_cost(c, T)
    rng = np.random.default_rng(1)
    # perturbations that keep positions, rest at the ends and C3 continuity (the problem's constraints)
    rows = []
    n = len(T)
    for k in range(n):
        for tau in (0.0, 1.0):
            r = np.zeros(8 * n); r[8 * k:8 * k + 8] = _septic_basis(tau, 0); rows.append(r)
    for k in range(n - 1):
        for d in (1, 2, 3):
            r = np.zeros(8 * n)
            r[8 * k:8 * k + 8] = _septic_basis(1.0, d) / T[k] ** d
            r[8 * k + 8:8 * k + 16] -= _septic_basis(0.0, d) / T[k + 1] ** d
            rows.append(r)
    for d in (1, 2, 3):
        r = np.zeros(8 * n); r[0:8] = _septic_basis(0.0, d); rows.append(r)
        r = np.zeros(8 * n); r[8 * n - 8:] = _septic_basis(1.0, d); rows.append(r)
    C = np.array(rows)
    null = np.linalg.svd(C)[2][len(rows):]
    for _ in range(20):
        delta = (null.T @ rng.normal(0, 0.05, null.shape[0])).reshape(n, 8)
        pert = c.copy()
        pert[:, 0, :] += delta
        assert snap_cost(pert, T) > best


def test_attitude_rates_match_finite_differences_and_flips_return_home():
    traj = load_trajectory(library()["f_roll_flip"])
    h = 1e-5
    for t in np.linspace(5.1, 9.9, 13):
        r0, r1, r2 = traj.sample(t - h), traj.sample(t), traj.sample(t + h)
        w_body = Rotation.from_matrix(r0.R.T @ r2.R).as_rotvec() / (2 * h)
        assert np.allclose(r1.R @ w_body, r1.omega, atol=1e-5)
        assert np.allclose((r2.omega - r0.omega) / (2 * h), r1.psi, atol=1e-3)
        assert np.allclose(r1.p, [0, 0, 1.5]) and np.allclose(r1.v, 0, atol=1e-9)
    # the flip turns the body once about x_B: integrate the rate
    ts = np.linspace(5.0, 10.0, 5001)
    angle = sum(traj.sample(t).omega[0] for t in ts) * (ts[1] - ts[0])
    assert angle == pytest.approx(2 * np.pi, rel=1e-3)
    assert np.allclose(traj.sample(16.0).R, np.eye(3), atol=1e-9)


def test_the_library_loads_and_is_feasible():
    p = P.load()
    v = Vehicle.from_params(p)
    lib = library()
    assert sorted(lib) == ["a_figure_eight", "b_figure_eight_80deg", "c_fast_figure_eight", "d_singular_translation",
                           "e_cartwheel", "f_roll_flip", "g_pitch_flip"]
    durations = {"a_figure_eight": 29.4, "b_figure_eight_80deg": 29.4, "c_fast_figure_eight": 10.7,
                 "d_singular_translation": 36.1, "e_cartwheel": 35.5, "f_roll_flip": 16.0, "g_pitch_flip": 8.0}
    for name, path in lib.items():
        traj = load_trajectory(path)
        assert traj.duration == pytest.approx(durations[name])
        check_feasible(traj, v)
    b = load_trajectory(lib["b_figure_eight_80deg"])
    tilt = max(np.rad2deg(np.arccos(np.clip(b.sample(t).R[2, 2], -1, 1))) for t in np.arange(0, 29.4, 0.05))
    assert 60 < tilt <= 85
    e = load_trajectory(lib["e_cartwheel"])
    assert np.rad2deg(np.abs(e.phi[:, 2]).sum()) == pytest.approx(720.0)       # two full turns about z_B


GOOD = [{"t": 0.0, "position": [0, 0, 1], "rpy_deg": [0, 0, 0]}, {"t": 2.0, "position": [0.5, 0, 1]}]


@pytest.mark.parametrize("waypoints,fragment,index", [
    ([GOOD[0], {"t": 0.0, "position": [0.5, 0, 1]}], "times must increase", 1),
    ([GOOD[0], {"t": float("nan"), "position": [0.5, 0, 1]}], "finite number", 1),
    ([GOOD[0], {"t": 2.0, "position": [0.5, float("nan"), 1]}], "three finite numbers", 1),
    ([GOOD[0], {"t": 2.0}], "missing field 'position'", 1),
    ([GOOD[0], {"t": 2.0, "position": [3.0, 0, 1]}], "outside the flight volume", 1),
    ([GOOD[0], {"t": 2.0, "position": [0.5, 0, 1], "speed": 3}], "unknown field", 1),
    ([GOOD[0], {"t": 2.0, "position": [0.5, 0, 1], "rpy_deg": [0, 0, 0], "rotate_deg": [0, 0, 0]}], "not both", 1),
    ([{"t": 0.0, "position": [0, 0, 1], "rotate_deg": [0, 0, 90]}, GOOD[1]], "use rpy_deg", 0),
])
def test_bad_waypoint_files_name_file_waypoint_and_problem(tmp_path, waypoints, fragment, index):
    with pytest.raises(ParameterError) as e:
        load_trajectory(write(tmp_path, waypoints))
    msg = str(e.value)
    assert "user.yaml" in msg and fragment in msg and f"waypoint {index}" in msg


def test_paths_leaving_the_volume_and_unflyable_trajectories_are_refused(tmp_path):
    # a plateau without stops: the spline keeps moving through it and overshoots the volume
    plateau = [{"t": 0.0, "position": [0, 0, 1], "rpy_deg": [0, 0, 0]}, {"t": 1.0, "position": [1.9, 0, 1]},
               {"t": 2.0, "position": [1.9, 0, 1]}, {"t": 3.0, "position": [0, 0, 1]}]
    with pytest.raises(ParameterError, match="between waypoints 1 and 2 leaves the flight volume"):
        load_trajectory(write(tmp_path, plateau))
    plateau[1]["stop"] = plateau[2]["stop"] = True       # held still there: inside, and really still
    traj = load_trajectory(write(tmp_path, plateau, name="held.yaml"))
    assert max(traj.sample(t).p[0] for t in np.arange(0, 3, 0.01)) <= 1.9 + 1e-9
    assert np.allclose(traj.sample(1.5).p, [1.9, 0, 1]) and np.allclose(traj.sample(1.5).v, 0, atol=1e-9)
    fast = [{"t": 0.0, "position": [-1.0, 0, 1], "rpy_deg": [0, 0, 0]}, {"t": 0.4, "position": [1.0, 0, 1]}]
    p = P.load()
    with pytest.raises(ParameterError, match="rotor speed of .* slow it down") as e:
        check_feasible(load_trajectory(write(tmp_path, fast, name="fast.yaml")), Vehicle.from_params(p))
    assert "fast.yaml" in str(e.value)
    with pytest.raises(ParameterError, match="unknown key"):
        load_trajectory(write(tmp_path, GOOD, speed=2))
    with pytest.raises(ParameterError, match="file not found"):
        load_trajectory(tmp_path / "nope.yaml")
