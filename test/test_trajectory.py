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
from tiltrotor_ros.runtime.errors import ParameterError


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
            r = np.zeros(8 * n)
            r[8 * k:8 * k + 8] = _septic_basis(tau, 0)
            rows.append(r)
    for k in range(n - 1):
        for d in (1, 2, 3):
            r = np.zeros(8 * n)
            r[8 * k:8 * k + 8] = _septic_basis(1.0, d) / T[k] ** d
            r[8 * k + 8:8 * k + 16] -= _septic_basis(0.0, d) / T[k + 1] ** d
            rows.append(r)
    for d in (1, 2, 3):
        r = np.zeros(8 * n)
        r[0:8] = _septic_basis(0.0, d)
        rows.append(r)
        r = np.zeros(8 * n)
        r[8 * n - 8:] = _septic_basis(1.0, d)
        rows.append(r)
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
                           "e_cartwheel", "f_roll_flip", "g_pitch_flip", "hover"]
    durations = {"a_figure_eight": 29.4, "b_figure_eight_80deg": 29.4, "c_fast_figure_eight": 10.7,
                 "d_singular_translation": 36.1, "e_cartwheel": 35.5, "f_roll_flip": 16.0, "g_pitch_flip": 8.0,
                 "hover": 10.0}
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


def _move(tmp_path, duration, dx=3.0):
    """A held lateral move of dx m in ``duration`` s inside the flight volume, 1 s at rest either side."""
    x0, x1, duration = -dx / 2, dx / 2, float(duration)
    wp = [{"t": 0.0, "position": [x0, 0, 1.3], "rpy_deg": [0, 0, 0]},
          {"t": 1.0, "position": [x0, 0, 1.3], "stop": True},
          {"t": 1.0 + duration, "position": [x1, 0, 1.3], "stop": True},
          {"t": 2.0 + duration, "position": [x1, 0, 1.3]}]
    return load_trajectory(write(tmp_path, wp, name=f"move_{duration:.2f}.yaml"))


def test_body_wrenches_agree_with_finite_differences_of_the_sampled_pose():
    """The batched rigid-body wrench against one built from central differences of sample(t)'s position
    and attitude only (no analytic derivative): force m R^T (p'' - g), torque J w' + w x J w with the body
    rate w from R^T R' (skew part)."""
    from tiltrotor_ros.core.trajectory import body_wrenches

    v = Vehicle.from_params(P.load())
    traj = load_trajectory(library()["f_roll_flip"])
    t, W = body_wrenches(traj, v, per_segment=40)
    m, J, g, h = v.mass, np.diag(v.inertia), np.array([0, 0, -v.gravity]), 1e-4
    rng = np.random.default_rng(1)
    inside = [i for i in range(len(t)) if traj.times[0] + 2 * h < t[i] < traj.times[-1] - 2 * h
              and np.min(np.abs(traj.times - t[i])) > 2 * h]

    def body_rate(tc):
        R0, R1, R2 = (traj.sample(tc + d).R for d in (-h, 0.0, h))
        S = R1.T @ (R2 - R0) / (2 * h)
        return np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]]) / 2

    for i in rng.choice(inside, 25, replace=False):
        tc = t[i]
        p = [traj.sample(tc + d).p for d in (-h, 0.0, h)]
        a = (p[0] - 2 * p[1] + p[2]) / h ** 2
        w = body_rate(tc)
        dw = (body_rate(tc + h) - body_rate(tc - h)) / (2 * h)
        ref = np.concatenate([m * traj.sample(tc).R.T @ (a - g), J @ dw + np.cross(w, J @ w)])
        np.testing.assert_allclose(W[i], ref, atol=2e-3 * (1 + np.abs(ref).max()))
    speeds = v.allocate_speeds(W[::50])
    for w_row, s_row in zip(W[::50], speeds):
        np.testing.assert_allclose(s_row, v.allocate(w_row)[0], rtol=1e-12)


def test_feasibility_is_monotonic_in_duration_and_keeps_headroom(tmp_path):
    """The same 3 m move ever slower: the peak rotor speed never rises, the refused durations are the
    fastest ones, the refusal names the peak (not the first sample over the limit); with the default
    headroom (trajectory.max_rotor_speed_fraction) the fastest accepted move is flown without loss."""
    from tiltrotor_ros.core.trajectory import peak_rotor_speed
    from tiltrotor_ros.core.verdict import Criteria
    from tiltrotor_ros.sim.loop import simulate

    p = P.load()
    v, frac = Vehicle.from_params(p), p["trajectory.max_rotor_speed_fraction"]
    durations = np.round(np.arange(0.8, 2.61, 0.1), 2)
    peaks, refused = [], []
    for d in durations:
        traj = _move(tmp_path, d)
        peaks.append(peak_rotor_speed(traj, v)[0])
        try:
            assert check_feasible(traj, v, frac) == pytest.approx(peaks[-1])
            refused.append(False)
        except ParameterError as e:
            refused.append(True)
            assert f"rotor speed of {peaks[-1]:.0f} rad/s" in str(e) and "max_rotor_speed_fraction" in str(e)
    assert np.all(np.diff(peaks) < 0), peaks
    assert refused[0] and not refused[-1] and refused == sorted(refused, reverse=True)
    # the first-sample-over-the-limit numbers of the old check (1266, 1276, 1255 rad/s) were not the peaks
    assert peaks[0] > 1.4 * v.w_max
    fastest_ok = durations[refused.index(False)]
    assert peaks[refused.index(False) - 1] > frac * v.w_max >= peaks[refused.index(False)]
    traj = _move(tmp_path, fastest_ok)
    q = p.with_overrides({"sim.initial.position": [float(x) for x in traj.sample(0.0).p]})
    ticks, _ = simulate(q, traj.duration, traj.sample, estimator=True)
    err = max(np.linalg.norm(np.asarray(k.obs.position) - traj.sample(k.obs.t).p) for k in ticks)
    assert err < Criteria.from_params(p).lost_position_error, (fastest_ok, err)


def write_samples(tmp_path, rows, name="sampled.yaml"):
    f = tmp_path / name
    f.write_text(yaml.safe_dump({"name": "s", "samples": rows}))
    return f


def rows_of(traj, times, rates=True):
    """Samples of a trajectory at ``times``: its p, v, a, j, attitude and (with ``rates``) body rates."""
    out = []
    for t in times:
        r = traj.sample(float(t))
        row = {"t": float(t), **{k: [float(x) for x in getattr(r, a)] for k, a in
                                 (("position", "p"), ("velocity", "v"), ("acceleration", "a"), ("jerk", "j"))},
               "rpy_deg": [float(x) for x in Rotation.from_matrix(r.R).as_euler("xyz", degrees=True)]}
        if rates:
            row["angular_velocity"] = [float(x) for x in r.R.T @ r.omega]
        out.append(row)
    return out


def test_a_sampled_septic_is_reproduced_exactly_between_its_samples(tmp_path):
    # one waypoint segment is one septic per axis: the septic Hermite interpolant of its samples is that septic
    seg = load_trajectory(write(tmp_path, [{"t": 0.0, "position": [0.0, 0.0, 1.0]},
                                           {"t": 2.0, "position": [0.6, -0.3, 1.4]}]))
    sampled = load_trajectory(write_samples(tmp_path, rows_of(seg, np.linspace(0.0, 2.0, 9))))
    for t in np.linspace(0.0, 2.0, 173):
        a, b = seg.sample(t), sampled.sample(t)
        for k in ("p", "v", "a", "j"):
            assert np.allclose(getattr(a, k), getattr(b, k), atol=1e-9), (t, k)
    assert sampled.duration == 2.0 and sampled.profiles is not None
    # and the feasibility check sees the same wrenches (the sampled file's own attitude profile; other sample instants)
    from tiltrotor_ros.core.trajectory import peak_rotor_speed

    omav = Vehicle.from_params(P.load())
    assert peak_rotor_speed(sampled, omav)[0] == pytest.approx(peak_rotor_speed(seg, omav)[0], rel=1e-5)


def test_a_sampled_turn_at_a_constant_rate_is_exact_and_rates_are_estimated_without_them(tmp_path):
    # a yaw turn at a constant 0.5 rad/s, held still (rest at the ends: the first and last samples turn with
    # zero rate, so only the interior is compared)
    rate = 0.5
    rows = []
    times = np.linspace(0.0, 4.0, 41)
    for t in times:
        rest = t in (0.0, 4.0)
        rows.append({"t": float(t), "position": [0.0, 0.0, 1.0], "velocity": [0.0] * 3, "acceleration": [0.0] * 3,
                     "jerk": [0.0] * 3, "rpy_deg": [0.0, 0.0, float(np.rad2deg(rate * t))],
                     "angular_velocity": [0.0, 0.0, 0.0 if rest else rate]})
    traj = load_trajectory(write_samples(tmp_path, rows))
    for t in np.linspace(0.5, 3.5, 31):
        r = traj.sample(t)
        yaw = Rotation.from_matrix(r.R).as_euler("xyz")[2]
        assert yaw == pytest.approx(rate * t, abs=1e-9)
        assert np.allclose(r.omega, [0.0, 0.0, rate], atol=1e-9) and np.allclose(r.psi, 0.0, atol=1e-9)
    # without the rates: estimated from the neighbouring samples, the same turn in the interior
    for row in rows:
        del row["angular_velocity"]
    est = load_trajectory(write_samples(tmp_path, rows, "estimated.yaml"))
    for t in np.linspace(0.5, 3.5, 31):
        assert np.allclose(est.sample(t).omega, [0.0, 0.0, rate], atol=1e-9)


@pytest.mark.parametrize("edit, fragment, index", [
    (lambda r: r[1].pop("jerk"), "missing field 'jerk'", 1),
    (lambda r: r[2].update(t=0.1), "times must increase", 2),
    (lambda r: r[-1].update(velocity=[0.1, 0.0, 0.0]), "starts and ends at rest: velocity", 4),
    (lambda r: r[0].update(speed=1.0), "unknown field(s) ['speed']", 0),
    (lambda r: r[3].update(position=[0.0, 9.0, 1.0]), "outside the flight volume", 3),
    (lambda r: r[2].update(rpy_deg=[0.0, "x", 0.0]), "rpy_deg must be a list of three finite numbers", 2),
])
def test_bad_sample_files_name_file_sample_and_problem(tmp_path, edit, fragment, index):
    seg = load_trajectory(write(tmp_path, [{"t": 0.0, "position": [0.0, 0.0, 1.0]},
                                           {"t": 2.0, "position": [0.6, -0.3, 1.4]}]))
    rows = rows_of(seg, np.linspace(0.0, 2.0, 5))
    edit(rows)
    f = write_samples(tmp_path, rows)
    with pytest.raises(ParameterError) as exc:
        load_trajectory(f)
    assert fragment in str(exc.value) and f"sample {index}:" in str(exc.value) and str(f) in str(exc.value)
