"""The control loop without ROS: plant core, optional estimator, controller and allocator, tick by
tick. Tests, tools and analyses use it to fly the same stack as the node graph, fast and in one process.
Its figures: sim/metrics.py.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from tiltrotor_ros.core import params as P
from tiltrotor_ros.core import so3
from tiltrotor_ros.core.allocation import DifferentialAllocator
from tiltrotor_ros.controllers import make_controller
from tiltrotor_ros.core.control import Reference, State
from tiltrotor_ros.core.estimator import Estimator, ImuMeasurement, PoseMeasurement
from tiltrotor_ros.sim.plant import Plant

__all__ = ["Tick", "simulate", "hold", "figure_eight", "step_times"]


def hold(p=(0.0, 0.0, 1.0)):
    """A reference function of time that holds position ``p`` (m, world) at level attitude."""
    ref = Reference.hold(np.asarray(p, float), np.eye(3))
    return lambda t: ref


def figure_eight(t, period=20.0, size=(1.0, 0.5), height=1.0):
    """A horizontal figure-eight at constant attitude, with analytic derivatives up to jerk."""
    w = 2 * np.pi / period
    ax, ay = size
    s, c = np.sin, np.cos
    z = np.zeros(3)
    return Reference(np.array([ax * s(w * t), ay * s(2 * w * t), height]),
                     np.array([ax * w * c(w * t), 2 * ay * w * c(2 * w * t), 0.0]),
                     np.array([-ax * w * w * s(w * t), -4 * ay * w * w * s(2 * w * t), 0.0]),
                     np.array([-ax * w ** 3 * c(w * t), -8 * ay * w ** 3 * c(2 * w * t), 0.0]), np.eye(3), z, z, z)


@dataclass(frozen=True)
class Tick:
    """One control tick of :func:`simulate`: the plant's observation, the estimate and the reference flown."""

    obs: object          # plant Observation at this tick (ground truth and sensors)
    estimate: object     # EstimatorOutput or None (no estimator, or not started yet)
    reference: Reference


def simulate(params, seconds: float, reference: Callable[[float], Reference] = hold(), *, estimator: bool = False,
        fly_on_estimate: bool = True, mocap_hook=None, imu_hook=None, failsafe_events: list | None = None):
    """Fly ``seconds`` of sim time; returns (ticks, estimator or None). ``failsafe_events``, a list,
    receives the plant's failsafe changes (sim/plant.py FailsafeEvent), also when the plant faults.

    With ``estimator`` the estimator runs on the plant's sensors (``mocap_hook(k, sample)`` may alter or
    drop (None) a pose, ``imu_hook(sample)`` returns the samples to feed instead of one); the controller
    flies on its estimate once it exists (``fly_on_estimate``), else on ground truth.
    """
    plant = Plant.from_params(params)
    v = plant.vehicle
    ctl, alloc = make_controller(v, params), DifferentialAllocator.from_params(v, params)
    est = Estimator(params) if estimator else None
    o = plant.observe()
    alloc.reset(o.rotor_speed, o.tilt_angle)
    dt = 1.0 / params["sim.control_rate"]
    ticks = []
    try:
        _loop(plant, o, ctl, alloc, est, reference, seconds, dt, ticks, fly_on_estimate, mocap_hook, imu_hook)
    finally:
        if failsafe_events is not None:
            failsafe_events.extend(plant.failsafe_events)
    return ticks, est


def _loop(plant, o, ctl, alloc, est, reference, seconds, dt, ticks, fly_on_estimate, mocap_hook, imu_hook):
    for k in range(int(round(seconds / dt))):
        e = None
        if est is not None:
            for s in o.mocap:
                s = mocap_hook(k, s) if mocap_hook else s
                if s is not None:
                    est.correct(PoseMeasurement(s.stamp_ns, s.position, so3.matrix_xyzw(s.quat_xyzw)))
            for s in o.imu:
                for m in (imu_hook(s) if imu_hook else [s]):
                    est.predict(ImuMeasurement(m.stamp_ns, m.accel, m.gyro))
            e = est.output()
        if e is not None and fly_on_estimate:
            state = State(e.p, e.v, e.accel_world, e.R, e.omega, e.psi)
        else:
            state = State(o.position, o.velocity, o.acceleration, so3.matrix_xyzw(o.quat_xyzw),
                          o.angular_velocity, o.angular_acceleration)
        ref = reference(o.t)
        alloc.observe(o.t, o.rotor_speed, o.tilt_angle)   # actuator health from the measured actuators
        cmd = ctl.update(o.t, state, ref)
        res = alloc.step(np.concatenate([cmd.force_rate, cmd.torque_rate]), dt)
        ticks.append(Tick(o, e, ref))
        plant.set_command(res.omega, res.alpha)
        o = plant.advance()


#: the control iteration of the paper's onboard computer (section 6.5), s
PAPER_ITERATION_S = 3e-3


def step_times(kind: str, seconds: float) -> dict:
    """Controller and allocator step times (perf_counter, s) over ``seconds`` of a 1 m step in closed loop with
    the plant core, controller ``kind``: medians, 99th percentiles and the ratio to the paper's 3 ms per
    iteration on the onboard NUC (section 6.5)."""
    params = P.load().with_overrides({"controller.type": kind})
    plant = Plant.from_params(params)
    ctl = make_controller(plant.vehicle, params)
    al = DifferentialAllocator.from_params(plant.vehicle, params)
    o = plant.observe()
    al.reset(o.rotor_speed, o.tilt_angle)
    ref = Reference.hold([1.0, 0.0, 1.0], np.eye(3))
    dt = 1.0 / params["sim.control_rate"]
    t_ctl, t_alloc = [], []
    for _ in range(int(seconds / dt)):
        s = State(o.position, o.velocity, o.acceleration, so3.matrix_xyzw(o.quat_xyzw),
                  o.angular_velocity, o.angular_acceleration)
        t0 = time.perf_counter_ns()
        cmd = ctl.update(o.t, s, ref)
        t1 = time.perf_counter_ns()
        res = al.step(np.concatenate([cmd.force_rate, cmd.torque_rate]), dt)
        t2 = time.perf_counter_ns()
        t_ctl.append(t1 - t0)
        t_alloc.append(t2 - t1)
        plant.set_command(res.omega, res.alpha)
        o = plant.advance()
    c, a = np.array(t_ctl) * 1e-9, np.array(t_alloc) * 1e-9
    it = c + a
    return {"controller": kind, "iterations": len(c),
            "controller_median_s": float(np.median(c)), "controller_p99_s": float(np.percentile(c, 99)),
            "allocator_median_s": float(np.median(a)), "allocator_p99_s": float(np.percentile(a, 99)),
            "iteration_median_s": float(np.median(it)), "iteration_p99_s": float(np.percentile(it, 99)),
            "paper_iteration_s": PAPER_ITERATION_S,
            "ratio_paper_over_median": PAPER_ITERATION_S / float(np.median(it))}
