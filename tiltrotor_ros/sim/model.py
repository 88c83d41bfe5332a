"""MuJoCo model (MJCF) of the OMAV, generated from the validated parameters (no rclpy).

Nothing here is typed in by hand beside params/: every length, mass, angle and coefficient comes from the
:class:`~tiltrotor_ros.core.vehicle.Vehicle` of the validated parameters (core/params.py), the physics rate from
them.

Bodies
------
``omav`` (free joint): the core. Its mass and inertia are what remains of the vehicle's total
(vehicle.mass, vehicle.inertia: the whole vehicle at alpha = 0) after the six tilting groups, so the
composite matches Table 4. ``arm_i`` (hinge ``tilt_i`` about the arm axis through O_B, unlimited, so
an arm can wind past 2 pi): the tilting rotor group, its centre on the tilt axis at distance l.
Each arm carries the sites ``rotor_i`` (upper, +rotor_axial_offset along the rotor axis) and
``rotor_{i+6}`` (lower), whose z axis is the thrust axis.

Actuators
---------
- ``rotor_j`` (j = 1..12): a motor on the rotor's site with gear (0, 0, 1, 0, 0, -s_j c_d): control =
  thrust f_j in N along the site's z axis plus the drag torque -s_j c_d f_j about it, applied where the
  rotor is. The plant turns rotor speeds into thrust, f = c_f w^2.
- ``tilt_i`` (i = 1..6): a velocity servo on the hinge. Its torque acts between core and arm, so the
  reaction on the body is physical. The plant sets its velocity target each physics step to realise the
  first-order lag of eq. (10) with the rate limit; the gain is stiff enough to reach the target in one
  step, and ``implicitfast`` integrates it stably.
- The sensors ``imu_accel`` / ``imu_gyro`` sit at O_B in the core (specific force and angular velocity,
  body frame).
"""

from __future__ import annotations

import numpy as np

from tiltrotor_ros.core.vehicle import Vehicle
from tiltrotor_ros.runtime.errors import ParameterError

__all__ = ["build_mjcf", "vehicle_mjcf", "actuators_and_imu", "core_mass_properties", "ROTOR_NAMES", "TILT_NAMES"]

ROTOR_NAMES = tuple(f"rotor_{j}" for j in range(1, 13))
TILT_NAMES = tuple(f"tilt_{i}" for i in range(1, 7))


def _fmt(v) -> str:
    return " ".join(f"{x:.17g}" for x in np.atleast_1d(v))


def core_mass_properties(vehicle: Vehicle):
    """(mass kg, COM (3,) m, inertia (3x3) kg m^2 about that COM) of the core body of ``vehicle``, body frame.

    Total mass m and the inertia J about O_B (the COM when com_offset is 0) minus the tilting groups at alpha = 0
    (parallel-axis theorem), each on its arm frame (Vehicle.arm_frames). Refuses a vehicle that leaves no physical
    core.
    """
    v = vehicle
    m, m_g = v.mass, v.tilt_group_mass
    r_com = v.com_offset
    J_total = np.diag(v.inertia)                 # about the vehicle COM
    I_g = np.diag(v.tilt_group_inertia)
    m_core = m - v.n_arms * m_g
    # inertia of everything about O_B
    J_origin = J_total + m * (r_com @ r_com * np.eye(3) - np.outer(r_com, r_com))
    J_core_origin = J_origin.copy()
    first_moment = m * r_com
    for R in v.arm_frames:
        p = v.arm_length * R[:, 0]
        J_core_origin -= R @ I_g @ R.T + m_g * (p @ p * np.eye(3) - np.outer(p, p))
        first_moment = first_moment - m_g * p
    c = first_moment / m_core
    J_core = J_core_origin - m_core * (c @ c * np.eye(3) - np.outer(c, c))
    ev = np.linalg.eigvalsh(J_core)
    s = np.sort(ev)
    if s[0] <= 0.0 or s[0] + s[1] < s[2] * (1 - 1e-12):
        raise ParameterError(
            "the tilting groups carry more inertia than the whole vehicle has: the core body left over would "
            f"have principal moments {np.round(s, 6).tolist()} kg m^2, which no rigid body has; lower "
            "vehicle.tilt_group_mass / vehicle.tilt_group_inertia or raise vehicle.inertia",
            key="vehicle.tilt_group_mass", value=m_g)
    return m_core, c, J_core


def actuators_and_imu(*actuators: str) -> str:
    """The end of a world's MJCF: the ``actuators`` (MJCF lines) and the IMU's accelerometer and gyro at the site
    ``imu`` (the plant reads them by these names)."""
    lines = "\n".join(actuators)
    return f"""  <actuator>
{lines}
  </actuator>
  <sensor>
    <accelerometer name="imu_accel" site="imu"/>
    <gyro name="imu_gyro" site="imu"/>
  </sensor>
</mujoco>
"""


def build_mjcf(params, vehicle: Vehicle | None = None) -> str:
    """The MJCF text of the OMAV world described by ``params``; ``vehicle`` is their
    :class:`~tiltrotor_ros.core.vehicle.Vehicle` (built from them if not given)."""
    return vehicle_mjcf(vehicle if vehicle is not None else Vehicle.from_params(params), params["sim.physics_rate"])


def vehicle_mjcf(veh: Vehicle, physics_rate: float) -> str:
    """The MJCF text of the OMAV world of the vehicle ``veh``, integrated at ``physics_rate`` Hz."""
    dt = 1.0 / physics_rate
    m_core, c_core, J_core = core_mass_properties(veh)
    l, h = veh.arm_length, veh.rotor_axial_offset
    m_g = veh.tilt_group_mass
    I_g = veh.tilt_group_inertia
    f_max = veh.c_f * veh.w_max ** 2
    # Velocity servo gain: reach the velocity target within a physics step. The hinge's effective
    # inertia is at most the group's axial inertia plus its share of the core's; 50x that over dt
    # makes the implicit velocity update settle to within ~2% of the target in one step.
    kv = 50.0 * (I_g[0] + max(J_core[0, 0], J_core[1, 1])) / dt
    rate = veh.tilt_rate_max
    arms = []
    for i in range(6):
        R = veh.arm_frames[i]         # arm frame R_BA = Rz(gamma) Ry(-beta), given to MuJoCo as its x and y axes
        xyaxes = _fmt(np.concatenate([R[:, 0], R[:, 1]]))
        up, low = i, i + 6
        arms.append(f"""
      <body name="arm_{i + 1}" pos="0 0 0" xyaxes="{xyaxes}">
        <joint name="tilt_{i + 1}" type="hinge" axis="1 0 0" limited="false" damping="0"/>
        <inertial pos="{_fmt([l, 0, 0])}" mass="{m_g:.17g}" diaginertia="{_fmt(I_g)}"/>
        <geom name="arm_{i + 1}_tube" type="capsule" fromto="0.08 0 0 {l - 0.02:.17g} 0 0" size="0.008"
              contype="0" conaffinity="0" mass="0" rgba="0.2 0.2 0.2 1"/>
        <site name="rotor_{up + 1}" pos="{_fmt([l, 0, h])}" size="0.005"/>
        <site name="rotor_{low + 1}" pos="{_fmt([l, 0, -h])}" size="0.005"/>
        <geom name="prop_{up + 1}" type="cylinder" pos="{_fmt([l, 0, h])}" size="0.114 0.002"
              contype="0" conaffinity="0" mass="0" rgba="0.8 0.3 0.1 0.4"/>
        <geom name="prop_{low + 1}" type="cylinder" pos="{_fmt([l, 0, -h])}" size="0.114 0.002"
              contype="0" conaffinity="0" mass="0" rgba="0.1 0.3 0.8 0.4"/>
      </body>""")
    rotors = "\n".join(
        f'    <motor name="rotor_{j + 1}" site="rotor_{j + 1}" gear="0 0 1 0 0 {-veh.spin[j] * veh.c_d:.17g}" '
        f'ctrllimited="true" ctrlrange="0 {f_max:.17g}"/>' for j in range(12))
    tilts = "\n".join(
        f'    <velocity name="tilt_{i + 1}" joint="tilt_{i + 1}" kv="{kv:.17g}" ctrllimited="true" '
        f'ctrlrange="{-rate:.17g} {rate:.17g}"/>' for i in range(6))
    full = _fmt([J_core[0, 0], J_core[1, 1], J_core[2, 2], J_core[0, 1], J_core[0, 2], J_core[1, 2]])
    return f"""<mujoco model="omav">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{dt:.17g}" gravity="0 0 {-veh.gravity:.17g}" integrator="implicitfast"/>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1" rgba="0.85 0.85 0.85 1"/>
    <body name="omav" pos="0 0 1">
      <freejoint name="omav"/>
      <inertial pos="{_fmt(c_core)}" mass="{m_core:.17g}" fullinertia="{full}"/>
      <geom name="core" type="cylinder" size="0.09 0.05" mass="0" rgba="0.3 0.3 0.35 1"/>
      <geom name="leg" type="box" pos="0 0 -0.12" size="0.12 0.12 0.005" mass="0" rgba="0.3 0.3 0.35 1"/>
      <site name="imu" pos="0 0 0"/>{''.join(arms)}
    </body>
  </worldbody>
{actuators_and_imu(rotors, tilts)}"""
