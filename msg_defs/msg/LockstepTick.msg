# The lockstep protocol (sim.lockstep, /sim/lockstep): what the plant published in one tick, so that a node
# waits for exactly that, whatever order the messages of different topics arrive in. Simulation
# infrastructure like /clock: no such topic exists on the vehicle, and nothing is published in real time.

# stamp: the tick's time; frame_id: "world".
std_msgs/Header header

# Measurement stamps of the /vicon/omav/pose messages published in this tick (none in a mocap dropout; a
# pose held back by a latency spike is listed in the tick it is published in).
builtin_interfaces/Time[] mocap_stamps
