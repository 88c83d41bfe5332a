# OMAV vehicle parameters (ROS 2 parameter file; every node reads it: --ros-args --params-file).
# Source of each value in its comment. "Table 4" etc. refer to the OMAV paper
# (Allenspach, Bodie, Brunner et al., IJRR 2020; README "Papers"). ASSUMPTION marks a value the paper does not
# give, with the reason for the number chosen. Doubles must be written with a decimal point:
# ROS 2 parameters are typed and 4 would be an integer.
/**:
  ros__parameters:
    vehicle:
      mass: 4.27                       # kg. Table 4, total system mass (also section 5.1).
      inertia: [0.086, 0.088, 0.16]    # kg m^2. Table 4 ("primary components, from CAD"); products of
                                       # inertia neglected (section 2.2).
      com_offset: [0.0, 0.0, 0.0]      # m. Section 2.2: tilt axes intersect the body origin, COM there.
      gravity: 9.81                    # m/s^2. Table 1, g = 9.81.
      arm_length: 0.3                  # m. Table 4, arm length l.
      arm_angles_deg: [30.0, 90.0, 150.0, 210.0, 270.0, 330.0]  # deg. Section 3.3 / Fig. 5:
                                       # gamma = pi/6 * [1, 3, 5, 7, 9, 11].
      arm_inclination_deg: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]     # deg. Section 5.1: arms equally spaced
                                       # in the x_B-y_B plane (beta = 0 in eq. 57, Table 2 cost 1).
      rotor_thrust_coefficient: 7.1e-6 # N s^2/rad^2. Table 4, c_f (c_f * 1250^2 = 11.1 N = f_ri,max).
      rotor_drag_coefficient: 0.016    # m (drag torque = c_d * thrust). ASSUMPTION: not in the paper;
                                       # 0.016 m is the moment constant RotorS uses for its multicopters,
                                       # typical of 8-10 in propellers.
      rotor_spin: [1, -1, 1, -1, 1, -1, -1, 1, -1, 1, -1, 1]  # s_i of rotors 1..12 (1..6 upper,
                                       # 7..12 lower). Section 3.3: upper and lower counter-rotate and
                                       # upper directions alternate between adjacent arms. ASSUMPTION:
                                       # which arm starts with +1 is not given.
      rotor_speed_min: 200.0           # rad/s. ASSUMPTION: not in the paper. ESCs keep the rotors at an
                                       # idle speed in flight; 200 rad/s (0.28 N, 16% of w_max) keeps the
                                       # differential allocation (which scales with w) well conditioned.
      rotor_speed_max: 1250.0          # rad/s. Table 4, w_max.
      rotor_time_constant: 0.02        # s. ASSUMPTION: the paper assumes negligible rotor transients
                                       # (section 2.2); 20 ms is typical of a 9 in propeller on a
                                       # 2315-size motor and lets the simulation show the lag.
      rotor_axial_offset: 0.035        # m. ASSUMPTION: upper/lower rotor spacing along the rotor axis is
                                       # not given; only the MuJoCo geometry uses it (thrust acts along the
                                       # axis, so the offset changes no moment).
      tilt_group_mass: 0.16            # kg. ASSUMPTION: not in the paper; two KDE 2315XF motors, two 9 in
                                       # propellers and their mount. Part of the total mass (the MuJoCo
                                       # model keeps total mass and inertia equal to the values above).
      tilt_group_inertia: [2.4e-4, 2.4e-4, 1.2e-4]  # kg m^2 about the group's centre, arm frame (x = tilt
                                       # axis, z = rotor axis). ASSUMPTION: two motors 0.035 m above/below
                                       # the arm axis plus the propeller disks.
      tilt_time_constant: 0.05         # s, tau_alpha of eq. (10). ASSUMPTION: not given in the paper;
                                       # 50 ms is a stiff position loop of a Dynamixel XL430 servo.
      tilt_rate_max: 5.9               # rad/s. ASSUMPTION: no-load speed of the Dynamixel XL430-W250
                                       # (57 rpm at 11.1 V, manufacturer's data), the tilt motor of Table 4.
      # The motors (core/motor.py: the electrical model of section III-A of the FAST-Hex paper, applied to
      # the OMAV's motors) and the battery (core/battery.py). Only the electrical power and the battery's
      # state use them; the rotors' speeds follow vehicle.rotor_time_constant as before.
      motor:
        velocity_constant: 885.0       # rpm/V. Table 4: KDE 2315XF-885 motors; the model number is the K_V.
        winding_resistance: 0.11       # ohm. ASSUMPTION: not in the paper; typical of 2315-size motors
                                       # near 900 K_V.
        friction_torque: 0.005         # N m. ASSUMPTION: a no-load current of about 0.5 A (T_f = K_T I_0).
        viscous_damping: 1.0e-6        # N m s/rad. ASSUMPTION: small against the propeller's drag
                                       # (0.7 mN m of 56 mN m at the hover speed).
        rotating_inertia: 4.0e-5       # kg m^2. ASSUMPTION: the FAST-Hex paper's formulas (section IV) for a
                                       # 9 in two-blade propeller (6 g blades, 5 mm hub offset: 3.6e-5) and
                                       # the motor's bell (30 g at 13.5 mm: 5.5e-6).
      battery:
        cells: 6                       # Table 4: 6S LiPo.
        packs: 2                       # Table 4: two batteries (in parallel: ASSUMPTION, section 5.1 does
                                       # not say how they are wired).
        capacity: 3.8                  # A h per pack. Table 4: 3800 mAh.
        internal_resistance: 0.018     # ohm per pack. ASSUMPTION: 3 mohm per cell, usual for a 3800 mAh
                                       # pack of 25-35 C.
        cell_voltage_curve: [3.27, 3.69, 3.73, 3.77, 3.80, 3.84, 3.87, 3.92, 3.97, 4.07, 4.20]
                                       # V at 0, 10, ..., 100 % charge. ASSUMPTION: the rested voltage of a
                                       # typical LiPo cell against its state of charge.
        cutoff_cell_voltage: 3.3       # V per cell under load. ASSUMPTION: the usual LiPo cut-off.
      # Which vehicle the plant simulates: "omav" (everything above) or "fasthex", the hexarotor with dual-tilting
      # propellers of the FAST-Hex paper (scripts/run.sh --vehicle fasthex loads params/fasthex/vehicle.yaml,
      # which sets the keys below; sim/fasthex.py).
      type: "omav"
      fasthex:
        file: ""                       # its Table I; empty: params/fasthex/fasthex.yaml.
        alpha_deg: 0.0                 # deg, tilt alpha of every propeller for the whole flight (eq. 4b).
        beta_deg: 0.0                  # deg, tilt beta.
        tilt_profile: ""               # a file of alpha(t), beta(t) samples instead (sim/fasthex.py); empty: none.
        rotor_time_constant: 0.02      # s. ASSUMPTION: the FAST-Hex paper drives the rotor accelerations
                                       # directly (eq. 18); 20 ms is the lag of a 6 in propeller on its ESC.
        floor_height: -1.0             # m: the paper's flight starts at the origin, so the floor is below it.
