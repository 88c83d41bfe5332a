"""Controller node: the jerk-level controller of parameter controller.type (LQRI, PID or another registered
one: tiltrotor_ros/controllers/) on the NUC.

    python -m tiltrotor_ros.nodes.controller [--ros-args --params-file F -p controller.type:=pid]

State: /nuc/odometry + /nuc/acceleration (controller.state_source: estimator) or /sim/ground_truth +
/sim/ground_truth_acceleration (ground_truth, for tests); a tick runs when both messages of one stamp
are in. Reference: /nuc/reference, the newest one stamped at or before the state; in lockstep, once
references flow, a tick on the reference schedule (sim.reference_rate) waits for the reference of
its own stamp (up to sim.lockstep_wall_timeout of wall time), so runs are deterministic. Publishes
/nuc/jerk_command (BodyJerk with the wrench rate for the allocator) and /nuc/controller_status, stamped
with the state's time.

While the estimator initialises (its status says INITIALIZING and no state comes) each tick is answered
with a zero wrench rate, so a lockstep graph keeps going.

Holding: without a usable reference (none yet, older than controller.max_state_age, or non-finite)
the controller holds the position and attitude of the last valid state and says why in its status. A
non-finite or out-of-order state is rejected and counted; the tick is answered with a zero wrench rate
(actuators keep their commands). A tick seen again (the plant re-sent it) gets the same answer again.
"""

from __future__ import annotations

import sys
import time
from collections import deque

import numpy as np

from tiltrotor_msgs.msg import BodyJerk, ControllerStatus, EstimatorStatus
from tiltrotor_ros.bagio import wire
from tiltrotor_ros.core import so3
from tiltrotor_ros import controllers
from tiltrotor_ros.controllers import make_controller
from tiltrotor_ros.core.control import Reference
from tiltrotor_ros.core.vehicle import Vehicle
from tiltrotor_ros.runtime.errors import TiltrotorError
from tiltrotor_ros.nodes.base import Answer, BusNode, FramePackers, declare_params, load_params, run_node
from tiltrotor_ros.nodes.handshake import ReadyGate
from tiltrotor_ros.nodes.topics import RELIABLE, TOPICS
from tiltrotor_ros.nodes.convert import reference_from, state_from

_ZERO3 = np.zeros(3)

NAME = "controller"


class ControllerNode(BusNode):
    """The NUC's controller (module docstring). A subclass flies another law with the same state, reference and
    lockstep handling (nodes/regulator.py): its NAME, the parameter SECTIONS it declares, and :meth:`_setup`,
    :meth:`_idle` and :meth:`_law`."""

    NAME = NAME
    SECTIONS = ("vehicle", "controller", *controllers.names(), "sim", "graph")

    def __init__(self, argv, bus=None):
        super().__init__(self.NAME, bus)
        params = declare_params(self, load_params(self.NAME, argv), self.SECTIONS)
        self.params = params
        self.pub_out = self._setup(params)
        self.max_age_ns = int(params["controller.max_state_age"] * 1e9)
        truth = params["controller.state_source"] == "ground_truth"
        odom_topic = TOPICS["ground_truth" if truth else "odometry"]
        acc_topic = TOPICS["ground_truth_accel" if truth else "acceleration"]
        self.pub_status = self.create_publisher(ControllerStatus, TOPICS["controller_status"], RELIABLE)
        self.ready_gate = ReadyGate(self, params["graph.await_readers"])   # start-up handshake
        self.take(odom_topic, lambda m: self._on_part(m, 0), RELIABLE)
        self.take(acc_topic, lambda m: self._on_part(m, 1), RELIABLE)
        self.take(TOPICS["reference"], self._on_reference, RELIABLE)
        if not truth:
            # while the estimator initialises it publishes a status but no state: answer those ticks
            self.take(TOPICS["estimator_status"], self._on_estimator_status, RELIABLE)
        self._status = wire.codec("tiltrotor_msgs/msg/ControllerStatus")
        self._header = wire.codec("std_msgs/msg/Header").view
        self.lockstep = params["sim.lockstep"]
        self.wait_first = params["controller.wait_for_reference"]
        self.ref_period_ns = int(round(1e9 / params["sim.reference_rate"]))
        self.wait_s = params["sim.lockstep_wall_timeout"]
        self._waiting = None
        self.create_timer(0.02, self._check_waiting)
        self._parts: dict[int, list] = {}
        self._refs: deque = deque(maxlen=200)
        self._last_stamp = -1                   # of the last state accepted
        self.answer = Answer(self.pub_out, self.pub_status)
        self._last_state = None
        self._hold: Reference | None = None
        self.states_rejected = self.refs_rejected = 0
        self.get_logger().info(f"controller {self.kind}, state from {odom_topic} + {acc_topic}")

    def _setup(self, params):
        """Build the law (``self.ctl``, its name ``self.kind``) and its output; the output's publisher."""
        self.ctl = make_controller(Vehicle.from_params(params), params)
        self.kind = params["controller.type"]
        # the outputs as CDR bytes (tiltrotor_ros/bagio/wire.py); the header's frame is the state's
        self._pack_jerk = FramePackers("tiltrotor_msgs/msg/BodyJerk", "header.stamp", "linear", "angular",
                                       "force_rate", "torque_rate")
        return self.create_publisher(BodyJerk, TOPICS["jerk_command"], RELIABLE)

    def _idle(self, stamp, frame) -> bytes:
        """The output of a tick without a state (the estimator initialises, or the state was rejected): a zero
        wrench rate, so the actuators keep their commands."""
        return self._pack_jerk[frame](stamp, _ZERO3, _ZERO3, _ZERO3, _ZERO3)

    def _law(self, stamp, frame, state, ref) -> tuple[bytes, float, float, bool]:
        """(output, position error m, attitude error rad, saturated) of the law for ``state`` tracking ``ref``."""
        cmd = self.ctl.update(stamp * 1e-9, state, ref)
        out = self._pack_jerk[frame](stamp, cmd.jerk_body, cmd.angular_jerk_body, cmd.force_rate, cmd.torque_rate)
        return out, float(np.linalg.norm(cmd.error[0:3])), so3.angle(ref.R.T @ state.R), self.ctl.saturated()

    def _on_reference(self, msg):
        try:
            ref = reference_from(msg)
            ref.check()
        except (ValueError, TiltrotorError) as exc:
            self.refs_rejected += 1
            self.get_logger().warn(f"reference rejected: {exc}", throttle_duration_sec=1.0)
            return
        stamp = msg.header.stamp
        self._refs.append((stamp, ref))
        if self._waiting is not None and stamp >= self._waiting[0]:
            self._run_waiting()

    def _on_part(self, msg, i):
        """Half of a state (wire views): the odometry (i = 0) or the acceleration (1) of one stamp."""
        stamp = msg.header.stamp
        slot = self._parts.setdefault(stamp, [None, None])
        slot[i] = msg
        if slot[0] is not None and slot[1] is not None:
            del self._parts[stamp]
            for old in [s for s in self._parts if s < stamp]:
                del self._parts[old]
            if self._reference_due(stamp):
                same = self._waiting is not None and self._waiting[0] == stamp
                since = self._waiting[3] if same else time.monotonic()
                self._waiting = (stamp, slot[0], slot[1], since)   # a re-sent tick keeps its first wait time
                return
            self._tick(stamp, slot[0], slot[1])

    def _reference_due(self, stamp) -> bool:
        """Lockstep, once references flow: the reference of this very tick is on its way (schedule
        sim.reference_rate) and not here yet; wait for it so the answer does not depend on arrival order."""
        if not self.lockstep or stamp % self.ref_period_ns != 0 or not (self._refs or self.wait_first):
            return False
        return not any(s == stamp for s, _ in reversed(self._refs))

    def _run_waiting(self):
        stamp, odom, accel, _ = self._waiting
        self._waiting = None
        self._tick(stamp, odom, accel)

    def _check_waiting(self):
        if self._waiting is not None and time.monotonic() - self._waiting[3] > self.wait_s:
            self.get_logger().warn("lockstep: the reference of this tick did not come; using the newest one",
                                   throttle_duration_sec=1.0)
            self._run_waiting()

    def _on_estimator_status(self, msg):
        if msg.state != EstimatorStatus.STATE_INITIALIZING:
            return
        stamp = msg.header.stamp
        if self.answer.repeat(stamp) or stamp < self._last_stamp:
            return                                  # the plant re-sent this tick (answered again), or older
        out = self._idle(stamp, msg.header.frame_id)
        status = self._status.make(header=msg.header, controller=self.kind, mode=ControllerStatus.MODE_HOLDING,
                                   reason="estimator initialising: no state yet")
        self._last_stamp = stamp
        self.answer.send(stamp, out, self._status.encode(status))

    def _reference_for(self, stamp):
        """(reference, reason): the newest valid reference at or before ``stamp``, else the hold pose."""
        best = None
        for s, ref in reversed(self._refs):
            if s <= stamp:
                best = (s, ref)
                break
        if best is None:
            return None, "no reference yet" if not self._refs else "only references for later times"
        if stamp - best[0] > self.max_age_ns:
            return None, f"reference is {(stamp - best[0]) * 1e-9:.3f} s old (controller.max_state_age)"
        return best[1], ""

    def _tick(self, stamp, odom, accel):
        if self.answer.repeat(stamp):
            return                                  # the plant re-sent this tick: the same answer again
        mode, reason, pos_err, att_err, saturated = ControllerStatus.MODE_HOLDING, "", 0.0, 0.0, False
        out = None
        frame = odom.header.frame_id
        try:
            if stamp < self._last_stamp:
                raise ValueError(f"state stamped {stamp * 1e-9:.3f} s is older than the last one")
            state = state_from(odom, accel)
            state.check()
        except (ValueError, TiltrotorError) as exc:
            self.states_rejected += 1
            self.get_logger().warn(f"state rejected: {exc}; the actuators keep their commands",
                                   throttle_duration_sec=1.0)
            reason = f"state rejected: {exc}"
        else:
            ref, reason = self._reference_for(stamp)
            if ref is None:
                if self._hold is None:
                    base = self._last_state or state
                    self._hold = Reference.hold(base.p, base.R)
                ref = self._hold
            else:
                self._hold = None
                mode = ControllerStatus.MODE_TRACKING
            out, pos_err, att_err, saturated = self._law(stamp, frame, state, ref)
            self._last_state = state
            self._last_stamp = stamp
        if out is None:
            out = self._idle(stamp, frame)
        status = self._status.view(self._header(stamp, frame), pos_err, att_err, self.states_rejected,
                                   self.refs_rejected, saturated, mode, self.kind, reason)
        self.answer.send(stamp, out, self._status.encode(status))


def main(argv=None) -> int:
    """Run the controller node as a process of its own; returns the exit code."""
    return run_node(NAME, ControllerNode, argv)


if __name__ == "__main__":
    sys.exit(main())
