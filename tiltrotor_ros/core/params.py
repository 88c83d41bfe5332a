"""Parameter schema, loading and validation (pure Python, no rclpy).

The parameter *values* live only in the YAML files under ``params/`` (ROS 2 parameter-file format,
loadable with ``--ros-args --params-file``). This module holds what a value may be: its type, size,
range, unit and description. :func:`load` reads one or more files (later files override earlier
ones), and refuses anything it cannot vouch for with a :class:`~tiltrotor_ros.runtime.errors.ParameterError`
naming the file, the key, the value and what is allowed:

- unknown keys (with a "did you mean" suggestion),
- wrong types (ROS 2 parameters are typed: ``4`` is an integer, a double needs ``4.0``),
- wrong array sizes, values out of range, choices not in the list,
- missing keys (after all files are merged),
- cross-field constraints (rate ratios, limits in order, total thrust above the weight, ...).

Keys are dotted (``vehicle.mass``); in YAML they are nested mappings under ``ros__parameters``, which
is how ROS 2 itself flattens parameter files.
"""

from __future__ import annotations

import difflib
import math
import os
from pathlib import Path
from typing import Any, Iterable, Mapping

import yaml

from tiltrotor_ros import controllers as _controllers
from tiltrotor_ros.core.spec import Spec
from tiltrotor_ros.core.spec import real as _f
from tiltrotor_ros.core.spec import reals as _fa
from tiltrotor_ros.runtime.errors import ParameterError

__all__ = ["Spec", "SCHEMA", "Params", "load", "default_files", "params_dir"]


_N_ARMS = 6
_N_ROTORS = 12

#: Every parameter tiltrotor_ros knows, by dotted key. Sections: vehicle, sim, estimator,
#: controller, lqri, pid, allocation. Values: params/*.yaml.
SCHEMA: dict[str, Spec] = {
    # --- vehicle (OMAV paper Table 4, section 2, 3.3, A.5) ---
    "vehicle.mass": _f("total mass m", "kg", lo=0.0, lo_open=True),
    "vehicle.inertia": _fa(3, "principal moments of inertia J = diag(Jxx, Jyy, Jzz) about the body axes",
                           "kg m^2", lo=0.0, lo_open=True),
    "vehicle.com_offset": _fa(3, "centre-of-mass offset r_com from the body origin, body frame", "m",
                              lo=-1.0, hi=1.0),
    "vehicle.gravity": _f("gravitational acceleration g (world -z)", "m/s^2", lo=0.0),
    "vehicle.arm_length": _f("distance l from the body origin to each rotor group", "m",
                             lo=0.0, lo_open=True, hi=10.0),
    "vehicle.arm_angles_deg": _fa(_N_ARMS, "arm spacing angles gamma_i about z_B", "deg",
                                  lo=-360.0, hi=360.0),
    "vehicle.arm_inclination_deg": _fa(_N_ARMS, "arm inclination beta_i out of the x_B-y_B plane (eq. 57)",
                                       "deg", lo=-90.0, hi=90.0, lo_open=True, hi_open=True),
    "vehicle.rotor_thrust_coefficient": _f("thrust coefficient c_f: f = c_f w^2", "N s^2/rad^2",
                                           lo=0.0, lo_open=True),
    "vehicle.rotor_drag_coefficient": _f("drag-torque coefficient c_d: drag torque = c_d f", "m", lo=0.0),
    "vehicle.rotor_spin": Spec(int, "spin sign s_i of rotors 1..12: +1 turns positively about its thrust "
                               "axis (drag torque on the body -c_d f n), -1 the opposite",
                               size=_N_ROTORS, choices=(-1, 1)),
    "vehicle.rotor_speed_min": _f("lowest rotor speed in flight", "rad/s", lo=0.0),
    "vehicle.rotor_speed_max": _f("highest rotor speed", "rad/s", lo=0.0, lo_open=True),
    "vehicle.rotor_time_constant": _f("first-order lag of rotor speed to its command (0 = ideal)", "s",
                                      lo=0.0, hi=1.0),
    "vehicle.rotor_axial_offset": _f("distance of the upper (+) and lower (-) rotor from the arm tip "
                                     "along the rotor axis", "m", lo=0.0, hi=0.5),
    "vehicle.tilt_group_mass": _f("mass of one tilting rotor group (part of vehicle.mass)", "kg", lo=0.0),
    "vehicle.tilt_group_inertia": _fa(3, "principal inertia of one tilting group about its centre, arm frame "
                                      "(x = tilt axis)", "kg m^2", lo=0.0, lo_open=True),
    "vehicle.tilt_time_constant": _f("first-order lag tau_alpha of the tilt servo (eq. 10)", "s",
                                     lo=0.0, lo_open=True, hi=5.0),
    "vehicle.tilt_rate_max": _f("tilt servo rate limit", "rad/s", lo=0.0, lo_open=True),
    # --- the rotors' motors and the battery (core/motor.py, core/battery.py) ---
    "vehicle.motor.velocity_constant": _f("motor velocity constant K_V (K_E = K_T = 60 / (2 pi K_V))", "rpm/V",
                                          lo=0.0, lo_open=True),
    "vehicle.motor.winding_resistance": _f("phase winding resistance R", "ohm", lo=0.0, lo_open=True),
    "vehicle.motor.friction_torque": _f("motor friction torque T_f", "N m", lo=0.0),
    "vehicle.motor.viscous_damping": _f("motor viscous damping D_f", "N m s/rad", lo=0.0),
    "vehicle.motor.rotating_inertia": _f("rotating inertia J_t of one motor's rotor and its propeller", "kg m^2",
                                         lo=0.0),
    "vehicle.battery.cells": Spec(int, "cells in series", lo=1, hi=64),
    "vehicle.battery.packs": Spec(int, "packs in parallel", lo=1, hi=64),
    "vehicle.battery.capacity": _f("capacity of one pack", "A h", lo=0.0, lo_open=True),
    "vehicle.battery.internal_resistance": _f("internal resistance of one pack", "ohm", lo=0.0, lo_open=True),
    "vehicle.battery.cell_voltage_curve": _fa(11, "a cell's open-circuit voltage at the states of charge 0, 10, "
                                                  "..., 100 %", "V", lo=0.0, lo_open=True, hi=10.0),
    "vehicle.battery.cutoff_cell_voltage": _f("loaded cell voltage at which the battery is empty", "V",
                                              lo=0.0, lo_open=True, hi=10.0),
    # --- which vehicle flies (the OMAV of the keys above, or the FAST-Hex: sim/fasthex.py, docs/fasthex_flown.md) ---
    "vehicle.type": Spec(str, "the vehicle the plant simulates: the OMAV (the vehicle.* keys) or the FAST-Hex of the "
                         "FAST-Hex paper (vehicle.fasthex.*; scripts/run.sh --vehicle fasthex)",
                         choices=("omav", "fasthex")),
    "vehicle.fasthex.file": Spec(str, "the FAST-Hex's model parameters (Table I; studies/fasthex/model.py): a file, "
                                 "empty for params/fasthex/fasthex.yaml"),
    "vehicle.fasthex.alpha_deg": _f("the propellers' tilt alpha (eq. 4b) of the whole flight, unless "
                                    "vehicle.fasthex.tilt_profile is given", "deg", lo=-90.0, hi=90.0),
    "vehicle.fasthex.beta_deg": _f("the propellers' tilt beta (eq. 4b) of the whole flight, unless "
                                   "vehicle.fasthex.tilt_profile is given", "deg", lo=-90.0, hi=90.0),
    "vehicle.fasthex.tilt_profile": Spec(str, "a file of alpha(t), beta(t) samples flown instead of the constant "
                                         "angles (sim/fasthex.py TiltProfile); empty: none"),
    "vehicle.fasthex.rotor_time_constant": _f("first-order lag of a FAST-Hex rotor's speed to its command", "s",
                                              lo=0.0, hi=1.0),
    "vehicle.fasthex.floor_height": _f("height of the FAST-Hex world's floor (the paper's flight starts at the "
                                       "origin)", "m", lo=-100.0, hi=100.0),
    # --- simulation: rates, sensors, initial state ---
    "sim.seed": Spec(int, "seed of the plant's random generator (sensor noise, biases)", lo=0, hi=2**32 - 1),
    "sim.lockstep": Spec(bool, "advance one control tick only after that tick's actuator command arrived"),
    "sim.physics_rate": _f("physics integration rate", "Hz", lo=1.0, hi=100000.0),
    "sim.control_rate": _f("control tick rate (actuator commands)", "Hz", lo=1.0, hi=10000.0),
    "sim.imu_rate": _f("IMU publication rate", "Hz", lo=1.0, hi=10000.0),
    "sim.mocap_rate": _f("motion-capture publication rate", "Hz", lo=1.0, hi=10000.0),
    "sim.reference_rate": _f("trajectory reference sampling rate", "Hz", lo=1.0, hi=10000.0),
    "sim.command_timeout": _f("sim time without a valid actuator command before the failsafe (a controlled "
                              "descent, sim/failsafe.py) takes over for the rest of the run", "s",
                              lo=0.0, lo_open=True),
    "sim.failsafe_descent_speed": _f("failsafe: descent speed once the vehicle descends", "m/s", lo=0.0,
                                     lo_open=True, hi=3.0),
    "sim.failsafe_velocity_gain": _f("failsafe: gain from velocity error to acceleration", "1/s", lo=0.0,
                                     lo_open=True, hi=50.0),
    "sim.failsafe_rate_damping": _f("failsafe: body rates decay at this rate (d omega/dt = -k omega)", "1/s",
                                    lo=0.0, lo_open=True, hi=100.0),
    "sim.geofence_min": _fa(3, "geofence, lower corner (world ENU): leaving the box starts the failsafe", "m"),
    "sim.geofence_max": _fa(3, "geofence, upper corner (world ENU)", "m"),
    "sim.tilt_command_limit": _f("commands with a tilt reference beyond +- this are rejected (cable wind-up)",
                                 "rad", lo=0.0, lo_open=True, hi=1000.0),
    "sim.duration": _f("sim time after which the plant ends the run (0: run until stopped)", "s", lo=0.0),
    "sim.lockstep_min_subscribers": Spec(int, "lockstep: start once /pixhawk/imu has this many subscribers "
                                         "(and the command topic a publisher)", lo=0, hi=100),
    "sim.lockstep_resend_after": _f("lockstep without the start-up handshake (graph.await_ready empty): wall time "
                                    "without an answer after which the tick's sensor messages are published "
                                    "again", "s", lo=0.0, lo_open=True),
    "sim.lockstep_deadline": _f("lockstep: wall time from a tick's publication to its command after which the tick "
                                "is past its deadline (0: none)", "s", lo=0.0),
    "sim.lockstep_deadline_ticks": Spec(int, "lockstep: this many ticks in a row past sim.lockstep_deadline end the "
                                        "run (plant exit 5)", lo=1, hi=1_000_000),
    "sim.lockstep_wall_timeout": _f("wall-clock time the plant waits for a command in lockstep before "
                                    "saying which topic it waits for", "s", lo=0.0, lo_open=True),
    "sim.imu.accel_noise_density": _f("accelerometer white noise density", "m/s^2/sqrt(Hz)", lo=0.0),
    "sim.imu.gyro_noise_density": _f("gyroscope white noise density", "rad/s/sqrt(Hz)", lo=0.0),
    "sim.imu.accel_bias_random_walk": _f("accelerometer bias random walk", "m/s^3/sqrt(Hz)", lo=0.0),
    "sim.imu.gyro_bias_random_walk": _f("gyroscope bias random walk", "rad/s^2/sqrt(Hz)", lo=0.0),
    "sim.imu.accel_bias_initial_std": _f("std of the initial accelerometer bias", "m/s^2", lo=0.0),
    "sim.imu.gyro_bias_initial_std": _f("std of the initial gyroscope bias", "rad/s", lo=0.0),
    "sim.mocap.position_std": _f("mocap position white noise std, each axis", "m", lo=0.0),
    "sim.mocap.attitude_std": _f("mocap attitude white noise std, each axis (rotation vector)", "rad",
                                 lo=0.0),
    "sim.mocap.latency": _f("mocap latency: a pose is published this long after it was measured", "s",
                            lo=0.0, hi=1.0),
    "sim.initial.position": _fa(3, "initial position, world ENU", "m"),
    "sim.initial.rpy_deg": _fa(3, "initial attitude as roll, pitch, yaw (extrinsic x-y-z)", "deg",
                               lo=-360.0, hi=360.0),
    "sim.initial.tilt_angle": _fa(_N_ARMS, "initial tilt angles, unwrapped (2 pi is a wound arm)", "rad",
                                  lo=-100.0, hi=100.0),
    "sim.initial.hover": Spec(bool, "start the rotors at the hover allocation of the initial attitude "
                              "(else at sim.initial.rotor_speed)"),
    "sim.initial.rotor_speed": _fa(_N_ROTORS, "initial rotor speeds when sim.initial.hover is false",
                                   "rad/s", lo=0.0),
    "sim.scenario": Spec(str, "off-nominal events for the run: a name of params/scenarios/ or a scenario file "
                         "(sim/scenario.py; empty: none)"),
    "sim.aero.enabled": Spec(bool, "rotor drag and body drag against the air (on by itself in a scenario with "
                             "wind or gusts)"),
    "sim.aero.rotor_drag_coefficient": _f("rotor drag: force = -c |w| v_perp, v_perp the rotor's air-relative "
                                          "velocity across its axis", "N/(m/s)/(rad/s)", lo=0.0, hi=1.0),
    "sim.aero.body_drag_area": _f("body drag: C_d A of the core and arms, force = -1/2 rho C_d A |v| v", "m^2",
                                  lo=0.0, hi=10.0),
    "sim.aero.air_density": _f("air density rho", "kg/m^3", lo=0.0, lo_open=True, hi=2.0),
    "sim.battery.initial_soc": _f("state of charge of the battery at the start", "", lo=0.0, lo_open=True, hi=1.0),
    "sim.battery.limit_speed": Spec(bool, "the battery's loaded voltage caps the rotor speeds and its cut-off "
                                    "starts the low-battery failsafe (false: metered only, an ideal supply)"),
    # --- estimator (the filter's own noise model; the plant's truth is under sim.*) ---
    "estimator.accel_noise_density": _f("assumed accelerometer noise density", "m/s^2/sqrt(Hz)",
                                        lo=0.0, lo_open=True),
    "estimator.gyro_noise_density": _f("assumed gyroscope noise density", "rad/s/sqrt(Hz)",
                                       lo=0.0, lo_open=True),
    "estimator.accel_bias_random_walk": _f("assumed accelerometer bias random walk", "m/s^3/sqrt(Hz)",
                                           lo=0.0, lo_open=True),
    "estimator.gyro_bias_random_walk": _f("assumed gyroscope bias random walk", "rad/s^2/sqrt(Hz)",
                                          lo=0.0, lo_open=True),
    "estimator.mocap_position_std": _f("assumed mocap position noise std", "m", lo=0.0, lo_open=True),
    "estimator.mocap_attitude_std": _f("assumed mocap attitude noise std", "rad", lo=0.0, lo_open=True),
    "estimator.mocap_latency": _f("largest mocap latency the filter expects: poses up to this old are applied "
                                  "at their measurement time and re-propagated (needs buffer_time above it)",
                                  "s", lo=0.0, hi=1.0),
    "estimator.outlier_chi2_threshold": _f("innovation gate on the normalised innovation squared "
                                           "(chi-square, 6 dof)", lo=0.0, lo_open=True),
    "estimator.outlier_reset_count": Spec(int, "consecutive rejected mocap poses that trigger a filter "
                                          "reset to mocap", lo=1, hi=10000),
    "estimator.coast_after": _f("time without mocap after which the status says COASTING", "s",
                                lo=0.0, lo_open=True),
    "estimator.invalid_after": _f("time without mocap after which the estimate is INVALID", "s",
                                  lo=0.0, lo_open=True),
    "estimator.align_at_rest": Spec(bool, "the vehicle is at rest when the filter starts: the first IMU sample "
                                    "gives the initial biases (b_a = f_m + R^T g_W, b_g = w_m) instead of zero"),
    "estimator.buffer_time": _f("IMU history kept for re-propagating delayed mocap poses", "s", lo=0.0, hi=10.0),
    "estimator.reentry_blend_time": _f("after a mocap dropout the published estimate blends into the "
                                       "corrected one with this time constant (0: jump)", "s", lo=0.0),
    "estimator.reentry_max_jump": _f("largest change of the published position per IMU sample while blending",
                                     "m", lo=0.0, lo_open=True),
    "estimator.max_future": _f("an IMU stamp this far past the previous one is dropped (until it persists)",
                               "s", lo=0.0, lo_open=True),
    "estimator.savgol_window": Spec(int, "Savitzky-Golay window length in IMU samples", lo=2, hi=1001),
    "estimator.savgol_order": Spec(int, "Savitzky-Golay polynomial order", lo=1, hi=10),
    # --- controller ---
    "controller.type": Spec(str, "which controller computes the jerk command (tiltrotor_ros/controllers/)",
                            choices=_controllers.names()),
    "controller.state_source": Spec(str, "where the controller takes the state from: the estimator "
                                    "(/nuc/odometry, /nuc/acceleration) or the plant's ground truth (tests)",
                                    choices=("estimator", "ground_truth")),
    "controller.wait_for_reference": Spec(bool, "lockstep: wait for the reference of every tick from the first "
                                          "one on (a trajectory publisher runs); else hold until references flow"),
    "controller.max_state_age": _f("a state or reference older than this is rejected (hold position)",
                                   "s", lo=0.0, lo_open=True),
    "controller.integrator_limit_position": _f("anti-windup bound of each position-error integral",
                                               "m s", lo=0.0),
    "controller.integrator_limit_attitude": _f("anti-windup bound of each attitude-error integral",
                                               "rad s", lo=0.0),
    # --- the FAST-Hex's regulator (core/regulator.py): PD with feed-forward at the wrench level ---
    "regulator.position_gain": _fa(3, "K_p: acceleration per position error, world axes", "1/s^2", lo=0.0),
    "regulator.velocity_gain": _fa(3, "K_v: acceleration per velocity error, world axes", "1/s", lo=0.0),
    "regulator.attitude_gain": _fa(3, "K_R: angular acceleration per attitude error, body axes", "1/s^2", lo=0.0),
    "regulator.rate_gain": _fa(3, "K_omega: angular acceleration per angular-velocity error, body axes", "1/s",
                               lo=0.0),
    # the sections of the controllers (lqri, pid, ...: tiltrotor_ros/controllers/)
    **_controllers.schema(),
    # --- differential allocation (Table 5, eqs. 34-36) ---
    "allocation.k_alpha": _f("weight of the tilt rates in W = blkdiag(I12, k_alpha I6)", lo=0.0, lo_open=True),
    "allocation.v_alpha": _f("tilt velocity of the null-space tasks", "rad/s", lo=0.0),
    "allocation.v_omega": _f("rotor acceleration of the null-space tasks", "rad/s^2", lo=0.0),
    "allocation.rotor_acceleration_max": _f("saturation of the commanded rotor accelerations",
                                            "rad/s^2", lo=0.0, lo_open=True),
    "allocation.efficient_configuration": Spec(bool, "null-space task: move toward the pseudo-inverse "
                                               "optimum of the current wrench (eq. 36)"),
    "allocation.unwinding": Spec(bool, "null-space task: turn arms wound beyond +-pi back into (-pi, pi]"),
    "allocation.singularity_bias": Spec(bool, "rank-reduction singularity handling with alpha_bias"),
    "allocation.unwinding_max_force_rate": _f("unwinding starts a pair only while the filtered requested force "
                                              "rate is below this (quiet flight), and gives up above twice it",
                                              "N/s", lo=0.0, lo_open=True),
    "allocation.unwinding_quiet_time": _f("time constant of the low-pass filter of the requested force rate", "s",
                                          lo=0.0),
    "allocation.target_feed_forward": Spec(bool, "null-space tasks also follow the rate at which their optimum moves "
                                           "with the requested wrench rate (not in eq. 36)"),
    "allocation.transit_angle": _f("an arm whose efficient tilt jumps this far from its own is unloaded and turned "
                                   "there at transit_rate (0: never)", "rad", lo=0.0),
    "allocation.transit_rate": _f("tilt rate of an unloaded arm in transit", "rad/s", lo=0.0, lo_open=True),
    "allocation.fault_detection": Spec(bool, "learn actuator health from /pixhawk/actuator_state (measured rotor "
                                      "speeds and tilts against a model driven by the commands) and allocate "
                                      "without a rotor that stopped or a servo that stuck"),
    "allocation.fault_rotor_speed_tolerance": _f("a rotor whose measured speed stays this far from its model is "
                                                 "excluded (as stopped)", "rad/s", lo=0.0, lo_open=True),
    "allocation.fault_tilt_tolerance": _f("a servo whose measured tilt stays this far from its model is excluded "
                                          "(as stuck)", "rad", lo=0.0, lo_open=True),
    "allocation.fault_detection_time": _f("how long a residual must stay beyond its tolerance", "s", lo=0.0,
                                          lo_open=True, hi=10.0),
    "allocation.null_space": Spec(str, "null-space tasks: project (efficient configuration with feed-forward, transit, "
                                  "sequential quiet unwinding) or eq36 (eq. 36 as printed: one task, targets in "
                                  "(-pi, pi], sign per entry; for comparison)", choices=("project", "eq36")),
    "allocation.lag_compensation": Spec(bool, "lead the commands by the first-order lags of the rotors and tilt "
                                        "servos (vehicle.rotor_time_constant, vehicle.tilt_time_constant), so that "
                                        "the actuators reach the integrated commands"),
    "allocation.k_wrench": _f("rate at which the commanded wrench is pulled back onto the integral of the "
                              "requested wrench rates (second-order drift of finite steps)", "1/s", lo=0.0),
    "allocation.singularity_bias_angle": _f("largest alternating tilt bias b of the singularity handling", "rad",
                                            lo=0.0, hi=1.5),
    # --- verdict of a run (graph/mission.py) ---
    "verdict.lost_position_error": _f("a run whose largest position error exceeds this is lost", "m", lo=0.0,
                                      lo_open=True),
    "verdict.lost_outside_flight_volume": Spec(bool, "a run whose vehicle leaves the flight volume is lost"),
    "verdict.lost_on_failsafe": Spec(bool, "a run with a failsafe episode (the controlled descent of "
                                           "sim/failsafe.py) is lost"),
    "verdict.degraded_position_rmse": _f("position RMSE on any axis above this: degraded", "m", lo=0.0, lo_open=True),
    "verdict.degraded_position_max_error": _f("largest position error above this: degraded", "m", lo=0.0,
                                              lo_open=True),
    "verdict.degraded_attitude_rmse_deg": _f("attitude RMSE above this: degraded", "deg", lo=0.0, lo_open=True),
    "verdict.event_recovery_band": _f("a scenario event is degraded unless the position error comes back within "
                                      "this band", "m", lo=0.0, lo_open=True),
    "verdict.event_recovery_time": _f("... within this time after the event's onset", "s", lo=0.0, lo_open=True),
    # --- trajectory publisher ---
    "trajectory.file": Spec(str, "waypoint file: a name from params/trajectories/ (e.g. a_figure_eight) or a path"),
    "trajectory.max_rotor_speed_fraction": _f("a trajectory is refused before the flight if anywhere on it the "
                                              "rigid-body wrench, allocated by the pseudo-inverse, needs a rotor "
                                              "speed above this fraction of vehicle.rotor_speed_max", lo=0.1, hi=1.0),
    # --- recorder ---
    "recorder.output": Spec(str, "bag directory to write (created; an existing bag there is never overwritten)"),
    "recorder.wait_for": Spec(str, "comma-separated topics whose publishers the recorder must have matched (every "
                              "one the graph lists) before it announces itself ready on /graph/ready; a plant "
                              "that awaits the recorder starts only then (empty: ready at once)"),
    "recorder.discovery_period": _f("how often the recorder looks for new topics", "s", lo=0.01, hi=10.0),
    "recorder.flush_period": _f("how often (wall time) the recorder writes its chunk in progress to the file: "
                                "what a killed recorder can lose", "s", lo=0.05, hi=60.0),
    # --- visualisation (nodes/viz.py) ---
    "viz.rate": _f("how often (sim time) /tf and /viz/vehicle are published; must divide sim.control_rate into "
                   "a whole number of ticks", "Hz", lo=0.0, lo_open=True, hi=1000.0),
    "viz.path_rate": _f("how often /viz/path (reference and flown path) is published; must divide viz.rate",
                        "Hz", lo=0.0, lo_open=True, hi=1000.0),
    "viz.path_window": _f("the paths' trailing window", "s", lo=0.0, lo_open=True, hi=3600.0),
    "viz.thrust_scale": _f("length of a thrust arrow per newton of rotor thrust", "m/N", lo=0.0, hi=1.0),
    # --- start-up handshake (every node) ---
    "graph.await_readers": Spec(str, "comma-separated node names (e.g. recorder) that must be subscribed to every "
                                "graph topic this node publishes, with each known subscription matched by the "
                                "publisher, before the node announces itself ready on /graph/ready (empty: at once)"),
    "graph.peers": Spec(str, "comma-separated names of the graph's nodes: before a node announces itself ready, "
                        "those of them that consume a topic it publishes (nodes/topics.py CONSUMERS) must be "
                        "subscribed to it and matched (empty: do not wait for them)"),
    "graph.await_topic_readers": Spec(str, "comma-separated node@/topic entries (e.g. run_listener@/nuc/reference): "
                                      "where this node publishes that topic, that node must be subscribed to it "
                                      "and matched by the publisher before this node announces itself ready; set "
                                      "by the tool that starts the graph for its own listener (empty: none)"),
    "graph.recorder_feeds": Spec(str, "comma-separated names of nodes that run in the recorder's process and take "
                                 "their inputs from its subscriptions (nodes/recorder.py --viz: viz): their "
                                 "consumption is the recorder's, which graph.await_readers awaits (empty: none)"),
    "graph.recorder_mates": Spec(str, "comma-separated names of the nodes in the recorder's process (graph/compose.py "
                                 "with the recorder): it records what they take, so where graph.await_readers "
                                 "awaits the recorder on a topic, a subscription of one of them counts as its own "
                                 "(empty: the recorder has a process of its own)"),
    "graph.await_ready": Spec(str, "plant: comma-separated node names whose /graph/ready announcement it waits for "
                              "before its first tick, so that nothing they publish or record is lost to discovery "
                              "(empty: do not wait)"),
    "graph.outside_announce_timeout": _f("the supervisor: wall time from the start within which an outside node "
                                         "(scripts/run.sh --node) must announce itself, else the run stops "
                                         "(docs/contract.md)", "s", lo=0.0, lo_open=True),
}


def params_dir() -> Path:
    """The directory of the default parameter files.

    From a source checkout (editable install) this is ``<repo>/params``, so edits take effect without
    a re-install; from an installed package it is ``share/tiltrotor_ros/params`` of the ament prefix.
    """
    src = Path(__file__).resolve().parents[2] / "params"
    if (src / "vehicle.yaml").is_file():
        return src
    from ament_index_python.packages import get_package_share_directory  # only when installed

    return Path(get_package_share_directory("tiltrotor_ros")) / "params"


#: The default files, in load order; together they set every key of SCHEMA exactly once.
#: Parameters that existed and are gone: {key: why}, so that an old file gets a reason, not a guess.
REMOVED = {
    "sim.failsafe_ramp_time": "the failsafe is a controlled descent (sim/failsafe.py), not a ramp",
}

DEFAULT_FILES = ("vehicle.yaml", "sim.yaml", "estimator.yaml", "controller.yaml", "recorder.yaml", "trajectory.yaml",
                 "graph.yaml", "verdict.yaml", "viz.yaml")


def default_files() -> list[Path]:
    """The paths of the default parameter files (DEFAULT_FILES in params_dir()), in load order."""
    return [params_dir() / name for name in DEFAULT_FILES]


class Params(Mapping):
    """Validated parameters: a read-only mapping from dotted key to value, with the file each came from.

    Arrays are tuples. ``section("vehicle")`` gives the keys of one section with the prefix removed.
    """

    def __init__(self, values: dict[str, Any], sources: dict[str, str]):
        self._values = dict(values)
        self._sources = dict(sources)

    def __getitem__(self, key):
        try:
            return self._values[key]
        except KeyError:
            raise KeyError(f"unknown parameter '{key}'") from None

    def __iter__(self):
        return iter(self._values)

    def __len__(self):
        return len(self._values)

    def source(self, key: str) -> str:
        """The file that set ``key``."""
        return self._sources[key]

    def section(self, prefix: str) -> dict[str, Any]:
        """The keys of the section ``prefix`` (with or without its trailing dot) with the prefix removed, and their
        values."""
        p = prefix.rstrip(".") + "."
        return {k[len(p):]: v for k, v in self._values.items() if k.startswith(p)}

    def with_overrides(self, overrides: Mapping[str, Any], source: str = "<override>") -> "Params":
        """A new, re-validated Params with some values replaced (e.g. from a command line)."""
        values = dict(self._values)
        sources = dict(self._sources)
        for key, value in overrides.items():
            values[key] = _check_value(key, value, source)
            sources[key] = source
        _check_cross(values, sources)
        return Params(values, sources)


def _flatten(tree, prefix, out, file):
    for k, v in tree.items():
        if not isinstance(k, str):
            raise ParameterError(f"keys must be strings, found key {k!r} under '{prefix or 'ros__parameters'}'",
                                 file=file)
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            _flatten(v, key, out, file)
        else:
            out[key] = v


def read_yaml(path, what: str):
    """The YAML document of the file ``path``; a ParameterError naming the file when it is missing, not
    text, unreadable or not YAML, saying to give ``what`` instead (e.g. "a waypoint YAML file")."""
    path = Path(path)
    if not path.is_file():
        raise ParameterError(f"file not found; give {what}", file=path)
    try:
        return yaml.safe_load(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ParameterError(f"not a text file (byte {exc.start} is not UTF-8); give {what}", file=path) from None
    except OSError as exc:
        raise ParameterError(f"cannot be read ({exc.strerror}); check the path and its permissions",
                             file=path) from None
    except yaml.YAMLError as exc:
        raise ParameterError(f"not valid YAML: {exc}", file=path) from None


def _read_file(path: Path, node_name: str | None) -> dict[str, Any]:
    """Flattened parameters of one ROS 2 parameter file, for ``node_name`` (``None``: every block)."""
    tree = read_yaml(path, "an existing ROS 2 parameter YAML file")
    layout = ("expected the ROS 2 parameter-file layout '<node name or /**>: {ros__parameters: {...}}'")
    if not isinstance(tree, dict) or not tree:
        raise ParameterError(f"empty or not a mapping; {layout}", file=path)
    out: dict[str, Any] = {}
    for node, block in tree.items():
        if not isinstance(block, dict) or set(block) != {"ros__parameters"}:
            raise ParameterError(f"block '{node}' has no single 'ros__parameters' entry; {layout}", file=path)
        names = {"/**", "**"}
        if node_name is not None:
            bare = node_name.lstrip("/")
            names |= {bare, "/" + bare}
        if node_name is not None and str(node) not in names:
            continue
        params = block["ros__parameters"]
        if not isinstance(params, dict):
            raise ParameterError(f"'ros__parameters' of block '{node}' is not a mapping; {layout}", file=path)
        _flatten(params, "", out, path)
    return out


def _type_name(v):
    return {bool: "a boolean", int: "an integer", float: "a double", str: "a string"}.get(
        type(v), type(v).__name__)


def _scalar_ok(kind, v) -> bool:
    # ROS 2 parameters are strictly typed: bool is not int, int is not double.
    return type(v) is kind


def _check_value(key: str, value: Any, file) -> Any:
    """Validate one value against SCHEMA[key]; returns the normalised value (lists become tuples)."""
    spec = SCHEMA.get(key)
    if spec is None and key in REMOVED:
        raise ParameterError(f"this parameter was removed: {REMOVED[key]}; delete it from the file", file=file,
                             key=key, value=value)
    if spec is None:
        section = key.split(".")[0]
        near = difflib.get_close_matches(key, list(SCHEMA), n=1, cutoff=0.75)
        hint = f"did you mean '{near[0]}'?" if near else (
            "known keys of section '" + section + "': " + ", ".join(
                k for k in SCHEMA if k.startswith(section + ".")) if any(
                k.startswith(section + ".") for k in SCHEMA) else
            "known sections: " + ", ".join(sorted({k.split('.')[0] for k in SCHEMA})))
        raise ParameterError(f"unknown parameter; {hint}", file=file, key=key, value=value)

    def bad(msg):
        return ParameterError(msg, file=file, key=key, value=value, allowed=spec.allowed())

    if spec.size is None:
        if isinstance(value, (list, tuple)):
            raise bad("expected a single value, not a list")
        elems = [value]
    else:
        if not isinstance(value, (list, tuple)):
            raise bad(f"expected a list, got {_type_name(value)}")
        if len(value) != spec.size:
            raise bad(f"has {len(value)} entries, needs {spec.size}")
        elems = list(value)
    for e in elems:
        if not _scalar_ok(spec.kind, e):
            fix = ""
            if spec.kind is float and type(e) is int:
                fix = f": ROS 2 parameters are typed, write {e}.0"
            raise bad(f"{'an element is ' if spec.size else 'is '}{_type_name(e)}{fix}")
        if spec.kind is float and not math.isfinite(e):
            raise bad("must be finite")
        if spec.kind in (int, float):
            if spec.lo is not None and (e < spec.lo or (spec.lo_open and e == spec.lo)):
                raise bad("out of range")
            if spec.hi is not None and (e > spec.hi or (spec.hi_open and e == spec.hi)):
                raise bad("out of range")
        if spec.choices is not None and e not in spec.choices:
            raise bad("not an allowed value")
    return tuple(value) if spec.size is not None else value


def _check_cross(values: dict[str, Any], sources: dict[str, str]) -> None:
    """Constraints between keys. Only runs on a complete set."""

    def fail(msg, *keys):
        where = ", ".join(f"'{k}' = {values[k]!r} ({sources[k]})" for k in keys)
        raise ParameterError(f"{msg}: {where}")

    if values["vehicle.rotor_speed_min"] >= values["vehicle.rotor_speed_max"]:
        fail("rotor_speed_min must be below rotor_speed_max", "vehicle.rotor_speed_min",
             "vehicle.rotor_speed_max")
    jx, jy, jz = values["vehicle.inertia"]
    if jx + jy < jz or jy + jz < jx or jz + jx < jy:
        fail("principal moments of a rigid body must satisfy the triangle inequality "
             "(Jxx + Jyy >= Jzz and permutations)", "vehicle.inertia")
    f_max = 2 * len(values["vehicle.arm_angles_deg"]) * values["vehicle.rotor_thrust_coefficient"] * \
        values["vehicle.rotor_speed_max"] ** 2
    weight = values["vehicle.mass"] * values["vehicle.gravity"]
    if f_max <= weight:
        fail(f"the rotors cannot lift the vehicle: all rotors at w_max give {f_max:.1f} N <= m g = {weight:.1f} N",
             "vehicle.mass", "vehicle.rotor_thrust_coefficient", "vehicle.rotor_speed_max")
    physics = values["sim.physics_rate"]
    step_ns = 1e9 / physics
    if abs(step_ns - round(step_ns)) > 1e-6:
        fail(f"the physics step must be a whole number of nanoseconds (1e9 / rate = {step_ns:g})",
             "sim.physics_rate")
    for k in ("sim.control_rate", "sim.imu_rate", "sim.mocap_rate", "sim.reference_rate"):
        ratio = physics / values[k]
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            fail(f"must divide the physics rate into a whole number of steps (ratio {ratio:g}); "
                 f"choose a rate of {physics:g} / N Hz", k, "sim.physics_rate")
    ratio = values["sim.imu_rate"] / values["sim.control_rate"]
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        fail("the IMU rate must be a whole multiple of the control rate (the estimator answers each control "
             "tick on an IMU sample)", "sim.imu_rate", "sim.control_rate")
    ratio = values["sim.control_rate"] / values["viz.rate"]
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        fail(f"the visualisation rate must divide the control rate into a whole number of ticks (ratio {ratio:g})",
             "viz.rate", "sim.control_rate")
    ratio = values["viz.rate"] / values["viz.path_rate"]
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        fail(f"the path rate must divide the visualisation rate (ratio {ratio:g})", "viz.path_rate", "viz.rate")
    if values["verdict.degraded_position_max_error"] >= values["verdict.lost_position_error"]:
        fail("a degraded run's largest error must be below a lost run's", "verdict.degraded_position_max_error",
             "verdict.lost_position_error")
    if values["estimator.buffer_time"] <= values["estimator.mocap_latency"]:
        fail("the estimator's IMU history must cover the mocap latency", "estimator.buffer_time",
             "estimator.mocap_latency")
    tick = 1.0 / values["sim.control_rate"]
    lat_ticks = values["sim.mocap.latency"] / tick
    if abs(lat_ticks - round(lat_ticks)) > 1e-6:
        fail(f"the mocap latency must be a whole number of control ticks ({tick:g} s)", "sim.mocap.latency",
             "sim.control_rate")
    if 6 * values["vehicle.tilt_group_mass"] >= values["vehicle.mass"]:
        fail("six tilting groups cannot weigh as much as the whole vehicle", "vehicle.tilt_group_mass",
             "vehicle.mass")
    if values["estimator.coast_after"] >= values["estimator.invalid_after"]:
        fail("coast_after must be shorter than invalid_after", "estimator.coast_after",
             "estimator.invalid_after")
    if values["estimator.savgol_order"] >= values["estimator.savgol_window"]:
        fail("the Savitzky-Golay order must be below its window length", "estimator.savgol_order",
             "estimator.savgol_window")
    _check_battery(values, fail)
    if not values["sim.initial.hover"]:
        for w in values["sim.initial.rotor_speed"]:
            if w > values["vehicle.rotor_speed_max"]:
                fail("initial rotor speeds must not exceed rotor_speed_max", "sim.initial.rotor_speed",
                     "vehicle.rotor_speed_max")


def _check_battery(values: dict[str, Any], fail) -> None:
    """The battery lifts the vehicle: at sim.battery.initial_soc it delivers the hover power of the motors above its
    cut-off voltage, and that voltage drives the motors at the hover speed (core/battery.py, core/motor.py)."""
    from tiltrotor_ros.core.vehicle import Vehicle, battery_of

    v = {k[len("vehicle."):]: x for k, x in values.items() if k.startswith("vehicle.")}
    pack = ("vehicle.battery.cells", "vehicle.battery.packs", "vehicle.battery.internal_resistance",
            "vehicle.battery.cell_voltage_curve", "sim.battery.initial_soc")
    try:
        battery = battery_of(v)
    except ValueError as exc:
        fail(str(exc).replace("Battery.ocv_cell", "the cell voltage curve"), "vehicle.battery.cell_voltage_curve")
    vehicle = Vehicle.from_section(v)
    motor, w_h, p_h = vehicle.motor, vehicle.hover_speed(), vehicle.hover_power()
    soc = values["sim.battery.initial_soc"]
    at = battery.terminal(soc, p_h)
    if at is None:
        fail(f"the battery cannot lift the vehicle: hovering takes {p_h:.0f} W, the battery delivers at most "
             f"{battery.max_power(soc):.0f} W", *pack)
    if at[0] < battery.cutoff_voltage:
        fail(f"the battery is empty at the start: hovering ({p_h:.0f} W) pulls it down to {at[0]:.2f} V, below its "
             f"cut-off {battery.cutoff_voltage:.2f} V", *pack, "vehicle.battery.cutoff_cell_voltage")
    e_h = float(motor.voltage(w_h, motor.current(w_h)))
    if e_h > at[0]:
        fail(f"the motors cannot hover on this battery: at the hover speed {w_h:.0f} rad/s they need {e_h:.2f} V, "
             f"the battery gives {at[0]:.2f} V", "vehicle.motor.velocity_constant", *pack)


def files_from_argv(argv: Iterable[str]) -> list[str]:
    """The ``--params-file`` arguments inside ``--ros-args`` sections of a ROS node's command line ``argv``."""
    files, in_ros, it = [], False, iter(argv)
    for a in it:
        if a == "--ros-args":
            in_ros = True
        elif a == "--":
            in_ros = False
        elif in_ros and a == "--params-file":
            files.append(next(it, ""))
    return files


def load(files: Iterable[os.PathLike | str] | None = None, *, node_name: str | None = None,
         extra_files: Iterable[os.PathLike | str] = ()) -> Params:
    """Load, merge and validate parameter files.

    files: the base files, default :func:`default_files`. extra_files: loaded after them and
    overriding them (a user's partial file). node_name: use the ``/**`` blocks and the blocks of this
    node only (``None``: all blocks). Raises ParameterError on any problem.
    """
    paths = [Path(f) for f in (default_files() if files is None else files)] + [Path(f) for f in extra_files]
    values: dict[str, Any] = {}
    sources: dict[str, str] = {}
    for path in paths:
        for key, value in _read_file(path, node_name).items():
            values[key] = _check_value(key, value, path)
            sources[key] = str(path)
    missing = [k for k in SCHEMA if k not in values]
    if missing:
        raise ParameterError(
            "missing parameter(s) " + ", ".join(f"'{k}'" for k in missing)
            + "; every key must be set: start from the files in params/ ("
            + ", ".join(DEFAULT_FILES) + ")",
            file=", ".join(str(p) for p in paths))
    _check_cross(values, sources)
    return Params(values, sources)
