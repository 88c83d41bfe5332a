"""Scenarios (sim/scenario.py) and their physics in the plant core (sim/plant.py) against independent
results: a failed rotor's thrust against the vehicle model's wrench without it, first-order decays in
closed form, rate limits, sensor timings, aerodynamic forces recomputed from the vehicle geometry, the
1-cosine gust's profile and the Dryden turbulence's spectrum against the model's PSD (sim/wind.py)."""

import math

import mujoco
import numpy as np
import pytest
import yaml
from scipy.signal import welch
from scipy.spatial.transform import Rotation

from tiltrotor_ros.core import params as P
from tiltrotor_ros.runtime.errors import ParameterError
from tiltrotor_ros.sim.plant import Plant
from tiltrotor_ros.sim.scenario import library, load_scenario
from tiltrotor_ros.sim.wind import DrydenTurbulence, dryden_psd, low_altitude


def scenario(tmp_path, *events, name="s"):
    f = tmp_path / f"{name}.yaml"
    f.write_text(yaml.safe_dump({"name": name, "events": list(events)}))
    return f


def plant_with(tmp_path, *events, **over):
    p = P.load().with_overrides({"sim.scenario": str(scenario(tmp_path, *events)), **over})
    return Plant.from_params(p)


def hold_ticks(plant, n):
    """Advance ``n`` ticks, each commanding the plant's own last command (open loop)."""
    out = []
    for _ in range(n):
        plant.set_command(plant.cmd_rotor, plant.cmd_tilt)
        out.append(plant.advance())
    return out


def test_every_shipped_scenario_is_valid():
    lib = library()
    assert {"rotor_failure", "servo_stuck", "mocap_dropout", "wind_moderate"} <= set(lib)
    for path in lib.values():
        s = load_scenario(path)
        assert s.events and all(e.t >= 0 for e in s.events)


@pytest.mark.parametrize("events,fragment", [
    ([{"t": 1.0, "kind": "rotor_failure", "rotor": 13}],
     "event 0 (rotor_failure): field 'rotor' must be an integer 1..12"),
    ([{"t": 1.0, "kind": "meteor"}], "event 0: kind must be one of"),
    ([{"t": -1.0, "kind": "mocap_dropout", "duration": 1.0}], "event 0 (mocap_dropout): t must be"),
    ([{"t": 1.0, "kind": "mocap_dropout"}], "missing field 'duration'"),
    ([{"t": 1.0, "kind": "servo_stuck", "arm": 2, "speed": 3}], "unknown field(s) ['speed']"),
    ([{"t": 1.0, "kind": "rotor_failure", "rotor": 1, "thrust_fraction": 1.0}], "in [0, 1)"),
    ([{"t": 0.0, "kind": "wind", "mean": [0.1, 0.0, 0.0], "turbulence": {"altitude": 1.0}}],
     "turbulence needs a horizontal mean wind"),
    ([{"t": 0.0, "kind": "wind", "mean": [3.0, 0.0, 0.0]}, {"t": 2.0, "kind": "wind", "mean": [1.0, 0.0, 0.0]}],
     "event 1 (wind): wind events overlap"),
    ([{"t": 0.0, "kind": "wind", "mean": [3.0, 0.0], }], "field 'mean' must be a list of three finite numbers"),
])
def test_bad_scenarios_name_the_file_the_event_and_the_field(tmp_path, events, fragment):
    f = scenario(tmp_path, *events)
    with pytest.raises(ParameterError) as err:
        load_scenario(f)
    assert str(f) in str(err.value) and fragment in str(err.value), str(err.value)


def test_an_event_after_the_run_leaves_the_physics_bit_for_bit(tmp_path):
    """The scenario machinery itself changes nothing: a late event (not windy) and none give equal streams."""
    runs = []
    for p in (P.load(), P.load().with_overrides(
            {"sim.scenario": str(scenario(tmp_path, {"t": 100.0, "kind": "imu_bias_step", "accel": [1, 0, 0]}))})):
        plant = Plant.from_params(p)
        runs.append([(o.position.tobytes(), o.rotor_speed.tobytes(), [s.accel.tobytes() for s in o.imu],
                      [s.position.tobytes() for s in o.mocap]) for o in hold_ticks(plant, 150)])
    assert runs[0] == runs[1]


def test_a_failed_rotor_makes_no_thrust_and_spins_down_with_its_time_constant(tmp_path):
    plant = plant_with(tmp_path, {"t": 0.05, "kind": "rotor_failure", "rotor": 3})
    w0 = plant.rotor_speed[2]
    assert w0 > 500.0
    obs = hold_ticks(plant, 20)
    o = obs[-1]
    # the plant applies exactly the model's wrench of the actuators with rotor 3's thrust removed
    omega = o.rotor_speed.copy()
    omega[2] = 0.0
    expected = plant.vehicle.wrench(omega, o.tilt_angle)
    assert np.allclose(plant.applied_wrench_body(), expected, atol=1e-6 * np.abs(expected).max())
    assert plant.data.actuator_force[plant._rotor_act[2]] == 0.0
    # its reported speed (ESC telemetry) decays as w0 exp(-(t - t_fail) / tau)
    tau = plant.vehicle.rotor_time_constant
    t = np.array([x.t for x in obs])
    w = np.array([x.rotor_speed[2] for x in obs])
    after = t > 0.05 + 1e-9
    assert np.allclose(w[after], w0 * np.exp(-(t[after] - 0.05) / tau), rtol=1e-3)
    rec = plant.scenario_log[0]
    assert (rec.phase, rec.kind, rec.detail["rotor"], rec.t) == ("onset", "rotor_failure", 3, 0.05)


def test_a_damaged_rotor_keeps_turning_with_a_fraction_of_its_thrust(tmp_path):
    plant = plant_with(tmp_path, {"t": 0.0, "kind": "rotor_failure", "rotor": 7, "thrust_fraction": 0.25},
                       **{"vehicle.gravity": 0.0})
    o = hold_ticks(plant, 3)[-1]
    omega = o.rotor_speed.copy()
    assert omega[6] > 0.9 * plant.rotor_speed.max()
    omega[6] *= 0.5                                    # thrust c_f w^2: a quarter of it is (w / 2)^2
    expected = plant.vehicle.wrench(omega, o.tilt_angle)
    assert np.allclose(plant.applied_wrench_body(), expected, atol=1e-6 * np.abs(expected).max())


def test_a_stuck_rotor_holds_its_speed_whatever_it_is_commanded(tmp_path):
    plant = plant_with(tmp_path, {"t": 0.0, "kind": "rotor_stuck", "rotor": 5, "speed": 300.0},
                       **{"vehicle.gravity": 0.0})
    for _ in range(60):
        plant.set_command(np.full(12, 900.0), plant.cmd_tilt)
        o = plant.advance()
    assert o.rotor_speed[4] == pytest.approx(300.0, rel=1e-6)
    assert o.rotor_speed[0] == pytest.approx(900.0, rel=1e-6)


def test_a_stuck_servo_holds_its_angle_and_a_slowed_one_turns_at_its_new_rate(tmp_path):
    plant = plant_with(tmp_path, {"t": 0.0, "kind": "servo_stuck", "arm": 2},
                       {"t": 0.0, "kind": "servo_slowed", "arm": 4, "rate_limit": 0.5, "time_constant": 0.0},
                       {"t": 0.0, "kind": "servo_slowed", "arm": 6, "rate_limit": 100.0, "time_constant": 0.05},
                       **{"vehicle.gravity": 0.0})
    a0 = plant.observe().tilt_angle
    t0 = plant.t
    for _ in range(50):
        plant.set_command(plant.cmd_rotor, a0 + 1.0)
        o = plant.advance()
    assert o.tilt_angle[1] == pytest.approx(a0[1], abs=1e-4)
    # arm 4 has turned at 0.5 rad/s (its rate limit) for the whole 0.5 s; arm 1 reached the command
    assert o.tilt_angle[3] - a0[3] == pytest.approx(0.5 * (o.t - t0), rel=0.02)
    assert o.tilt_angle[0] == pytest.approx(a0[0] + 1.0, abs=0.01)
    assert plant.scenario_log[0].detail["angle"] == pytest.approx(a0[1])
    # a servo is never made faster than it is
    assert plant.scenario_log[2].detail["rate_limit_applied"] == plant.vehicle.tilt_rate_max


def test_mocap_dropout_and_latency_spike(tmp_path):
    plant = plant_with(tmp_path, {"t": 1.0, "kind": "mocap_dropout", "duration": 0.5},
                       {"t": 2.0, "kind": "mocap_latency", "duration": 0.5, "latency": 0.1})
    got = [(o.stamp_ns, s) for o in hold_ticks(plant, 300) for s in o.mocap]
    measured = np.array([s.stamp_ns for _, s in got]) * 1e-9
    assert not np.any((measured >= 1.0 - 1e-9) & (measured < 1.5 - 1e-9))
    assert np.any(np.isclose(measured, 1.5)) and np.any(np.isclose(measured, 0.95))
    lat = {round(s.stamp_ns * 1e-9, 3): (arr - s.stamp_ns) * 1e-9 for arr, s in got}
    assert lat[2.0] == pytest.approx(0.12) and lat[2.45] == pytest.approx(0.12)
    assert lat[1.9] == pytest.approx(0.02) and lat[2.5] == pytest.approx(0.02)
    assert [r.phase for r in plant.scenario_log] == ["onset", "end", "onset", "end"]


def test_an_imu_bias_step_adds_to_the_true_biases(tmp_path):
    plant = plant_with(tmp_path, {"t": 0.5, "kind": "imu_bias_step", "accel": [0.3, 0, 0], "gyro": [0, 0, -0.02]})
    obs = hold_ticks(plant, 100)
    before, after = obs[48], obs[50]            # ticks ending at 0.49 s and 0.51 s
    rw = 10 * plant._acc_rw                      # a few samples of bias random walk between them
    assert after.accel_bias[0] - before.accel_bias[0] == pytest.approx(0.3, abs=rw)
    assert after.gyro_bias[2] - before.gyro_bias[2] == pytest.approx(-0.02, abs=10 * plant._gyr_rw)


def test_wind_forces_are_rotor_drag_and_body_drag_from_the_vehicle_geometry(tmp_path):
    """A vehicle at rest in a steady wind: the applied force is -c |w_j| v_perp summed over the rotors (axes
    from core/vehicle.py, not MuJoCo's sites) plus -1/2 rho C_d A |v| v, v = -wind."""
    wind = np.array([4.0, -2.0, 1.0])
    plant = plant_with(tmp_path, {"t": 0.0, "kind": "wind", "mean": wind.tolist()},
                       **{"vehicle.gravity": 0.0, "sim.initial.rpy_deg": [10.0, -20.0, 30.0]})
    o = plant.observe()
    plant.set_command(o.rotor_speed, o.tilt_angle)
    plant._run_events()
    plant._apply_aero()
    p = plant.sim
    R = Rotation.from_quat(o.quat_xyzw).as_matrix()
    axes = R @ plant.vehicle.thrust_axes(o.tilt_angle).T            # (3, 12) world rotor axes
    rel = -wind
    per_rotor = [-p["aero.rotor_drag_coefficient"] * o.rotor_speed[j] * (rel - (rel @ axes[:, j]) * axes[:, j])
                 for j in range(12)]
    force = np.sum(per_rotor, axis=0)
    force += -0.5 * p["aero.air_density"] * p["aero.body_drag_area"] * np.linalg.norm(rel) * rel
    m, d = plant.model, plant.data
    assert np.allclose(d.xfrc_applied.sum(axis=0)[:3], force, rtol=1e-9, atol=1e-12)
    assert np.allclose(plant.air_velocity, wind)
    # the same forces applied at their points, rotor by rotor, by MuJoCo's mj_applyFT, give the same
    # accelerations of every degree of freedom (tilt joints included) as the plant's applied wrenches
    ref = np.zeros(m.nv)
    pos = d.site_xpos[plant._rotor_sites]
    for j, b in enumerate(plant._rotor_bodies):
        mujoco.mj_applyFT(m, d, per_rotor[j], np.zeros(3), pos[j], b, ref)
    body = -0.5 * p["aero.air_density"] * p["aero.body_drag_area"] * np.linalg.norm(rel) * rel
    mujoco.mj_applyFT(m, d, body, np.zeros(3), d.qpos[:3].copy(), plant._core_body, ref)
    mujoco.mj_forward(m, d)
    qacc = d.qacc.copy()
    d.xfrc_applied[:] = 0.0
    d.qfrc_applied[:] = ref
    mujoco.mj_forward(m, d)
    assert np.allclose(qacc, d.qacc, rtol=1e-9, atol=1e-9)
    d.qfrc_applied[:] = 0.0
    mujoco.mj_forward(m, d)
    assert not np.allclose(qacc, d.qacc, rtol=1e-9, atol=1e-9)       # the drag is large enough to show


def test_a_gust_follows_the_one_minus_cosine_profile(tmp_path):
    plant = plant_with(tmp_path, {"t": 0.2, "kind": "gust", "amplitude": [0.0, 3.0, 0.0], "duration": 0.4})
    assert plant.aero
    seen = []
    for _ in range(80):
        plant.set_command(plant.cmd_rotor, plant.cmd_tilt)
        plant.advance()
        seen.append((plant.t - plant.dt, plant.air_velocity[1]))   # the air of the tick's last step
    for t, v in seen:
        x = min(max((t - 0.2) / 0.4, 0.0), 1.0)
        assert v == pytest.approx(1.5 * (1 - math.cos(2 * math.pi * x)) if 0.2 <= t <= 0.6 else 0.0, abs=1e-9)


def test_dryden_turbulence_has_the_model_spectrum_and_variance():
    sigma, L = low_altitude(5.0, 1.5)
    V, dt = 5.0, 0.01
    d = DrydenTurbulence(sigma, L, V, dt, np.random.default_rng(7))
    X = np.array([d.step() for _ in range(200_000)])
    f, Pxx = welch(X, fs=1 / dt, axis=0, nperseg=4096)
    band = (f > 0.05) & (f < 5.0)
    for i, axis in enumerate("uvw"):
        model = dryden_psd(2 * np.pi * f[band], sigma[i], L[i], V, axis)
        measured = Pxx[band, i] / (2 * np.pi)                       # per Hz -> per rad/s
        # averaged over the band the estimate matches the model within a few percent; no bin is far off
        assert np.mean(measured / model) == pytest.approx(1.0, abs=0.06), axis
        assert np.all(np.abs(np.log(measured / model)) < 0.7), axis
        assert X[:, i].std() == pytest.approx(sigma[i], rel=0.08), axis


def test_low_altitude_intensities_follow_mil_f_8785c():
    # h = 20 ft: sigma_w = 0.1 W20, sigma_u = sigma_w / (0.177 + 0.000823 * 20)^0.4, L_w = h
    s, L = low_altitude("moderate", 20 * 0.3048)
    w20 = 30 * 0.514444
    assert s[2] == pytest.approx(0.1 * w20) and s[0] == pytest.approx(0.1 * w20 / (0.177 + 0.01646) ** 0.4)
    assert L[2] == pytest.approx(20 * 0.3048) and L[0] == pytest.approx(20 / (0.177 + 0.01646) ** 1.2 * 0.3048)
