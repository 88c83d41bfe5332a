# The run's scenario and its events as they happen in the plant (/sim/scenario; sim/scenario.py).
# Fixed-size fields first, strings last (see ControllerStatus.msg: equal events, equal bytes).

# stamp: sim time; frame_id: "world".
std_msgs/Header header

# The event's position in the scenario file (0-based); -1 for the scenario itself.
int32 index

# "loaded": the scenario (published once, at the first tick); "onset": an event begins;
# "end": an event with a duration is over.
string phase

# The event's kind (rotor_failure, servo_stuck, mocap_dropout, wind, ...; "scenario" for the scenario).
string kind

# JSON: the event as written in the file (rotors and arms numbered from 1), plus what the plant took
# (a stuck servo's angle, the turbulence's sigma and scale lengths); for the scenario its name,
# description, file and events.
string detail
