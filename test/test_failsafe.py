"""The plant's failsafe (sim/failsafe.py): the wrench it asks for against its energy argument (world
force against velocity, Euler's equation for the rates), its allocation against the vehicle's forward
map, and flights of the MuJoCo plant into it from hover, a fast climb, a sideways throw, a spin and upside
down: the mechanical energy never rises by more than the rotors' own spin-down can give, a climb ends
where ballistics says, it lands and stops; the geofence starts it; it is latched."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tiltrotor_ros.core import params as P
from tiltrotor_ros.core.vehicle import Vehicle
from tiltrotor_ros.core.verdict import failsafe_episodes
from tiltrotor_ros.runtime.errors import ParameterError
from tiltrotor_ros.sim.failsafe import actuator_targets, descent_wrench
from tiltrotor_ros.sim.plant import Plant


@pytest.fixture(scope="module")
def base():
    return P.load()


def _gains(p):
    return p["sim.failsafe_descent_speed"], p["sim.failsafe_velocity_gain"], p["sim.failsafe_rate_damping"]


def test_descent_wrench_takes_energy_out(base):
    """For random attitudes, velocities and rates: the world force never has a positive power (F . v <= 0),
    it is zero upward while climbing, the descent speed is held (F_z = m g at v_z = -v_d); the torque
    gives J dw/dt = tau - w x J w = -k J w (Euler), so its power is -k w^T J w <= 0."""
    v = Vehicle.from_params(base)
    J = np.diag(v.inertia)
    vd, kv, kw = _gains(base)
    rng = np.random.default_rng(0)
    for _ in range(300):
        R = Rotation.random(random_state=rng).as_matrix()
        vel, w = rng.normal(0, 2, 3), rng.normal(0, 3, 3)
        W = descent_wrench(v.mass, v.inertia, v.gravity, R, vel, w, vd, kv, kw)
        F = R @ W[:3]
        assert F @ vel <= 1e-12
        if vel[2] >= 0:
            assert F[2] == pytest.approx(0.0, abs=1e-12)
        wdot = np.linalg.solve(J, W[3:] - np.cross(w, J @ w))
        np.testing.assert_allclose(wdot, -kw * w, atol=1e-12)
        assert W[3:] @ w <= 1e-12
    hold = descent_wrench(v.mass, v.inertia, v.gravity, np.eye(3), [0, 0, -vd], np.zeros(3), vd, kv, kw)
    np.testing.assert_allclose(hold[:3], [0, 0, v.mass * v.gravity], atol=1e-9)


def test_actuator_targets_give_the_wrench_once_the_arms_are_there(base):
    """With every arm already at its target angle the rotor speeds produce the wrench exactly (forward
    map A(alpha) omega^2); a wound arm keeps its winding; an arm still turning pushes only along its
    present direction and never against it."""
    v = Vehicle.from_params(base)
    rng = np.random.default_rng(1)
    for _ in range(50):
        W = rng.normal(0, [10, 10, 40, 1, 1, 0.5])
        _, alpha = v.allocate(W)
        wound = alpha + 2 * np.pi * rng.integers(-2, 3, v.n_arms)
        speed, tilt = actuator_targets(v, W, wound)
        np.testing.assert_allclose(tilt, wound, atol=1e-12)
        np.testing.assert_allclose(v.wrench(speed, tilt), W, atol=1e-9 * (1 + np.abs(W).max()))
        off = alpha + rng.uniform(-np.pi, np.pi, v.n_arms)
        s2, t2 = actuator_targets(v, W, off)
        arm_sq_full = (v.allocate(W)[0] ** 2)
        cosd = np.cos(alpha - off)[v.arm_rotor]
        np.testing.assert_allclose(s2 ** 2, arm_sq_full * np.maximum(cosd, 0.0), rtol=1e-9, atol=1e-9)
        assert np.all(np.abs(t2 - off) <= np.pi + 1e-12)


def _fly_into_failsafe(p, setup=None, seconds=6.0):
    plant = Plant.from_params(p)
    if setup:
        setup(plant)
    assert plant.set_command(plant.cmd_rotor, plant.cmd_tilt)
    speed0 = plant.rotor_speed.copy()
    obs, energy = [], []
    for _ in range(int(seconds * 100)):
        obs.append(plant.advance())
        energy.append(plant.mechanical_energy())
    return plant, obs, np.array(energy), speed0


def _qvel(plant, lin=None, ang=None):
    if lin is not None:
        plant.data.qvel[plant._qvel0:plant._qvel0 + 3] = lin
    if ang is not None:
        plant.data.qvel[plant._qvel0 + 3:plant._qvel0 + 6] = ang


@pytest.mark.parametrize("case,setup,rpy", [
    ("hover", None, (0, 0, 0)),
    ("climbing at 2 m/s", lambda pl: _qvel(pl, lin=[0, 0, 2.0]), (0, 0, 0)),
    ("thrown sideways and up", lambda pl: _qvel(pl, lin=[1.5, -0.5, 1.0]), (0, 0, 0)),
    ("spinning", lambda pl: _qvel(pl, ang=[3.0, 2.0, 5.0]), (0, 0, 0)),
    ("upside down", None, (180, 0, 0)),
])
def test_the_failsafe_descends_lands_and_never_adds_energy(base, case, setup, rpy):
    """No command after the first: hold to sim.command_timeout, then the descent. From its start the
    mechanical energy never exceeds its value there by more than what the hovering thrust T0 can still
    do while the rotors spin down (first-order, tau_r: at most T0 |v0| tau_r / 2, +25 % and 0.1 J for the
    arms' own motion); a climb tops out within 5 cm of z0 + v_z0^2 / 2g; it touches the floor, the rotors
    stop, and it comes to rest."""
    p = base.with_overrides({"sim.initial.rpy_deg": [float(x) for x in rpy]})
    plant, obs, energy, speed0 = _fly_into_failsafe(p, setup)
    ev = plant.failsafe_events
    assert [e.state for e in ev] == ["descend", "landed"], [(e.t, e.state, e.cause) for e in ev]
    assert "command timeout" in ev[0].cause
    assert ev[0].t == pytest.approx(base["sim.command_timeout"] + 0.001, abs=0.0011)
    states = [o.failsafe for o in obs]
    t = np.array([o.t for o in obs])
    assert set(states[1:int(base["sim.command_timeout"] * 100) - 1]) == {"hold"}
    assert states[-1] == "landed"
    k0 = int(np.searchsorted(t, ev[0].t))
    T0 = base["vehicle.rotor_thrust_coefficient"] * float(speed0 @ speed0)
    bound = 1.25 * T0 * np.linalg.norm(ev[0].velocity) * base["vehicle.rotor_time_constant"] / 2 + 0.1
    rise = energy[k0:].max() - ev[0].mechanical_energy
    assert rise <= bound, (case, rise, bound)
    if ev[0].velocity[2] > 0:
        top = ev[0].position[2] + ev[0].velocity[2] ** 2 / (2 * base["vehicle.gravity"])
        assert max(o.position[2] for o in obs[k0:]) == pytest.approx(top, abs=0.05)
    last = obs[-1]
    assert np.allclose(last.rotor_speed, 0.0, atol=1e-3) and last.position[2] < 0.2
    assert np.linalg.norm(last.velocity) < 0.05
    assert energy[-1] < ev[0].mechanical_energy - 0.5 * base["vehicle.mass"] * base["vehicle.gravity"]


def test_the_geofence_starts_the_failsafe_and_it_is_latched(base):
    """Thrown out of the geofence while commanded: the descent starts the tick it is outside, with the
    axis and the bound in its cause; commands after it are valid but overridden, not flown."""
    p = base.with_overrides({"sim.geofence_max": [0.3, 2.0, 3.0]})
    plant = Plant.from_params(p)
    _qvel(plant, lin=[1.0, 0, 0])
    for _ in range(60):
        assert plant.set_command(plant.cmd_rotor, plant.cmd_tilt)
        o = plant.advance()
    e = plant.failsafe_events[0]
    assert e.state == "descend" and e.cause.startswith("geofence: x = ") and "[-2, 0.3]" in e.cause
    assert 0.3 < e.position[0] < 0.32 and o.failsafe == "descend"
    assert plant.counters.commands_overridden > 0 and plant.counters.failsafe_activations == 1
    eps = failsafe_episodes(plant.failsafe_events)
    assert len(eps) == 1 and eps[0]["start_s"] == pytest.approx(e.t) and eps[0]["end_s"] is None
    assert eps[0]["cause"] == e.cause


@pytest.mark.parametrize("overrides, key", [
    ({"sim.geofence_min": [1.0, -2.0, 0.0], "sim.geofence_max": [1.0, 2.0, 3.0]}, "sim.geofence_min"),
    ({"sim.initial.position": [0.0, 2.5, 1.0]}, "sim.initial.position"),
])
def test_a_geofence_that_cannot_hold_the_start_is_refused(base, overrides, key):
    """An empty flight volume, or a start outside it, is a parameter error naming the key (the run would
    otherwise be in failsafe from its first tick)."""
    with pytest.raises(ParameterError) as err:
        Plant.from_params(base.with_overrides(overrides))
    assert err.value.key == key
