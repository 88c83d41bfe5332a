"""MuJoCo plant (no ROS) against independent results: the core's allocation, momentum balance,
first-order responses in closed form, free fall, sensor statistics, determinism and robustness."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import mujoco
from tiltrotor_ros.core import params as P
from tiltrotor_ros.runtime.errors import ParameterError
from tiltrotor_ros.sim.model import build_mjcf
from tiltrotor_ros.sim.plant import Plant, PlantFault


def params_with(**over):
    return P.load().with_overrides({k.replace("__", "."): v for k, v in over.items()})


@pytest.fixture(scope="module")
def base():
    return P.load()


def test_model_is_generated_from_the_parameters(base, tmp_path):
    for p in (base, base.with_overrides({"vehicle.arm_length": 0.4, "vehicle.mass": 5.0,
                                         "vehicle.inertia": (0.1, 0.11, 0.2)})):
        m = mujoco.MjModel.from_xml_string(build_mjcf(p))
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        # composite mass and rotational inertia about O_B at alpha = 0 equal the parameters
        assert np.allclose(np.diag(M[:3, :3]), p["vehicle.mass"], rtol=1e-12)
        assert np.allclose(M[3:6, 3:6], np.diag(p["vehicle.inertia"]), atol=1e-12)
        site = d.site("rotor_1").xpos - d.body("omav").xpos
        assert np.hypot(site[0], site[1]) == pytest.approx(p["vehicle.arm_length"], rel=1e-12)
    with pytest.raises(ParameterError, match="tilt_group_mass"):
        build_mjcf(base.with_overrides({"vehicle.tilt_group_mass": 0.6}))


def test_applied_wrench_equals_core_allocation(base):
    plant = Plant.from_params(base)
    rng = np.random.default_rng(0)
    for _ in range(50):
        omega = rng.uniform(plant.w_min, plant.w_max, 12)
        alpha = rng.uniform(-2 * np.pi, 2 * np.pi, 6)
        R = Rotation.random(random_state=rng)
        x, y, z, w = R.as_quat()
        plant.data.qpos[3:7] = [w, x, y, z]
        plant.set_actuator_state(omega, alpha)
        expected = plant.vehicle.wrench(omega, alpha)
        got = plant.applied_wrench_body()
        assert np.allclose(got, expected, rtol=0, atol=1e-6 * np.abs(expected).max())


def test_momentum_balance_gives_the_core_wrench():
    """Independent of MuJoCo's Jacobians: with gravity off and the vehicle at rest, the rates of change
    of total linear and angular momentum over one physics step equal the actuation wrench (world frame)."""
    p = params_with(vehicle__gravity=0.0, sim__initial__hover=False)
    rng = np.random.default_rng(1)
    for _ in range(10):
        plant = Plant.from_params(p)
        m, d = plant.model, plant.data
        omega = rng.uniform(plant.w_min, plant.w_max, 12)
        alpha = rng.uniform(-np.pi, np.pi, 6)
        plant.set_actuator_state(omega, alpha)
        mujoco.mj_subtreeVel(m, d)
        root = m.body("omav").id
        L0 = d.subtree_angmom[root].copy()
        mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        mujoco.mj_subtreeVel(m, d)
        f = plant.vehicle.mass * d.subtree_linvel[root] / plant.dt
        tau = (d.subtree_angmom[root] - L0) / plant.dt
        expected = plant.vehicle.wrench(omega, alpha)    # body = world here (level, at rest)
        assert np.allclose(f, expected[:3], rtol=1e-6, atol=1e-6 * np.abs(expected[:3]).max())
        assert np.allclose(tau, expected[3:], rtol=1e-4, atol=1e-4 * np.abs(expected[3:]).max())


def fit_time_constant(t, x, x_inf):
    """Least-squares tau of x(t) = x_inf + (x0 - x_inf) exp(-t / tau) on the log of the remaining error."""
    e = np.abs(x_inf - x)
    keep = e > 1e-3 * e[0]
    slope = np.polyfit(t[keep], np.log(e[keep]), 1)[0]
    return -1.0 / slope


def test_servo_step_is_the_first_order_lag_of_eq10(base):
    p = base.with_overrides({"vehicle.gravity": 0.0, "sim.initial.hover": False})
    plant = Plant.from_params(p)
    target = np.full(6, 0.2)       # small: the initial rate 4 rad/s stays below the 5.9 rad/s limit
    plant.set_command(np.zeros(12), target)
    plant.rotor_speed[:] = 0.0
    plant.cmd_rotor[:] = 0.0       # rotors off: nothing but the servos acts
    t, a = [0.0], [0.0]
    for _ in range(40):
        plant._last_cmd_step = plant._step   # keep the command fresh (no failsafe)
        o = plant.advance()
        t.append(o.t)
        a.append(o.tilt_angle[0])
    tau = fit_time_constant(np.array(t), np.array(a), 0.2)
    assert tau == pytest.approx(p["vehicle.tilt_time_constant"], rel=0.01)


def test_servo_torque_reacts_on_the_core(base):
    """Tilting one arm turns the core the other way about that arm's axis (total angular momentum 0)."""
    plant = Plant.from_params(base.with_overrides({"vehicle.gravity": 0.0, "sim.initial.hover": False}))
    plant.set_command(np.zeros(12), [0.5, 0, 0, 0, 0, 0])
    plant.rotor_speed[:] = 0.0
    plant.cmd_rotor[:] = 0.0       # below w_min a command is clamped; here the rotors are simply off
    for _ in range(5):
        plant._last_cmd_step = plant._step
        o = plant.advance()
    axis = plant.vehicle.arm_axes()[0]
    R = Rotation.from_quat(o.quat_xyzw).as_matrix()
    w_core = R @ o.angular_velocity
    assert w_core @ axis < -1e-3 and o.tilt_rate[0] > 1.0
    mujoco.mj_subtreeVel(plant.model, plant.data)
    assert np.abs(plant.data.subtree_angmom[plant.model.body("omav").id]).max() < 1e-9


def test_servo_respects_the_rate_limit(base):
    p = base.with_overrides({"vehicle.gravity": 0.0, "sim.initial.hover": False})
    plant = Plant.from_params(p)
    plant.set_command(np.zeros(12), np.full(6, 2.0))
    rates = []
    for _ in range(20):
        plant._last_cmd_step = plant._step
        rates.append(plant.advance().tilt_rate)
    rates = np.abs(np.array(rates))
    limit = p["vehicle.tilt_rate_max"]
    assert rates.max() <= limit * (1 + 1e-3)
    assert rates[5:].min() >= limit * 0.97     # saturated while far from the target


def test_rotor_lag_and_clamp(base):
    plant = Plant.from_params(base.with_overrides({"vehicle.gravity": 0.0, "sim.initial.hover": False}))
    plant.set_actuator_state(np.full(12, 400.0), np.zeros(6))
    plant.set_command(np.full(12, 800.0), np.zeros(6))
    t, w = [0.0], [400.0]
    for _ in range(10):
        plant._last_cmd_step = plant._step
        o = plant.advance()
        t.append(o.t)
        w.append(o.rotor_speed[0])
    tau = fit_time_constant(np.array(t), np.array(w), 800.0)
    assert tau == pytest.approx(base["vehicle.rotor_time_constant"], rel=0.01)
    plant.set_command(np.full(12, 50.0), np.zeros(6))   # below w_min: clamped up
    for _ in range(30):
        plant._last_cmd_step = plant._step
        o = plant.advance()
    assert o.rotor_speed == pytest.approx(np.full(12, base["vehicle.rotor_speed_min"]), rel=1e-3)


def test_imu_at_rest_reads_plus_g_within_noise(base):
    plant = Plant.from_params(base)           # hover allocation: the vehicle holds still in the air
    acc, gyr = [], []
    for _ in range(2000):
        plant.set_command(plant.cmd_rotor, plant.cmd_tilt)
        o = plant.advance()
        for s in o.imu:
            acc.append(s.accel - o.accel_bias)   # the true bias of that sample's tick (drift is tiny)
            gyr.append(s.gyro - o.gyro_bias)
    acc, gyr = np.array(acc), np.array(gyr)
    n = len(acc)
    sd_a = base["sim.imu.accel_noise_density"] * np.sqrt(base["sim.imu_rate"])
    sd_g = base["sim.imu.gyro_noise_density"] * np.sqrt(base["sim.imu_rate"])
    assert np.all(np.abs(acc.mean(0) - [0, 0, 9.81]) < 4.5 * sd_a / np.sqrt(n) + 1e-4)
    assert np.all(np.abs(gyr.mean(0)) < 4.5 * sd_g / np.sqrt(n) + 1e-5)
    assert np.allclose(acc.std(0), sd_a, rtol=0.1) and np.allclose(gyr.std(0), sd_g, rtol=0.1)
    assert np.abs(o.position - [0, 0, 1]).max() < 1e-6


def test_mocap_rate_latency_and_noise(base):
    plant = Plant.from_params(base)
    got = []   # (arrival stamp, sample)
    for _ in range(400):
        plant.set_command(plant.cmd_rotor, plant.cmd_tilt)
        o = plant.advance()
        got += [(o.stamp_ns, s) for s in o.mocap]
    stamps = np.array([s.stamp_ns for _, s in got])
    assert np.all(np.diff(stamps) == 50_000_000)                 # 20 Hz
    lat = np.array([arr - s.stamp_ns for arr, s in got])
    assert np.all(lat == 20_000_000)                              # sim.mocap.latency
    pos = np.array([s.position for _, s in got])
    assert np.allclose(pos.std(0), base["sim.mocap.position_std"], rtol=0.2)
    assert np.abs(pos.mean(0) - [0, 0, 1]).max() < 4 * base["sim.mocap.position_std"] / np.sqrt(len(pos))
    rv = np.array([(Rotation.from_quat(s.quat_xyzw)).as_rotvec() for _, s in got])
    assert np.allclose(rv.std(0), base["sim.mocap.attitude_std"], rtol=0.2)


def test_free_fall_accelerates_at_g(base):
    # no command and no failsafe within the 0.5 s (its timeout 10 s): rotors stay at 0 (the initial state)
    plant = Plant.from_params(base.with_overrides({"sim.initial.hover": False, "sim.initial.position": (0.0, 0.0, 2.5),
                                       "sim.command_timeout": 10.0}))
    for _ in range(50):
        o = plant.advance()
    assert o.velocity[2] == pytest.approx(-9.81 * o.t, abs=1e-9)
    assert o.acceleration[2] == pytest.approx(-9.81, abs=1e-9)
    # position: semi-implicit Euler adds g t dt / 2 (2.5 mm here) to the analytic 1/2 g t^2
    assert o.position[2] == pytest.approx(2.5 - 0.5 * 9.81 * o.t ** 2, abs=0.5 * 9.81 * o.t * plant.dt + 1e-9)
    assert np.abs(o.imu[-1].accel - o.accel_bias).max() < 6 * 2.3e-3 * 10   # specific force ~ 0


def run_streams(params, ticks=60):
    plant = Plant.from_params(params)
    imu, mocap = [], []
    for _ in range(ticks):
        plant.set_command(plant.cmd_rotor * 1.001, plant.cmd_tilt + 0.01)
        o = plant.advance()
        imu += [np.concatenate([s.accel, s.gyro]) for s in o.imu]
        mocap += [np.concatenate([s.position, s.quat_xyzw]) for s in o.mocap]
    return np.array(imu), np.array(mocap), o.position


def test_same_seed_identical_streams_different_seed_different_noise(base):
    a = run_streams(base)
    b = run_streams(base)
    c = run_streams(base.with_overrides({"sim.seed": 1}))
    for x, y in zip(a, b):
        assert np.array_equal(x, y)                # bit for bit
    assert not np.array_equal(a[0], c[0]) and not np.array_equal(a[1], c[1])
    assert np.array_equal(a[2], c[2])              # noise only: same physics


@pytest.mark.parametrize("rotor,tilt,fragment", [
    ([np.nan] + [700.0] * 11, [0.0] * 6, "NaN or Inf"),
    ([700.0] * 12, [0.0] * 5 + [np.inf], "NaN or Inf"),
    ([700.0] * 11, [0.0] * 6, "shape"),
    ([700.0] * 12, [0.0] * 7, "shape"),
    ([700.0] * 11 + [-1.0], [0.0] * 6, "outside"),
    ([700.0] * 11 + [1300.0], [0.0] * 6, "outside"),
    ([700.0] * 12, [0.0] * 5 + [30.0], "tilt_command_limit"),
])
def test_bad_commands_are_rejected_and_the_last_valid_held(base, rotor, tilt, fragment):
    plant = Plant.from_params(base)
    good_w, good_a = plant.cmd_rotor.copy(), plant.cmd_tilt.copy()
    assert not plant.set_command(rotor, tilt)
    assert plant.counters.commands_rejected == 1 and fragment in plant.counters.last_reject_reason
    assert np.array_equal(plant.cmd_rotor, good_w) and np.array_equal(plant.cmd_tilt, good_a)
    o = plant.advance()
    assert np.all(np.isfinite(o.position)) and np.allclose(o.rotor_speed, good_w)


def test_wound_arms_start_wound(base):
    wound = (2 * np.pi, 2 * np.pi, 0.0, 0.0, -2 * np.pi, 4 * np.pi)
    plant = Plant.from_params(base.with_overrides({"sim.initial.tilt_angle": wound}))
    o = plant.observe()
    assert np.allclose(o.tilt_angle, wound, atol=1e-9)
    for _ in range(20):
        plant.set_command(plant.cmd_rotor, plant.cmd_tilt)
        o = plant.advance()
    assert np.allclose(o.tilt_angle, wound, atol=1e-6) and np.abs(o.position - [0, 0, 1]).max() < 1e-6


def test_divergence_latches_a_fault(base):
    plant = Plant.from_params(base)
    plant.data.qvel[0] = np.nan
    with pytest.raises(PlantFault, match="diverged"):
        plant.advance()
    with pytest.raises(PlantFault):
        plant.advance()
    with pytest.raises(PlantFault):
        plant.set_command(plant.cmd_rotor, plant.cmd_tilt)
