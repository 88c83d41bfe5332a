"""Aggressive flight (every trajectory the real OMAV flew): the allocator's additions checked
against independent formulations, then the fast figure-eight (c), the cartwheel (e), the roll flip (f) and
the pitch flip (g) flown with both controllers on the estimator, in the loop without ROS, against the
tracking bounds of params/verdict.yaml.

Before (commit 03c9c5a, same loop): (c) was lost by both controllers (2.2 m and 6.4 m off), the cartwheel
diverged with both, the roll flip was 164 mm (LQRI) and 95 mm (PID) off, the pitch flip 1.85 m (LQRI) and
0.26 m (PID); docs/fidelity.md."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tiltrotor_ros.core.allocation import DifferentialAllocator, differential_matrix
from tiltrotor_ros.sim.plant import Plant
from tiltrotor_ros.tools import fidelity


# ---------------------------------------------------------------- lag compensation
def test_lead_time_makes_a_first_order_actuator_land_on_the_ramp():
    """A held command c = x_(k+1) + L u over each tick drives dx/dt = (c - x) / tau (integrated by scipy, not by
    the formula) onto the ramp x = x0 + u t at every tick's end; without the lead it trails by ~tau u."""
    tau, dt, u = 0.05, 0.01, 3.0
    L = DifferentialAllocator.lead_time(tau, dt)
    for lead in (L, 0.0):
        x = 0.0
        for k in range(40):
            c = (k + 1) * dt * u + lead * u
            x = solve_ivp(lambda t, y, c=c: (c - y) / tau, (0.0, dt), [x], rtol=1e-11, atol=1e-13).y[0, -1]
        miss = 40 * dt * u - x
        if lead:
            assert abs(miss) < 1e-8
        else:
            assert miss > 0.8 * (tau - dt / 2) * u        # the lag the compensation removes
    assert DifferentialAllocator.lead_time(0.0, dt) == 0.0


def test_plant_tilts_follow_the_integrated_commands_with_lag_compensation(params):
    """The MuJoCo servos (velocity servo between core and arm, rate limit) driven by the led commands reach
    the allocator's integrated tilts: a 3 rad/s ramp on every arm is followed to 2 mrad (0.14 rad behind
    without the lead)."""
    for lead_on in (True, False):
        plant = Plant.from_params(params)
        o = plant.observe()
        a0 = o.tilt_angle.copy()
        lead = DifferentialAllocator.lead_time(params["vehicle.tilt_time_constant"], 0.01) if lead_on else 0.0
        rate = 3.0 * np.array([1, -1, 1, -1, 1, -1])
        worst = 0.0
        for k in range(60):
            target = a0 + rate * (k + 1) * 0.01
            plant.set_command(o.rotor_speed, target + lead * rate)
            o = plant.advance()
            if k >= 5:
                worst = max(worst, np.abs(o.tilt_angle - target).max())
        if lead_on:
            assert worst < 2e-3, worst
        else:
            assert worst > 0.1, worst


# ---------------------------------------------------------------- null-space feed-forward and transit
def test_target_feed_forward_moves_along_a_configuration_that_realises_the_wrench_rate(omav, params):
    """At the optimum of a wrench (arms all loaded), the feed-forward rates u_ff are the motion of the optimum:
    A_tilde(w*, alpha*) u_ff must reproduce the wrench rate (the optimum makes the wrench, so its rate makes
    the rate), checked here with the differential matrix, independently of how u_ff was computed."""
    al = DifferentialAllocator.from_params(omav, params)
    rng = np.random.default_rng(4)
    for _ in range(10):
        f = omav.weight * np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), 1.0])
        wrench = np.concatenate([f, rng.uniform(-0.3, 0.3, 3)])
        w, a = al.optimum(wrench)
        al.reset(w, a)
        rate = np.concatenate([rng.normal(0, 20.0, 3), rng.normal(0, 0.5, 3)])
        *_, ff = al.target(wrench, rate, 1e-4)
        assert np.all(al.share == 1.0)
        got = differential_matrix(omav, w, a) @ ff
        assert np.allclose(got, rate, rtol=1e-2, atol=0.02 * np.abs(rate).max()), (got, rate)


def rolling_force(al, omav, rate_rad_s, seconds, dt=0.01):
    """Turn the requested force (m g) about x_B at ``rate_rad_s``, a full roll flip's force; the realised
    wrench's worst deviation from the requested one, and the arms that were ever in transit."""
    w, a = omav.hover()
    al.reset(w, a)
    worst, transit = 0.0, np.zeros(omav.n_arms, bool)
    for k in range(int(round(seconds / dt))):
        th = rate_rad_s * (k + 1) * dt
        f_next = omav.weight * np.array([0.0, np.sin(th), np.cos(th)])
        f_now = omav.weight * np.array([0.0, np.sin(th - rate_rad_s * dt), np.cos(th - rate_rad_s * dt)])
        r = al.step(np.concatenate([(f_next - f_now) / dt, np.zeros(3)]), dt)
        transit |= al.transit
        worst = max(worst, float(np.abs(omav.wrench(al.omega, al.alpha)[:3] - f_next).max()))
    return worst, transit, r


def test_arms_whose_optimal_tilt_jumps_are_unloaded_and_turned_in_transit(omav, params):
    """Through a full turn of the force about x_B (2 rad/s, the roll flip's force), arms 2 and 5 (on the y_B
    axis: their thrust acts in x_B-z_B only) pass zero share, where their optimal tilt jumps by pi: they (and
    only they) go into transit, turn there at the transit rate with their rotors led toward w_min, rejoin,
    and the realised force stays within 2 N of the request throughout. (In the loop without ROS, the roll
    flip with the feed-forward but without transit diverges: test_aggressive_trajectories_are_tracked.)"""
    al = DifferentialAllocator.from_params(omav, params)
    seen = []
    orig = al.step

    def step(wd, dt):
        r = orig(wd, dt)
        seen.append((al.transit.copy(), r.rates[12:].copy(), al.omega.copy()))
        return r
    al.step = step
    worst, arms, _ = rolling_force(al, omav, 2.0, np.pi)
    assert arms.tolist() == [False, True, False, False, True, False]
    assert worst < 2.0, worst
    in_transit = [(rates, omega) for tr, rates, omega in seen if tr[1]]
    assert 10 <= len(in_transit) < 160          # a finite transit (measured 1.24 s: the goal moves on meanwhile)
    assert max(abs(rates[1]) for rates, _ in in_transit) > 0.8 * params["allocation.transit_rate"]
    assert min(omega[1] for _, omega in in_transit) < 0.5 * omav.hover()[0][1]   # unloaded meanwhile
    assert not seen[-1][0].any()                                  # and back in the load at the end


def test_unwinding_waits_for_quiet_flight(omav, params):
    """Wound arms are not unloaded while the requested force keeps turning (a wobble at up to 80 N/s): an
    unwinding that began before the wobble gives up once the filtered rate is above twice the threshold, and
    none starts; when the force holds still again the pair is unwound."""
    al = DifferentialAllocator.from_params(omav, params)
    al.transit_angle = 0.0
    w, a = omav.hover()
    al.reset(w, a + np.array([2 * np.pi, 0, 0, 2 * np.pi, 0, 0]))
    busy = []
    for k in range(400):                           # 4 s of wobble about x_B
        rate = 80.0 * np.array([0.0, np.cos(3.0 * k * 0.01), 0.0])
        busy.append(al.step(np.concatenate([rate, np.zeros(3)]), 0.01).unwinding_active)
    assert al.force_rate_filtered > 2.0 * params["allocation.unwinding_max_force_rate"]
    assert not any(busy[200:])
    quiet = [al.step(np.zeros(6), 0.01).unwinding_active for _ in range(1500)]
    assert any(quiet)
    assert np.all(np.abs(al.alpha) <= np.pi)                         # both unwound within 15 s


# ---------------------------------------------------------------- flights
@pytest.mark.parametrize("controller", ["lqri", "pid"])
@pytest.mark.parametrize("name", ["c_fast_figure_eight", "e_cartwheel", "f_roll_flip", "g_pitch_flip"])
def test_aggressive_trajectories_are_tracked(params, name, controller):
    row = fidelity.fly_one(params, name, controller)
    assert "diverged" not in row, row
    assert max(row["position_rmse_axis_m"]) < fidelity.BOUNDS["axis_rmse_m"], row
    assert row["position_max_m"] < fidelity.BOUNDS["max_m"], row
    assert row["attitude_rmse_deg"] < fidelity.BOUNDS["attitude_rmse_deg"], row
    assert row["within"] and row["estimator_resets"] == 0 and row["mocap_rejected"] == 0, row
