"""The FAST-Hex as a second vehicle of the graph: its MuJoCo plant against the paper's allocation and a hand
calculation of its hover power, its tilt (constant, profile, singular ones refused), the regulator closed loop, and
scripts/run.sh --vehicle fasthex through the graph, the bag, the verdict and the replay."""

import json
import math
import subprocess
import sys

import mujoco
import numpy as np
import pytest
import yaml

from conftest import fly
from tiltrotor_ros.core import params as P
from tiltrotor_ros.runtime.errors import ParameterError

VEHICLE_FILE = P.params_dir() / "fasthex" / "vehicle.yaml"


def fasthex_params(**overrides):
    base = P.load(extra_files=[VEHICLE_FILE])
    return base.with_overrides(overrides) if overrides else base


def plant_at(alpha_deg, beta_deg, **overrides):
    from tiltrotor_ros.sim import make_plant

    return make_plant(fasthex_params(**{"vehicle.fasthex.alpha_deg": float(alpha_deg),
                                        "vehicle.fasthex.beta_deg": float(beta_deg), **overrides}))


@pytest.mark.parametrize("alpha, beta", [(55.0, 15.0), (30.0, -20.0), (-40.0, 5.0)])
def test_the_plants_wrench_is_the_papers_allocation(alpha, beta):
    """MuJoCo's net actuator wrench (sites, gears) for random rotor speeds equals F(alpha, beta) c_f w^2 of the
    model, whose columns come from eqs. (3)-(4) (and which test_fasthex checks against the printed eq. 5)."""
    from tiltrotor_ros.sim.fasthex import FastHexPlant

    plant = plant_at(alpha, beta)
    assert isinstance(plant, FastHexPlant)
    rng = np.random.default_rng(3)
    F = plant.vehicle.fasthex.allocation(math.radians(alpha), math.radians(beta))
    for _ in range(3):
        w = np.zeros(12)
        w[:6] = rng.uniform(100.0, 600.0, 6)
        plant.set_actuator_state(w, np.zeros(6))
        np.testing.assert_allclose(plant.applied_wrench_body(), F @ (plant.vehicle.c_f * w[:6] ** 2),
                                   rtol=1e-9, atol=1e-9)


def test_hover_power_is_the_hand_calculation():
    """Level hover at alpha = beta = 0: each rotor at sqrt(m g / (6 c_f)), each motor at e i with eqs. (12), (14)
    worked out here from Table I's values; the plant meters exactly that for a second of hover."""
    plant = plant_at(0.0, 0.0)
    m, g, c_f = 2.4, 9.8066, 9.902e-4                   # Table I, per (rad/s)^2
    K = 9.5493 / 760.0                                  # K_E = K_T, V s/rad
    w_h = math.sqrt(m * g / (6 * c_f))
    i = (4.0e-2 + 1.896e-5 * w_h ** 2 + 2.0e-4 * w_h) / K
    p_h = 6 * (0.07 * i + K * w_h) * i
    o = plant.observe()
    start = o.position
    np.testing.assert_allclose(o.rotor_speed[:6], w_h, rtol=1e-12)
    assert np.all(o.rotor_speed[6:] == 0.0)
    for _ in range(100):
        plant.set_command(o.rotor_speed, np.zeros(6))
        o = plant.advance()
    assert o.power.power == pytest.approx(p_h, rel=1e-9)
    assert o.power.energy == pytest.approx(p_h * 1.0, rel=1e-9)
    assert np.linalg.norm(o.position - start) < 1e-6    # held still, open loop


def test_a_tilt_profile_turns_the_propellers():
    """A profile's angles are flown: the applied wrench follows F(alpha(t), beta(t)) as the sites turn, and the
    actuator state reports alpha, beta and their rates in slots 1 and 2."""
    from tiltrotor_ros.sim.fasthex import TiltProfile

    plant = plant_at(0.0, 0.0)
    prof = TiltProfile(np.array([0.0, 0.5, 1.0]), np.deg2rad([30.0, 35.0, 40.0]), np.deg2rad([0.0, 5.0, 10.0]))
    plant.vehicle = type(plant.vehicle)(plant.vehicle.fasthex, prof)
    w = np.zeros(12)
    w[:6] = 80.0
    for _ in range(50):                                 # to t = 0.5 s
        plant.set_command(w, np.zeros(6))
        o = plant.advance()
    a, b = prof.at(o.t)
    assert (math.degrees(a), math.degrees(b)) == pytest.approx((35.0, 5.0))
    np.testing.assert_allclose(o.tilt_angle[:2], [a, b])
    assert o.tilt_rate[0] == pytest.approx(prof.rates(o.t)[0]) and o.tilt_rate[0] > 0
    mujoco.mj_forward(plant.model, plant.data)          # the sites as turned for the last step (at t - dt)
    F = plant.vehicle.fasthex.allocation(*prof.at(o.t - plant.dt))
    np.testing.assert_allclose(plant.applied_wrench_body(), F @ (plant.vehicle.c_f * plant.rotor_speed ** 2), rtol=1e-6,
                               atol=1e-6)


def test_singular_tilts_are_refused_naming_the_time_and_angles(tmp_path):
    from tiltrotor_ros.sim.fasthex import TiltProfile, check_tilt, fasthex_of

    fx = fasthex_of(fasthex_params())
    check_tilt(fx, TiltProfile.fixed(0.0, 0.0), 15.0)                   # the conventional hexarotor flies
    check_tilt(fx, TiltProfile.fixed(math.radians(55), math.radians(15)), 15.0)
    with pytest.raises(ParameterError, match=r"t = 0\.00 s .*alpha = 90\.000 deg.*case 1"):
        check_tilt(fx, TiltProfile.fixed(math.pi / 2, 0.0), 15.0)
    # from 20 down to -20 deg over 4 s (beta 0) crosses case 4 (W = 0 at 3.4785 deg) first
    f = tmp_path / "profile.yaml"
    f.write_text(yaml.safe_dump({"samples": [{"t": 0.0, "alpha_deg": 20.0, "beta_deg": 0.0},
                                             {"t": 4.0, "alpha_deg": -20.0, "beta_deg": 0.0}]}))
    with pytest.raises(ParameterError, match=r"at t = 1\.[5-7]\d s the tilt alpha = 3\.[3-6]\d\d deg.*case 4") as e:
        check_tilt(fx, TiltProfile.load(f), 15.0)
    assert str(f) in str(e.value)
    f.write_text(yaml.safe_dump({"samples": [{"t": 0.0, "alpha_deg": 20.0, "beta_deg": 0.0},
                                             {"t": 0.0, "alpha_deg": 30.0, "beta_deg": 0.0}]}))
    with pytest.raises(ParameterError, match="sample 1: t = 0 s does not come after 0 s"):
        TiltProfile.load(f)


def test_the_regulator_tracks_without_ros():
    """The regulator on the plant's ground truth (no estimator), the boundary problem's first 3 s at (55, 15) and
    the hop as the conventional hexarotor: both stay on the reference."""
    from tiltrotor_ros.core import so3
    from tiltrotor_ros.core.control import State
    from tiltrotor_ros.core.regulator import Gains, Regulator
    from tiltrotor_ros.core.trajectory import flight_volume, library, load_trajectory
    from tiltrotor_ros.sim import make_plant

    for name, tilt, bound in (("boundary", (55.0, 15.0), 0.003), ("hop", (0.0, 0.0), 0.1)):
        prm = fasthex_params(**{"vehicle.fasthex.alpha_deg": tilt[0], "vehicle.fasthex.beta_deg": tilt[1]})
        traj = load_trajectory(library("fasthex")[name], flight_volume(prm))
        plant = make_plant(prm.with_overrides({k: tuple(v) for k, v in traj.start().items()}))
        b = plant.vehicle
        reg = Regulator(b.mass, b.inertia, b.gravity, b.c_f, b.w_min, b.w_max, Gains.from_params(prm))
        o, worst = plant.observe(), 0.0
        while o.t < 3.0 - 1e-9:
            s = State(o.position, o.velocity, o.acceleration, so3.matrix_xyzw(o.quat_xyzw), o.angular_velocity,
                      o.angular_acceleration)
            out = reg.update(s, traj.sample(o.t), b.allocation(o.t))
            w = np.zeros(12)
            w[:6] = out.speeds
            plant.set_command(w, np.zeros(6))
            o = plant.advance()
            worst = max(worst, float(np.linalg.norm(traj.sample(o.t).p - o.position)))
        assert o.failsafe == "off"
        assert 1e-5 < worst < bound, (name, worst)


def test_commands_on_rotors_it_does_not_have_are_refused():
    plant = plant_at(55.0, 15.0)
    w = np.full(12, 100.0)
    assert "rotor_speed[6] is not 0" in plant.check_command(w, np.zeros(6))
    assert plant.set_command(w, np.zeros(6)) is False


def test_run_vehicle_fasthex_through_the_graph(tmp_path):
    """scripts/run.sh --vehicle fasthex: the hop flown by plant, estimator, regulator, trajectory and recorder in
    lockstep, tracked, its energy above the hover's; the NUC side replayed from the bag gives the same commands."""
    out = tmp_path / "run"
    r = fly("hop", out, "--vehicle", "fasthex")
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["vehicle"] == "fasthex" and s["controller"] == "regulator" and s["verdict"] == "tracked"
    assert s["tilt"] == {"alpha_deg": 55.0, "beta_deg": 15.0}
    assert s["completed"] and s["position_max_error_m"] < 0.02
    # the hover at (55, 15) upright: the plant's own steady power at the hover speeds, times 3 s, is the least
    plant = plant_at(55.0, 15.0)
    hover = float(np.sum(plant.motor.steady_power(plant.observe().rotor_speed[:6]))) * 3.0
    assert hover < s["energy_j"] < 1.1 * hover
    assert s["rotor_energy_j"][6:] == [0.0] * 6
    r = subprocess.run([sys.executable, "-m", "tiltrotor_ros.tools.replay", str(out), "--nuc", "--out",
                        str(tmp_path / "replay")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "ticks into estimator, regulator" in r.stdout and "identical to the recording" in r.stdout


@pytest.mark.parametrize("args, message", [
    (["--vehicle", "quadcopter"], "--vehicle 'quadcopter': no such vehicle; one of omav, fasthex"),
    (["--vehicle", "fasthex", "--controller", "pid"], "the fasthex flies with its regulator"),
    (["--vehicle", "fasthex", "--scenario", "rotor_failure"], "scenarios are not offered for the fasthex"),
])
def test_bad_vehicle_input_exits_2_before_anything(tmp_path, args, message):
    out = tmp_path / "run"
    r = fly("hop", out, *args, timeout=120)
    assert r.returncode == 2 and message in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not out.exists()


def test_a_singular_tilt_profile_is_refused_before_the_flight(tmp_path):
    prof = tmp_path / "tilt.yaml"
    # alpha from 20 to -20 deg in 2 s passes W = 0 (case 4, 3.4785 deg) at about 0.83 s
    prof.write_text(yaml.safe_dump({"samples": [{"t": 0.0, "alpha_deg": 20.0, "beta_deg": 15.0},
                                                {"t": 2.0, "alpha_deg": -20.0, "beta_deg": 0.0}]}))
    extra = tmp_path / "p.yaml"
    extra.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"vehicle": {"fasthex": {
        "tilt_profile": str(prof)}}}}}))
    out = tmp_path / "run"
    r = fly("hop", out, "--vehicle", "fasthex", "--params-file", str(extra), timeout=120)
    assert r.returncode == 2, r.stderr
    assert "singular configuration of the FAST-Hex (case" in r.stderr and "at t = 0.8" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not out.exists()


@pytest.fixture(scope="module")
def tilted_optimum():
    """A minimum-energy optimum of problem (19) at (30, 0) deg (euler kinematics, a graded Radau mesh): a 3 s hop of
    1 m with 30 deg of yaw between hovers."""
    from tiltrotor_ros.studies.fasthex import ocp
    from tiltrotor_ros.studies.fasthex.model import FastHex, load_params

    model = FastHex(load_params())
    a = math.radians(30.0)
    wh = model.hover_speed_level(a, 0.0)
    x0 = np.zeros(18)
    x0[12:] = wh
    xf = x0.copy()
    xf[[0, 2, 4]] = [0.6, 0.5, 0.6]
    xf[10] = math.radians(30.0)
    pb = ocp.OcpProblem(alpha=a, beta=0.0, x0=x0, xf=xf, duration=3.0)
    sol = ocp.solve(model, pb, ocp.RadauMesh.graded(3.0, uniform=3, degree=6), kinematics="euler")
    assert sol.converged
    return model, sol


def test_an_optimum_becomes_a_sampled_trajectory(tilted_optimum, tmp_path):
    """The sampled file of an optimum: at its samples the acceleration is eq. (18)'s (the model's dynamics), the jerk
    the finite difference of that acceleration along the optimum; between them the reference stays on the
    optimum's path."""
    from tiltrotor_ros.core.trajectory import load_trajectory
    from tiltrotor_ros.tools.fasthex_flights import optimum_samples

    model, sol = tilted_optimum
    rows = optimum_samples(model, sol)
    F = model.allocation(sol.alpha, sol.beta)

    def acc(t):
        X, U = sol.at(np.atleast_1d(t))
        return model.dynamics(X[0], U[0], F[:3], F[3:], kinematics="euler")[[1, 3, 5]]

    for r in rows[1:-1:7]:
        np.testing.assert_allclose(r["acceleration"], acc(r["t"]), atol=1e-9)
        h = 1e-5
        np.testing.assert_allclose(r["jerk"], (acc(r["t"] + h) - acc(r["t"] - h)) / (2 * h), rtol=1e-3, atol=1e-3)
    f = tmp_path / "optimum.yaml"
    f.write_text(yaml.safe_dump({"name": "optimum", "description": "test", "samples": rows}))
    traj = load_trajectory(f, (np.array([-5.0, -5.0, -1.0]), np.array([5.0, 5.0, 5.0])))
    tm = np.linspace(0.01, 2.99, 157)
    X, _ = sol.at(tm)
    worst = max(np.linalg.norm(traj.sample(float(t)).p - x[[0, 2, 4]]) for t, x in zip(tm, X))
    assert worst < 1e-4, worst


@pytest.mark.full
def test_the_fasthex_comparisons_fly(tmp_path):
    """tools/fasthex_flights.py on the paper's (0, 0) case: the regulator on the boundary problem and the optimum
    (solved here, the refined euler one) flown, both metered; the regulator's energy is its upright hover's and
    nothing (the paper's motor model: its load torque depends on the speed alone, eq. 9c, so the 8 m climb is
    free); the optimum's planned energy is the solver's."""
    from tiltrotor_ros.studies.fasthex import cli
    from tiltrotor_ros.tools import fasthex_flights as FF

    ocp_dir = tmp_path / "ocp"
    assert cli.main(["energy", "--case", "0,0", "--kinematics", "euler", "--no-plot", "--out", str(ocp_dir)]) == 0
    doc, problems, curves = FF.fasthex(tmp_path / "out", [ocp_dir], cases=((0.0, 0.0),))
    assert problems == []
    reg, opt = doc["regulator"]["0,0"], doc["optimum_flown"]["0,0"]
    hover = doc["hover_power_w"]["0,0"] * 15.0
    assert reg["verdict"] == "tracked" and reg["energy_j"] == pytest.approx(hover, rel=0.01)
    assert opt["completed"] and opt["planned_energy_j"] == pytest.approx(
        json.loads((ocp_dir / "energy.json").read_text())["cases"][0]["models"]["euler"]["refined"]["energy_kJ"] * 1e3)
    t, p = curves["0,0"]
    from scipy.integrate import trapezoid
    assert trapezoid(p, t) == pytest.approx(opt["planned_energy_j"], rel=2e-3)
    assert (tmp_path / "out" / "runs" / "optimum_0_0" / "bag" / "bag.mcap").is_file()


def test_an_omav_trajectory_name_is_refused_for_the_fasthex(tmp_path):
    out = tmp_path / "run"
    r = fly("a_figure_eight", out, "--vehicle", "fasthex", timeout=120)
    assert r.returncode == 2 and "one of boundary, hop (params/fasthex/trajectories/)" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not out.exists()
