# A change of the plant's failsafe (/sim/failsafe), published when it happens (sim/failsafe.py).
# Fixed-size fields first, strings last (see ControllerStatus.msg: equal events, equal bytes).

# stamp: sim time of the change; frame_id: "world".
std_msgs/Header header

# The vehicle at the change (world): position, velocity, and its mechanical energy
# 1/2 m |v|^2 + m g z + 1/2 omega^T J omega [J].
geometry_msgs/Point position
geometry_msgs/Vector3 velocity
float64 mechanical_energy

# "descend": the controlled descent began (latched for the rest of the run);
# "landed": the vehicle touched the floor during the descent and the rotors stopped.
string state

# Why: "command timeout: ..." or "geofence: ..." (descend), "floor contact" (landed).
string cause
