"""Morphology analysis (studies/morphology/model.py, studies/morphology/cli.py) against independent formulations and
analytic results: envelope vertices rebuilt force by force, the hexacopter's closed forms, volumes of
a cube and a ball, the inertia of a tube by numerical integration, the full reachable set against
analytic bounds; bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tiltrotor_ros.studies.morphology.model import FixedRotorDesign, MassModel, Morphology, directions, metrics, volume

F = 3.86e-4 * 250.0 ** 2            # 24.125 N per rotor group (the default limits)


def wrench_of_groups(m: Morphology, alpha, force):
    """Sum each group's force and moment, built from scipy rotations (not from the allocation matrix)."""
    f_tot, t_tot = np.zeros(3), np.zeros(3)
    for i in range(m.n):
        arm = Rotation.from_euler("ZY", [m.gamma[i] + m.theta[i], -m.beta[i]])     # intrinsic: Rz then Ry'
        thrust = force[i] * (arm * Rotation.from_euler("x", alpha[i])).apply([0.0, 0.0, 1.0])
        p = m.arm_length * arm.apply([1.0, 0.0, 0.0])
        f_tot += thrust
        t_tot += np.cross(p, thrust) - m.spin[i] * m.c_d * thrust
    return np.concatenate([f_tot, t_tot])


@pytest.mark.parametrize("beta_deg,theta_deg", [(0.0, 0.0), (35.26, 0.0), (20.0, 12.0)])
def test_envelope_vertices_are_reached_within_the_limits(beta_deg, theta_deg):
    m = Morphology(6, beta=np.deg2rad(beta_deg) * (-1.0) ** np.arange(6), theta=np.full(6, np.deg2rad(theta_deg)))
    d = directions(0.5)
    rng = np.random.default_rng(0)
    rf = m.force_envelope(d)
    rt = m.torque_envelope(d, np.array([0.0, 0.0, m.mass * 9.81]))
    A = m.allocation()
    for k in rng.choice(len(d), 8, replace=False):
        for w in (np.concatenate([rf[k] * d[k], np.zeros(3)]), np.concatenate([[0, 0, m.mass * 9.81], rt[k] * d[k]])):
            alpha, force = m.vertex_command(A, w)
            assert force.max() == pytest.approx(F, rel=1e-9)            # on the boundary: one group at its limit
            assert np.all(force <= F * (1 + 1e-9))
            np.testing.assert_allclose(wrench_of_groups(m, alpha, force), w, atol=1e-8)
    # a little further out, the pseudo-inverse command needs more than a group can give
    _, force = m.vertex_command(A, np.concatenate([1.001 * rf[3] * d[3], np.zeros(3)]))
    assert force.max() > F


def test_hexacopter_closed_forms():
    m = Morphology(6)
    d = directions(0.1)
    r = m.force_envelope(d)
    up = np.argmin(np.linalg.norm(d - [0, 0, 1], axis=1))
    assert r[up] == pytest.approx(6 * F) and r.max() == pytest.approx(6 * F)
    # lateral force with zero torque: the minimum-norm command is x_i = (2/n)(t_i . f), so |f| <= n F / 2
    assert r.min() == pytest.approx(3 * F)
    eta = m.eta_f_hover(d)
    # hover along y: sum |t_i . y| = 4 of six tangents at 60 deg: eta = 1 / ((2/6) 4) = 0.75
    assert eta.min() == pytest.approx(0.75) and eta.max() == pytest.approx(1.0)


def test_volumes_of_a_cube_and_a_ball():
    d = directions(0.1)
    assert volume(d, np.full(len(d), 2.0)) == pytest.approx(4 / 3 * np.pi * 8, rel=5e-3)
    # a box-shaped envelope: three bidirectional rotors along the axes at O_B, no drag: |f_k| <= F each
    box = FixedRotorDesign("box", positions=np.zeros((3, 3)), axes=np.eye(3), spin=np.ones(3), f_max=F,
                           bidirectional=True, c_d=0.0)
    r = box.force_envelope(d)
    np.testing.assert_allclose(r, F / np.abs(d).max(axis=1), rtol=1e-9)
    assert volume(d, r) == pytest.approx((2 * F) ** 3, rel=2e-3)


def test_tube_and_rotor_inertia_by_numerical_integration():
    """One arm (tube of radii r1 < r2, length L from O_B along x_B) and its rotor group, integrated over
    their volumes about O_B, against the mass model's corrected eqs. (39)-(41)."""
    mm = MassModel(core_mass=0.0, actuation_mass=0.0, rotor_group_mass=0.0, tube_mass_per_length=0.4,
                   tube_radius_inner=0.01, tube_radius_outer=0.03)
    L = 0.3
    got = mm.inertia(np.eye(3)[None], L)
    # tube: mass 0.4 L spread uniformly over r in [r1, r2], phi, x in [0, L]
    r = np.linspace(0.01, 0.03, 41)
    phi = np.linspace(0, 2 * np.pi, 73)[:-1]
    x = np.linspace(0, L, 301)
    R, PH, X = np.meshgrid(r, phi, x, indexing="ij")
    Y, Z = R * np.cos(PH), R * np.sin(PH)

    def dens(f):                                       # integral of f r dr dphi dx (phi: periodic rectangle rule)
        return np.trapezoid(np.trapezoid((f * R).sum(axis=1) * (2 * np.pi / len(phi)), r, axis=0), x)

    mass = dens(np.ones_like(R))
    J = np.array([[dens(Y ** 2 + Z ** 2), -dens(X * Y), -dens(X * Z)],
                  [-dens(X * Y), dens(X ** 2 + Z ** 2), -dens(Y * Z)],
                  [-dens(X * Z), -dens(Y * Z), dens(X ** 2 + Y ** 2)]]) * (0.4 * L / mass)
    np.testing.assert_allclose(got, J, rtol=2e-3, atol=1e-9)
    # a rotor group alone (a point-like cylinder at L): its mass times L^2 about y and z, plus its own
    rg = MassModel(core_mass=0.0, actuation_mass=0.0, rotor_group_mass=0.25, tube_mass_per_length=0.0,
                   rotor_radius=0.03, rotor_height=0.065)
    Jr = rg.inertia(np.eye(3)[None], L)
    own = 0.25 * (3 * 0.03 ** 2 + 0.065 ** 2) / 12
    assert Jr[0, 0] == pytest.approx(own)
    assert Jr[1, 1] == pytest.approx(0.5 * (own + 0.25 * 0.03 ** 2 / 2) + 0.25 * L ** 2)


def test_octahedron_and_table2_inertia():
    b = Morphology(6, beta=np.deg2rad(35.26439) * (-1.0) ** np.arange(6))
    P = b.arm_rotations()[:, :, 0]
    np.testing.assert_allclose(np.abs(P @ P.T), np.kron(np.ones((2, 2)), np.eye(3)), atol=1e-5)
    # Table 2's inertia (L = 0.3 m) from the mass model's component values
    np.testing.assert_allclose(np.diag(Morphology(6).inertia), [0.0725, 0.0725, 0.1439], atol=1e-4)
    np.testing.assert_allclose(np.diag(b.inertia), [0.0959, 0.0959, 0.0972], atol=1e-4)


def test_full_reachable_set_contains_the_pinv_envelope_within_analytic_bounds():
    m = Morphology(6)
    d = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.6, 0.0, 0.8]])
    full = m.reachable_force(d)
    inner = m.force_envelope(d)
    assert np.all(full >= inner * (1 - 1e-6))
    assert full[2] == pytest.approx(6 * F, rel=1e-4)
    # along x each group can add at most F |t_i . x| (its force plane is span{t_i, z}): sum = 2 sqrt(3) F
    assert 3 * F * 1.05 < full[0] <= 2 * np.sqrt(3) * F * (1 + 1e-6)
    assert 3 * F * 1.05 < full[1] <= 4 * F * (1 + 1e-6)


def test_metrics_keys_and_an_impossible_direction():
    res = metrics(Morphology(6), directions(0.5))
    for k in ("f_min_N", "f_max_N", "f_mean_N", "f_vol_N3", "tau_min_Nm", "tau_max_Nm", "tau_vol_Nm3",
              "eta_f_hover_min", "eta_f_hover_max", "mass_kg", "inertia_kgm2", "theta_deg", "beta_deg"):
        assert k in res
    # all arms along +-z (beta = 90 deg): the groups can only push in the x-y plane, no vertical force at all
    flat = Morphology(6, beta=np.full(6, np.pi / 2) * (-1.0) ** np.arange(6))
    r = flat.force_envelope(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]))
    assert r[0] == 0.0 and r[1] > 0


@pytest.mark.parametrize("kwargs,fragment", [
    ({"n": 0}, "n >= 1"),
    ({"n": 6, "beta": [0, 0, np.nan, 0, 0, 0]}, "beta must be finite"),
    ({"n": 6, "theta": [0, 0, 0]}, "theta must have one entry per arm"),
    ({"n": 6, "w_min": 300.0}, "w_min (300.0 rad/s) must not exceed w_max"),
])
def test_bad_morphologies_are_refused(kwargs, fragment):
    with pytest.raises(ValueError) as e:
        Morphology(**kwargs)
    assert fragment in str(e.value)


def test_cli_refuses_bad_input_and_writes_json(tmp_path):
    r = subprocess.run([sys.executable, "-m", "tiltrotor_ros.studies.morphology.cli", "evaluate", "--w-min", "300",
                        "--out", str(tmp_path / "bad")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "w_min" in r.stderr
    r = subprocess.run([sys.executable, "-m", "tiltrotor_ros.studies.morphology.cli", "evaluate", "--step", "0.5",
                        "--beta-deg", "35.26", "-35.26", "35.26", "-35.26", "35.26", "-35.26",
                        "--out", str(tmp_path / "ok")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    res = json.loads((tmp_path / "ok" / "evaluate.json").read_text())
    assert res["f_min_N"] == pytest.approx(96.5, rel=0.01)
    assert (tmp_path / "ok" / "evaluate.png").stat().st_size > 10_000


@pytest.mark.parametrize("starts, step", [(1, 0.5), pytest.param(8, 0.25, marks=pytest.mark.full)],
                         ids=["one start", "the study's eight starts"])
def test_optimising_cost_13_finds_the_level_arms_of_a_hexacopter(starts, step):
    """(13) maximises the force along z_B: every arm level (beta = 0) and balanced; f_z = 6 groups."""
    from tiltrotor_ros.studies.morphology.optimize import optimize

    x, cost, costs, _ = optimize(13, starts=starts, seed=1, step=step, progress=False)
    assert len(costs) == starts
    assert -cost == pytest.approx(6 * F, rel=3e-3) and np.all(np.abs(np.rad2deg(x[6:])) < 6.0)
    m = Morphology(6, theta=x[:6], beta=x[6:])
    assert m.force_envelope(np.array([[0.0, 0.0, 1.0]]))[0] == pytest.approx(-cost)
