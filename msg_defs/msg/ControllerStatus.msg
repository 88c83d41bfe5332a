# Status of the jerk-level controller (/nuc/controller_status), one per control tick.
# Fixed-size fields first, strings last: the serialised layout of everything before the strings does not
# depend on their lengths, so no alignment padding can carry bytes of an earlier message (the serialiser
# leaves padding unwritten) and equal statuses serialise to equal bytes.

uint8 MODE_TRACKING = 0   # following /nuc/reference
uint8 MODE_HOLDING = 1    # no usable reference (none yet, stale or non-finite): holding the last valid pose

# stamp: sim time of the state the command was computed from; frame_id: "world".
std_msgs/Header header

# Tracking errors of this tick: |p - p_d| (m) and the attitude error angle (rad).
float64 position_error
float64 attitude_error

# Counters since start-up.
uint32 states_rejected          # non-finite, stale or out-of-order states
uint32 references_rejected      # non-finite or stale references
bool integrators_saturated      # an anti-windup bound is active

uint8 mode
string controller         # "lqri" or "pid"
string reason             # why it is holding ("" while tracking)
