# Controller (LQRI | PID) and differential allocation, ROS 2 parameter file.
# Gains: OMAV paper Table 5 (experimental values), the same value on each axis where the table gives
# one number.
/**:
  ros__parameters:
    controller:
      type: lqri                       # lqri | pid.
      state_source: estimator          # estimator | ground_truth (evaluation and tests only).
      wait_for_reference: false        # true when a trajectory publisher runs (scripts/run.sh sets it).
      max_state_age: 0.05              # s: older state or reference is rejected (hold position).
      integrator_limit_position: 0.5   # m s, anti-windup bound per axis. ASSUMPTION (not in the paper).
      integrator_limit_attitude: 0.5   # rad s, anti-windup bound per axis. ASSUMPTION.
    regulator:                         # the FAST-Hex's regulator (core/regulator.py; --vehicle fasthex only).
      # Critically damped loops, the position loop (4 rad/s) five times slower than the attitude loop
      # (20 rad/s), which stays 2.5 times under the rotors' 1 / 0.02 s: the FAST-Hex paper's regulator ([13]
      # there, section IV-A) is PD with feed-forward, but its gains are not printed. Softer loops (2 and 10 rad/s)
      # track the conventional hexarotor's hop five times worse (docs/fasthex_flown.md).
      position_gain: [16.0, 16.0, 16.0]   # 1/s^2 = omega_n^2
      velocity_gain: [8.0, 8.0, 8.0]      # 1/s = 2 zeta omega_n
      attitude_gain: [400.0, 400.0, 400.0]
      rate_gain: [40.0, 40.0, 40.0]
    lqri:                              # Table 5, LQRI: Q = diag(...) per axis, R = diag(r_f, r_tau).
      k_p: [200.0, 200.0, 200.0]
      k_p_i: [50.0, 50.0, 50.0]
      k_v: [100.0, 100.0, 100.0]
      k_a: [0.0, 0.0, 0.0]
      k_R: [100.0, 100.0, 100.0]
      k_R_i: [100.0, 100.0, 100.0]
      k_omega: [200.0, 200.0, 200.0]
      k_psi: [0.0, 0.0, 0.0]
      r_f: [1.0, 1.0, 0.2]
      r_tau: [1.0, 1.0, 1.0]
    pid:                               # Table 5, PID (eq. 30).
      k_p: [5.0, 5.0, 5.0]
      k_p_i: [0.3, 0.3, 0.3]
      k_v: [1.0, 1.0, 1.0]
      k_R: [3.5, 3.5, 3.5]
      k_R_i: [0.3, 0.3, 0.3]
      k_omega: [0.8, 0.8, 0.8]
      k_track: 20.0                    # 1/s. Not in the paper (see core/control.py PID): 0 is eq. (31).
    allocation:                        # Table 5, allocation; eqs. 34-36.
      k_alpha: 1000.0
      v_alpha: 1.0                     # rad/s
      v_omega: 250.0                   # rad/s^2
      rotor_acceleration_max: 20000.0  # rad/s^2. ASSUMPTION: not in the paper (0 -> w_max in ~60 ms).
      k_wrench: 10.0                   # 1/s. Not in the paper (core/allocation.py): stops second-order
                                       # drift of the integrated commands; 0 = eq. (35) alone.
      efficient_configuration: true
      unwinding: true
      singularity_bias: true
      unwinding_max_force_rate: 10.0   # N/s. Not in the paper (core/allocation.py): unwind in quiet flight
                                       # only (hover ~1, figure-eight (a) 3-15, cartwheel ~20 mean, flips 40-200).
      unwinding_quiet_time: 1.0        # s, low-pass time constant of that force rate.
      null_space: project              # project | eq36 (eq. 36 as printed, for comparison; core/allocation.py).
      # Fault-tolerant allocation (not in the paper; core/allocation.py observe): each tick the measured
      # rotor speeds (ESC telemetry) and tilts (servo feedback) of /pixhawk/actuator_state are compared
      # with a model of the actuators driven by the commands sent; a rotor that stays 50 rad/s off it for
      # 30 ms is allocated as stopped, a servo 0.05 rad off as stuck (latched).
      fault_detection: true
      fault_rotor_speed_tolerance: 50.0  # rad/s (a rotor at hover, ~700 rad/s, that stops: ~270 rad/s off
                                       # after one 10 ms tick with the 20 ms lag).
      fault_tilt_tolerance: 0.05       # rad.
      fault_detection_time: 0.03       # s (three control ticks).
      target_feed_forward: true        # Not in the paper (core/allocation.py): u* also follows the motion
                                       # of the optimum (alpha*, w*) with the requested wrench rate.
      transit_angle: 1.0               # rad. Not in the paper (core/allocation.py): an arm whose efficient
                                       # tilt jumps by more (its thrust share passed zero) is unloaded and
      transit_rate: 5.0                # rad/s  turned there at this rate, then takes its load again.
      lag_compensation: true           # Not in the paper (core/allocation.py): lead the commands by the
                                       # rotor and servo lags of vehicle.yaml so the actuators reach them.
      singularity_bias_angle: 0.1      # rad. This project's alpha_bias (core/allocation.py); the paper
                                       # gives no value. Chosen from the kappa envelope: ln kappa at the
                                       # singular hover 38.1 -> 3.38 with b = 0.1 rad (docs/control.md).
