# Actuator command, NUC -> Pixhawk (/pixhawk/actuator_command).
# Rotor order: 1..6 are the upper rotors of arms 1..6, 7..12 the lower rotors of arms 1..6.
# Arm i lies at gamma_i = pi/6 * (2i - 1) about z_B (params/vehicle.yaml: vehicle.arm_angles_deg).
# The FAST-Hex (vehicle.type fasthex, sim/fasthex.py): rotor_speed 1..6 are its propellers 1..6, 7..12 must be 0;
# tilt_angle is not flown (its tilt is the flight's, vehicle.fasthex.*): the regulator puts alpha, beta in 1 and 2.

# stamp: sim time of the control tick this command is for; frame_id: body frame ("base_link", FLU).
std_msgs/Header header

# Commanded rotor speeds, rad/s, each within [vehicle.rotor_speed_min, vehicle.rotor_speed_max].
float64[12] rotor_speed

# Tilt angle references alpha_ref of arms 1..6 about their own arm axis, rad.
# Unwrapped: an arm may be wound past +-2 pi (continuous joint); 0 = rotors thrusting along +z_B.
float64[6] tilt_angle
