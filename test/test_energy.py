"""The electrical model (core/motor.py), the battery (core/battery.py) and the plant's metering (sim/plant.py)
against independent results: the FAST-Hex paper's hover speed and the hover power worked out by hand from its
Table I, the motor driven by a voltage and integrated as an ODE (its own current and power, not the model's
inverse formula), the exact integral of a first-order speed step, a constant-power discharge in closed form;
the battery's limits refused with the key to change."""

import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from tiltrotor_ros.core.battery import Battery
from tiltrotor_ros.core.motor import Motor
from tiltrotor_ros.core.trajectory import check_endurance, load_trajectory
from tiltrotor_ros.runtime.errors import ParameterError
from tiltrotor_ros.sim.plant import Plant
from tiltrotor_ros.studies.fasthex.model import FastHex, default_params_file, load_params

from test_params import load_with

# Table I of the FAST-Hex paper, typed in again here (not read from params/fasthex/fasthex.yaml)
KV, R, TF, DF = 760.0, 0.07, 4.0e-2, 2.0e-4
C_F, C_TAU = 9.902e-4, 1.896e-5
J_T = 0.05 * 0.0175 ** 2 + 2 * 0.007 * (0.1524 - 0.004) ** 2 / 4
M, G = 2.4, 9.8066


def hand_power(w, c_tau, wdot=0.0):
    """Eqs. (12) and (14) written out: the current, then the voltage, then their product."""
    k = 9.5493 / KV
    i = (TF + c_tau * w * w + DF * w + J_T * wdot) / k
    return (R * i + k * w) * i


def test_the_fasthex_hover_speed_and_its_power_match_the_paper_and_a_hand_calculation():
    # the paper's hover speed, 2 pi sqrt(m g / (6 c_f)) = 395.483 rad/s, is the level hover of c_f per (rev/s)^2
    rev = FastHex(load_params(coefficient_speed_unit="rev/s"))
    w = rev.hover_speed_level(0.0, 0.0)
    assert w == pytest.approx(395.483, rel=1e-4)
    c_tau = C_TAU / (2 * math.pi) ** 2
    assert rev.motor_power(w, 0.0) == pytest.approx(hand_power(w, c_tau), rel=1e-12)
    # by the numbers: i = (0.04 + 4.8027e-7 * 395.465^2 + 2e-4 * 395.465) / 0.0125649 = 15.456 A,
    # e = 0.07 * 15.456 + 0.0125649 * 395.465 = 6.051 V, e i = 93.5 W per motor (a 15 s hover: 8.42 kJ)
    assert rev.motor_power(w, 0.0) == pytest.approx(93.52, abs=0.01)
    # per (rad/s)^2, the convention that reproduces the paper's energies: 62.94 rad/s, 15.27 W per motor
    rad = FastHex(load_params())
    w = rad.hover_speed_level(0.0, 0.0)
    assert w == pytest.approx(math.sqrt(M * G / (6 * C_F)), rel=1e-12)
    assert rad.motor_power(w, 0.0) == pytest.approx(hand_power(w, C_TAU), rel=1e-12)
    assert rad.hover_energy(15.0, w) == pytest.approx(6 * 15.0 * hand_power(w, C_TAU), rel=1e-12)
    assert rad.hover_energy(15.0, w) == pytest.approx(1374.0, abs=1.0)


def test_the_omav_hover_power_matches_a_hand_calculation(omav, params):
    # params/vehicle.yaml: 4.27 kg on 12 rotors of c_f 7.1e-6, c_d 0.016 m; KDE 2315XF-885 (K_V 885), R 0.11,
    # T_f 0.005, D_f 1e-6
    w = math.sqrt(4.27 * 9.81 / (12 * 7.1e-6))
    k = 60 / (2 * math.pi * 885)
    i = (0.005 + 0.016 * 7.1e-6 * w * w + 1e-6 * w) / k
    assert omav.hover_speed() == pytest.approx(w, rel=1e-12)
    assert omav.hover_power() == pytest.approx(12 * (0.11 * i + k * w) * i, rel=1e-12)
    assert omav.hover_power() == pytest.approx(561.0, abs=1.0)
    # the plant at rest in its hover allocation meters the same power, tick after tick
    plant = Plant.from_params(params)
    for _ in range(20):
        plant.set_command(plant.cmd_rotor, plant.cmd_tilt)
        o = plant.advance()
    assert o.power.power == pytest.approx(omav.hover_power(), rel=1e-9)
    assert o.power.energy == pytest.approx(omav.hover_power() * o.t, rel=1e-9)


def voltage_driven(motor: Motor, e_of_t, t_end, w0):
    """The motor as an ODE driven by its terminal voltage e(t): i = (e - K_E w) / R, J_t dw/dt = K_T i - T_f -
    D_f w - c_tau w^2. Returns the dense solution."""
    k = 60 / (2 * math.pi * motor.velocity_constant)

    def f(t, y):
        i = (e_of_t(t) - k * y[0]) / motor.resistance
        return [(k * i - motor.friction_torque - motor.viscous_damping * y[0] - motor.drag_coefficient * y[0] ** 2)
                / motor.inertia]
    return solve_ivp(f, (0.0, t_end), [w0], dense_output=True, rtol=1e-11, atol=1e-9, method="DOP853"), k


def test_power_and_current_match_a_voltage_driven_motor_integrated_as_an_ode(omav):
    motor = omav.motor
    e_of_t = lambda t: 8.0 + 3.0 * math.sin(7.0 * t) + 2.0 * (t > 0.6)  # noqa: E731
    sol, k = voltage_driven(motor, e_of_t, 1.2, 650.0)
    t = np.linspace(0.0, 1.2, 20001)
    w = sol.sol(t)[0]
    e = np.array([e_of_t(x) for x in t])
    i_ode = (e - k * w) / motor.resistance
    wdot = (k * i_ode - motor.friction_torque - motor.viscous_damping * w - motor.drag_coefficient * w ** 2) \
        / motor.inertia                                   # the ODE's own acceleration
    assert np.allclose(motor.current(w, wdot), i_ode, rtol=1e-9, atol=1e-9)
    assert np.allclose(motor.voltage(w, i_ode), e, rtol=1e-12)
    # the energy: the ODE's own e i against the model's power along the ODE's speeds, both integrated exactly
    def wdot_of(x):
        y = sol.sol(x)[0]
        i = (e_of_t(x) - k * y) / motor.resistance
        return (k * i - motor.friction_torque - motor.viscous_damping * y - motor.drag_coefficient * y * y) \
            / motor.inertia
    e_ode = quad(lambda x: e_of_t(x) * (e_of_t(x) - k * sol.sol(x)[0]) / motor.resistance, 0.0, 1.2,
                 points=[0.6], limit=400, epsrel=1e-12)[0]
    e_model = quad(lambda x: float(motor.power(sol.sol(x)[0], wdot_of(x))), 0.0, 1.2, points=[0.6], limit=400,
                   epsrel=1e-12)[0]
    assert e_model == pytest.approx(e_ode, rel=1e-9)
    p = motor.power(w, wdot)
    # eq. (16)'s polynomial is the same power, term by term
    b = motor.b()
    poly = (b[0] + b[1] * w + b[2] * w ** 2 + b[3] * w ** 3 + b[4] * w ** 4 + b[5] * wdot + b[6] * wdot ** 2
            + b[7] * w * wdot + b[8] * w ** 2 * wdot)
    assert np.allclose(poly, p, rtol=1e-12)


def test_the_speed_a_voltage_holds_is_where_the_ode_settles(omav):
    motor = omav.motor
    for e in (3.0, 8.0, 15.0):
        sol, _ = voltage_driven(motor, lambda t: e, 3.0, 0.0)   # noqa: B023
        assert motor.max_speed(e) == pytest.approx(sol.y[0, -1], rel=1e-7)
    assert motor.max_speed(motor.resistance * motor.friction_torque / motor.K_T * 0.99) == 0.0
    assert motor.power(0.0, 0.0) == 0.0                         # a stopped motor draws nothing


def test_the_plant_meters_a_speed_step_like_the_exact_integral(params):
    plant = Plant.from_params(params.with_overrides({"sim.command_timeout": 10.0}))
    motor, tau = plant.motor, params["vehicle.rotor_time_constant"]
    w0 = plant.rotor_speed.copy()
    cmd = w0 * 1.15
    e0 = plant.rotor_energy.copy()
    for _ in range(10):                                  # 0.1 s: five time constants
        plant.set_command(cmd, plant.cmd_tilt)
        o = plant.advance()
    j = 0
    w = lambda t: cmd[j] + (w0[j] - cmd[j]) * math.exp(-t / tau)  # noqa: E731
    wd = lambda t: -(w0[j] - cmd[j]) / tau * math.exp(-t / tau)   # noqa: E731
    exact = quad(lambda t: float(motor.power(w(t), wd(t))), 0.0, o.t)[0]
    # the midpoint rule on 1 ms steps of a 20 ms lag: second order, (dt / tau)^2 / 24 = 1e-4 of the transient's share
    assert o.power.rotor_energy[j] - e0[j] == pytest.approx(exact, rel=1e-4)
    assert o.power.rotor_energy[j] - e0[j] != pytest.approx(float(motor.power(cmd[j], 0.0)) * o.t, rel=1e-3)


def flat(**kw):
    base = dict(cells=4, packs=1, capacity=2.2, resistance=0.05, ocv_soc=(0.0, 1.0), ocv_cell=(3.7, 3.7),
                cutoff_cell=3.0)
    return Battery(**{**base, **kw})


def test_a_constant_power_discharge_matches_the_closed_form():
    b = flat()
    E, Rb, P_ = 14.8, 0.05, 300.0
    v, i = b.terminal(0.5, P_)
    assert v * i == pytest.approx(P_, rel=1e-12) and v == pytest.approx(E - Rb * i, rel=1e-12)
    i_exact = (E - math.sqrt(E * E - 4 * Rb * P_)) / (2 * Rb)
    assert i == pytest.approx(i_exact, rel=1e-12)
    # constant E and P: constant current, empty after C / i; the energy is P times that
    assert b.energy_available(1.0, P_) == pytest.approx(P_ * 2.2 * 3600 / i_exact, rel=1e-9)
    assert b.terminal(0.5, E * E / (4 * Rb) * 1.001) is None
    assert b.max_power(0.5) == pytest.approx(E * E / (4 * Rb), rel=1e-12)
    # two packs in parallel: half the resistance, twice the charge
    assert flat(packs=2).internal_resistance == pytest.approx(0.025)
    assert flat(packs=2).capacity_coulomb == pytest.approx(2 * 2.2 * 3600)
    # the cut-off ends the discharge early: a linear curve from 3.0 to 4.0 V per cell, with hardly any resistance,
    # reaches 3.2 V at 20 % charge; the energy is C times the integral of the pack's voltage over the charge
    sloped = flat(ocv_soc=(0.0, 1.0), ocv_cell=(3.0, 4.0), cutoff_cell=3.2, resistance=1e-6)
    exact = 2.2 * 3600 * 4 * (3.0 * 0.8 + (1.0 - 0.2 ** 2) / 2)
    assert sloped.energy_available(1.0, 10.0) == pytest.approx(exact, rel=1e-4)
    assert sloped.energy_available(0.2 - 1e-3, 10.0) == 0.0


@pytest.mark.parametrize("over, words", [
    ({"vehicle.battery.internal_resistance": 5.0}, "cannot lift the vehicle"),
    ({"sim.battery.initial_soc": 0.001}, "empty at the start"),
    ({"vehicle.battery.cells": 2}, "cannot hover on this battery"),
    ({"vehicle.battery.cell_voltage_curve": [3.3, 3.6, 3.5, 3.7, 3.8, 3.8, 3.9, 3.9, 4.0, 4.1, 4.2]},
     "must not fall"),
])
def test_a_battery_that_cannot_lift_the_vehicle_is_refused_naming_its_keys(tmp_path, over, words):
    with pytest.raises(ParameterError) as exc:
        load_with(tmp_path, over)
    assert words in str(exc.value)
    assert next(iter(over)) in str(exc.value)


def hover_file(tmp_path, seconds):
    import yaml

    f = tmp_path / f"hover{seconds:g}.yaml"
    f.write_text(yaml.safe_dump({"name": "hover", "description": "test: hover", "waypoints": [
        {"t": 0.0, "position": [0.0, 0.0, 1.0]}, {"t": float(seconds), "position": [0.0, 0.0, 1.0]}]}))
    return f


def test_a_trajectory_the_battery_cannot_finish_is_refused(tmp_path, omav):
    # the full battery holds about 18 min of hover: 20 min is refused, 1 min is not
    with pytest.raises(ParameterError, match="cannot finish this trajectory"):
        check_endurance(load_trajectory(hover_file(tmp_path, 1200)), omav, 1.0)
    assert check_endurance(load_trajectory(hover_file(tmp_path, 60)), omav, 1.0) > omav.hover_power() * 60.0


def test_a_sagging_battery_caps_the_speeds_and_ends_in_the_low_battery_failsafe(params):
    # a 3-cell pack at 60 %: 11.6 V open circuit, which holds about 1000 rad/s (w_max needs 15.4 V); 0.02 A h empties
    # within a second. The commands ramp up from the hover speeds by 10 rad/s a tick.
    low = {"vehicle.battery.cells": 3, "sim.battery.initial_soc": 0.6, "vehicle.battery.capacity": 0.02,
           "sim.command_timeout": 100.0}
    plant = Plant.from_params(params.with_overrides({**low, "sim.battery.limit_speed": True}))
    caps, cmd, capped, speed = [], plant.cmd_rotor.copy(), 0, plant.rotor_speed.copy()
    for _ in range(300):
        cmd = np.minimum(cmd + 10.0, plant.w_max)
        plant.set_command(cmd, plant.cmd_tilt)
        cap = plant.speed_cap
        o = plant.advance()
        if plant.failsafe_events:
            break
        caps.append(o.power.speed_cap)
        assert o.power.speed_cap == min(plant.w_max, plant.motor.max_speed(o.power.voltage))
        # a rotor rises no higher than what the last tick's voltage held (above it, it falls back with its lag)
        assert np.all(o.rotor_speed <= np.maximum(cap, speed) + 1e-9)
        capped += bool(np.any(cmd > cap))
        speed = o.rotor_speed
    assert caps[0] < 0.9 * plant.w_max and caps[-1] < caps[0]  # the sagging voltage holds less and less
    assert capped >= 3
    event = plant.failsafe_events[0]
    assert event.state == "descend" and "low battery" in event.cause and "cut-off 9.90 V" in event.cause
    assert o.power.voltage < plant.battery.cutoff_voltage
    # metered only (the default): the same commands fly, whatever the charge
    ideal = Plant.from_params(params.with_overrides(low))
    cmd = ideal.cmd_rotor.copy()
    for _ in range(len(caps) + 10):
        cmd = np.minimum(cmd + 10.0, ideal.w_max)
        ideal.set_command(cmd, ideal.cmd_tilt)
        o = ideal.advance()
    assert o.rotor_speed.max() > caps[-1] + 50.0 and not ideal.failsafe_events
    assert o.power.voltage < ideal.battery.cutoff_voltage


def test_the_mission_refuses_a_trajectory_the_battery_cannot_finish_before_anything_flies(tmp_path):
    import subprocess
    import sys

    import yaml

    f = tmp_path / "small.yaml"
    f.write_text(yaml.safe_dump({"/**": {"ros__parameters": {
        "vehicle": {"battery": {"capacity": 0.05}}, "sim": {"battery": {"limit_speed": True}}}}}))
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "tiltrotor_ros.tools.mission", "--trajectory", "a_figure_eight",
                        "--params-file", str(f), "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stdout[-2000:] + r.stderr[-2000:]
    assert "the battery cannot finish this trajectory" in r.stderr and "a_figure_eight" in r.stderr
    assert "Traceback" not in r.stderr and not out.exists()


def segment(tmp_path, p1=(0.9, 0.6, 1.45), rpy1=(20.0, 10.0, 10.0), T=2.45):
    import yaml

    f = tmp_path / "segment.yaml"
    f.write_text(yaml.safe_dump({"name": "seg", "waypoints": [
        {"t": 0.0, "position": [0.0, 0.0, 1.3], "rpy_deg": [0.0, 0.0, 0.0]},
        {"t": T, "position": list(p1), "rpy_deg": list(rpy1)}]}))
    return load_trajectory(f)


def test_the_path_energy_of_a_hover_is_the_hand_checked_hover_power(tmp_path, omav):
    from tiltrotor_ros.studies import min_energy as ME

    still = segment(tmp_path, p1=(0.0, 0.0, 1.3), rpy1=(0.0, 0.0, 0.0), T=3.0)
    t = np.linspace(0.0, 3.0, 301)
    p, v, a, j = ME.min_snap_path(still, t)
    e, power = ME.path_energy(omav, still, t, a, j)
    assert np.allclose(power, omav.hover_power(), rtol=1e-9) and e == pytest.approx(3.0 * omav.hover_power())


def test_the_minimum_energy_path_costs_less_than_minimum_snap_by_an_independent_evaluation(tmp_path, omav):
    from tiltrotor_ros.studies import min_energy as ME

    seg = segment(tmp_path)
    plan = ME.plan(omav, seg, n=16)
    assert plan.status == "optimal"
    t = np.linspace(0.0, seg.duration, 2001)
    p, v, a, j = plan.derivatives(t)
    # rest to rest between the two poses
    assert np.allclose(p[0], seg.sample(0.0).p, atol=1e-9) and np.allclose(p[-1], seg.sample(seg.duration).p,
                                                                            atol=1e-9)
    for x in (v, a, j):
        assert np.allclose(x[[0, -1]], 0.0, atol=1e-7)
    e_plan, _ = ME.path_energy(omav, seg, t, a, j)
    assert e_plan == pytest.approx(plan.cost_j, rel=1e-4)      # the NLP's quadrature against numpy's trapezoids
    e_snap, _ = ME.path_energy(omav, seg, t, *ME.min_snap_path(seg, t)[2:])
    assert e_plan < e_snap
    assert e_snap > 2.45 * omav.hover_power()                  # a move costs more than hovering in place


@pytest.mark.full
def test_the_energy_tool_flies_both_paths_and_reports_them(tmp_path):
    import json
    import subprocess
    import sys

    out = tmp_path / "omav"
    r = subprocess.run([sys.executable, "-m", "tiltrotor_ros.tools.energy_flights", "omav", "--nodes", "16",
                        "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    for name in ("min_energy", "min_snap"):
        f = s["flights"][name]
        assert f["verdict"] == "tracked" and f["flown_energy_j"] > 0
        run = json.loads((out / f["run"] / "summary.json").read_text())
        assert run["energy_j"] == f["flown_energy_j"] and (out / f"{name}.yaml").is_file()
    assert s["saving"]["planned"] > 0 and (out / "energy_flown.png").stat().st_size > 10_000
    assert "minimum energy against minimum snap" in (out / "report.md").read_text()
    r = subprocess.run([sys.executable, "-m", "tiltrotor_ros.tools.energy_flights", "omav", "--from", "99",
                        "--out", str(tmp_path / "bad")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "--from 99" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "bad").exists()


def test_the_fasthex_battery_holds_the_paper_hover_but_not_its_boundary_speed_per_rad_s(tmp_path):
    import yaml

    # section IV's 4S 2200 mAh pack: 16.8 V open circuit when full
    rev = FastHex(load_params(coefficient_speed_unit="rev/s"))
    b = rev.p.battery
    assert (b.cells, b.capacity) == (4, 2.2) and b.open_circuit(1.0) == pytest.approx(16.8)
    w = rev.hover_speed_level(0.0, 0.0)
    v, i = b.terminal(1.0, 6 * rev.motor_power(w, 0.0))
    assert v > float(rev.p.motor.voltage(w, rev.p.motor.current(w)))           # per (rev/s)^2: 6.05 V needed
    assert rev.p.motor.max_speed(14.8) > rev.p.speed_max                       # and w_max within the nominal 14.8 V
    # per (rad/s)^2 (the convention that reproduces the paper's energies) the boundary speed 356.047 rad/s needs
    # (0.04 + 1.896e-5 w^2 + 2e-4 w) / K_T = 200 A at 0.07 * 200 + K_E w = 18.5 V: more than the full pack gives
    rad = load_params()
    e = float(rad.motor.voltage(356.047, rad.motor.current(356.047)))
    assert e == pytest.approx(18.48, abs=0.01) and e > b.open_circuit(1.0)
    assert rad.motor.max_speed(b.open_circuit(1.0)) < rad.mission.boundary_rotor_speed
    # a battery section without its cells is refused, naming the key
    doc = yaml.safe_load(default_params_file().read_text())
    del doc["/**"]["ros__parameters"]["fasthex"]["battery"]["cells"]
    f = tmp_path / "fasthex.yaml"
    f.write_text(yaml.safe_dump(doc))
    with pytest.raises(ParameterError, match="fasthex.battery"):
        load_params(f)
