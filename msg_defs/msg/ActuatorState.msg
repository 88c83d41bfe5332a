# Measured actuator state, Pixhawk -> NUC (/pixhawk/actuator_state).
# Rotor and arm order as in ActuatorCommand.msg. The FAST-Hex: rotor_speed 1..6 its propellers (7..12 are 0),
# tilt_angle and tilt_rate 1 and 2 its alpha, beta and their rates (the others 0).

# stamp: sim time of the measurement; frame_id: body frame ("base_link", FLU).
std_msgs/Header header

# Measured rotor speeds, rad/s (non-negative; the spin direction is fixed per rotor by vehicle.rotor_spin).
float64[12] rotor_speed

# Measured tilt angles alpha_i about the arm axes, rad, unwrapped (continuous joints).
float64[6] tilt_angle

# Measured tilt rates d(alpha_i)/dt, rad/s.
float64[6] tilt_rate

# The actuator command flown over the tick that ended at this measurement: its stamp (the header stamp of the
# ActuatorCommand; in real time the newest that had arrived, held while later ones are late or missing), and
# whether a command of the NUC was flown at all (false before the first one and while the plant's failsafe
# flies its own commands). The allocator judges the actuators' health against this command.
builtin_interfaces/Time command_stamp
bool command_flown
