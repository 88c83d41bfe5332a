"""The Pixhawk's failsafe: a controlled descent that never adds mechanical energy (pure numpy, no rclpy).

Entered when no valid actuator command came for longer than ``sim.command_timeout`` ("command timeout")
or when the vehicle leaves the geofence (``sim.geofence_min`` / ``sim.geofence_max``, by default the lab's
flight volume; "geofence"). It is latched for the rest of the run, as a flight controller latches a lost
offboard link: commands that come later are validated and counted but not flown.

The law uses the Pixhawk's own state (here the plant's true state: an ideal onboard estimator). With
m the mass, J the inertia, v the world velocity and omega the body rate, it asks for

    world force  F_xy = -m k_v v_xy
                 F_z  = 0                                          while climbing (v_z >= 0)
                 F_z  = clip(m g + m k_v (-v_d - v_z), 0, 2 m g)  while descending (v_z < 0)
    body torque  tau  = omega x J omega - k_w J omega             (so J d omega/dt = -k_w J omega)

so that F . v <= 0 and tau . omega = -k_w omega^T J omega <= 0: the wrench it asks for can only take
mechanical energy (1/2 m |v|^2 + m g z + 1/2 omega^T J omega) out. The vehicle is fully actuated, so the
force is produced at whatever attitude it has (no levelling). While it climbs it coasts (no upward
force): the climb ends at most v_z^2 / 2g above the point of entry. Then it descends at v_d
(``sim.failsafe_descent_speed``) and, once it touches the floor, the rotors stop ("landed").

The wrench is allocated by the pseudo-inverse (eq. 15). Each arm's tilt reference goes to its allocated
angle (the equivalent angle nearest the arm's present one, so a wound arm does not unwind), and its
rotors' thrust is the allocated arm force projected on the arm's *present* thrust direction (zero if it
points against it): while an arm is still turning, it never pushes in a direction that was not asked for.
Rotor speeds may go below the idle speed down to 0 (motors stopped).
"""

from __future__ import annotations

import numpy as np

#: failsafe states in the order a run can go through them ("off" and "hold" are the normal states)
STATES = ("off", "hold", "descend", "landed")


def descent_wrench(mass: float, inertia, gravity: float, R_WB, velocity, omega_B, descent_speed: float,
                   velocity_gain: float, rate_damping: float) -> np.ndarray:
    """The body wrench (force, torque; (6,)) the failsafe asks for (see the module docstring)."""
    v = np.asarray(velocity, dtype=float)
    w = np.asarray(omega_B, dtype=float)
    J = np.diag(np.asarray(inertia, dtype=float)) if np.ndim(inertia) == 1 else np.asarray(inertia, dtype=float)
    F = np.empty(3)
    F[:2] = -mass * velocity_gain * v[:2]
    if v[2] >= 0.0:
        F[2] = 0.0
    else:
        F[2] = np.clip(mass * gravity + mass * velocity_gain * (-descent_speed - v[2]), 0.0, 2.0 * mass * gravity)
    tau = np.cross(w, J @ w) - rate_damping * (J @ w)
    return np.concatenate([np.asarray(R_WB, dtype=float).T @ F, tau])


def actuator_targets(vehicle, wrench, tilt_now) -> tuple[np.ndarray, np.ndarray]:
    """(rotor speeds (kn,), tilt references (n,)) for ``wrench``: pseudo-inverse allocation, each arm's
    angle the equivalent nearest its present one (an arm asked for almost nothing keeps its angle), its
    thrust the allocated arm force projected on its present direction (never negative)."""
    tilt_now = np.asarray(tilt_now, dtype=float)
    omega, alpha = vehicle.allocate(wrench)
    arm = np.asarray(vehicle.arm_rotor)
    arm_sq = np.zeros(vehicle.n_arms)
    arm_sq[arm] = omega ** 2                                # each arm's rotors share its squared speed
    small = arm_sq < 1e-9 * max(1.0, float(arm_sq.max()))
    target = tilt_now + np.angle(np.exp(1j * (alpha - tilt_now)))
    target[small] = tilt_now[small]
    along = np.maximum(np.cos(alpha - tilt_now), 0.0)
    speed = np.sqrt(arm_sq * along)
    speed[small] = 0.0
    return speed[arm], target
