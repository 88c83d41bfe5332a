# Status of the simulated plant (/sim/plant_status), every 10 control ticks and at the end of a run.
# Fixed-size fields first, strings last (see ControllerStatus.msg: equal statuses, equal bytes).

uint8 MODE_LOCKSTEP = 0   # the plant advances a tick only after that tick's actuator command arrived
uint8 MODE_REALTIME = 1   # the plant paces to the wall clock and holds the last command when one is late

# stamp: sim time; frame_id: "world".
std_msgs/Header header

# Sim time over wall time since the first tick (a wall-clock figure: differs between runs).
float64 real_time_factor

# Real time: how late the ticks were published against their wall-clock schedule (s; median, 99th
# percentile and largest, over the whole run; 0 in lockstep). Wall-clock figures too.
float64 tick_lag_p50
float64 tick_lag_p99
float64 tick_lag_max

# Counters since start-up.
uint32 commands_accepted
uint32 commands_rejected        # NaN/Inf, out of range (logged at most once a second)
uint32 commands_overridden      # valid, but not flown: the failsafe had taken over
uint32 commands_late            # real-time: arrived for an earlier tick; lockstep: stale stamp
uint32 commands_missing         # real-time: no new command for a tick
uint32 ticks_resent             # lockstep without the start-up handshake: a tick published again (no answer)

uint8 mode

# Failsafe state: "off", "hold" (no new command this tick, the last one is held), "descend" (the
# controlled descent of sim/failsafe.py, latched: after sim.command_timeout without a valid command or
# outside the geofence) or "landed" (the descent touched the floor, rotors stopped). Each change is
# also published on /sim/failsafe (FailsafeEvent) with its cause.
string failsafe
string last_reject_reason
