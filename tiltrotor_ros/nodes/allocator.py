"""Allocator node: differential actuator allocation on the NUC (paper section 4.4).

    python -m tiltrotor_ros.nodes.allocator [--ros-args --params-file F -p allocation.unwinding:=false]

Starts from the first /pixhawk/actuator_state (the measured rotor speeds and tilts); for each
/nuc/jerk_command it turns the wrench rate into actuator rates (null-space tasks, saturation),
integrates them over the tick and publishes /pixhawk/actuator_command and /nuc/allocation_status with
the command's stamp. A command seen again (same stamp) is answered with the same actuator command;
a non-finite wrench rate is rejected (zero rate, counted in the log). Every /pixhawk/actuator_state after
the first is checked against the command the plant says it flew over the tick (ActuatorState.command_stamp;
in real time an earlier one than the last sent when that was late; none while the failsafe flies, and then
nothing is judged) (allocation.fault_*): a rotor that stopped or a servo that stuck is taken out of the
allocation, said in the log and in the status (rotor_excluded, tilt_excluded).
In lockstep a tick's command waits for that tick's actuator state, so the health check always sees the
measurement before the step that follows it, whichever of the two messages comes first (the plant's and
the controller's are different writers; under load the controller's can arrive first).
"""

from __future__ import annotations

import sys

import numpy as np

from tiltrotor_msgs.msg import ActuatorCommand, AllocationStatus
from tiltrotor_ros.core.allocation import DifferentialAllocator
from tiltrotor_ros.core.vehicle import Vehicle
from tiltrotor_ros.nodes.base import Answer, BusNode, FramePackers, declare_params, load_params, run_node
from tiltrotor_ros.nodes.handshake import ReadyGate
from tiltrotor_ros.nodes.topics import RELIABLE, TOPICS

NAME = "allocator"


class AllocatorNode(BusNode):
    """The NUC's differential actuator allocator (module docstring). It starts from the first
    /pixhawk/actuator_state and answers each /nuc/jerk_command with a /pixhawk/actuator_command and a
    /nuc/allocation_status of the same stamp; it takes a rotor that stopped or a servo that stuck out of the
    allocation. In lockstep a command waits for its tick's actuator state. ``bus``: the LocalBus of a composed
    process (None: a process of its own)."""

    def __init__(self, argv, bus=None):
        super().__init__(NAME, bus)
        params = declare_params(self, load_params(NAME, argv), ("vehicle", "allocation", "sim", "graph"))
        self.alloc = DifferentialAllocator.from_params(Vehicle.from_params(params), params)
        self.dt_nominal = 1.0 / params["sim.control_rate"]
        self.pub_cmd = self.create_publisher(ActuatorCommand, TOPICS["actuator_command"], RELIABLE)
        self.pub_status = self.create_publisher(AllocationStatus, TOPICS["allocation_status"], RELIABLE)
        self.ready_gate = ReadyGate(self, params["graph.await_readers"])   # start-up handshake
        self.take(TOPICS["actuator_state"], self._on_state, RELIABLE)
        self.take(TOPICS["jerk_command"], self._on_jerk, RELIABLE)
        # the outputs as CDR bytes (tiltrotor_ros/bagio/wire.py), with the header of the jerk command they answer
        self._pack_cmd = FramePackers("tiltrotor_msgs/msg/ActuatorCommand", "header.stamp", "rotor_speed", "tilt_angle")
        self._pack_status = FramePackers(
            "tiltrotor_msgs/msg/AllocationStatus", "header.stamp", "condition_number", "force_efficiency",
            "rotor_speed_saturated", "rotor_acceleration_saturated", "tilt_rate_saturated",
            "efficient_configuration_active", "unwinding_active", "singularity_bias_active", "force_rate_error",
            "torque_rate_error", "rotor_excluded", "tilt_excluded", "rotor_excluded_since", "tilt_excluded_since")
        self._ready = False
        self.lockstep = params["sim.lockstep"]
        self._state_stamp = -1                   # the newest actuator state's stamp, ns
        self._pending: list = []                 # jerk commands waiting for their tick's actuator state
        self._last_stamp = None
        self._sent: dict[int, tuple] = {}        # the commands sent, by stamp (the plant says which it flew)
        self.answer = Answer(self.pub_cmd, self.pub_status)
        self.rejected = 0

    def _on_state(self, msg):
        """A tiltrotor_msgs/ActuatorState (wire view)."""
        w, a = np.array(msg.rotor_speed), np.array(msg.tilt_angle)
        self._state_stamp = max(self._state_stamp, msg.header.stamp)
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(a))):
            self._drain()                            # its tick's command goes on without it
            return
        t = msg.header.stamp * 1e-9
        if self._ready:
            # actuator health (allocation.fault_*), against the command the plant says it flew over the tick (in
            # real time an earlier one than the last sent when that was late); none known: nothing is judged
            flown = self._sent.get(msg.command_stamp) if msg.command_flown else None
            rotors, tilts = self.alloc.observe(t, w, a, applied=flown)
            for j in rotors:
                self.get_logger().error(f"rotor {j + 1} excluded at t = {t:.3f} s: measured {w[j]:.0f} rad/s is off "
                                        "its commanded response; allocating without it")
            for i in tilts:
                self.get_logger().error(f"tilt servo of arm {i + 1} excluded at t = {t:.3f} s: stuck at "
                                        f"{a[i]:.3f} rad; allocating with it fixed")
        else:
            self.alloc.reset(np.clip(w, self.alloc.v.w_min, self.alloc.v.w_max), a)
            self.alloc.observe(t, w, a)
            self._ready = True
            self.get_logger().info(f"allocator starts from the measured actuators at t = {t:.3f} s")
        self._drain()

    def _on_jerk(self, msg):
        """A tiltrotor_msgs/BodyJerk (wire view)."""
        stamp = msg.header.stamp
        if self.answer.repeat(stamp) or (self._last_stamp is not None and stamp < self._last_stamp):
            return                                  # a tick sent again (answered again), or an older one
        self._pending.append(msg)
        self._drain()

    def _drain(self):
        """Step on the waiting commands, in order, each once its tick's actuator state has been taken (lockstep;
        in real time as soon as the allocator has started)."""
        while self._ready and self._pending and (not self.lockstep or
                                                 self._pending[0].header.stamp <= self._state_stamp):
            self._step(self._pending.pop(0))

    def _step(self, msg):
        stamp = msg.header.stamp
        if self._last_stamp is not None and stamp <= self._last_stamp:
            return                                  # queued twice before its answer went out
        dt = self.dt_nominal if self._last_stamp is None else (stamp - self._last_stamp) * 1e-9
        rate = np.concatenate([msg.force_rate, msg.torque_rate])
        if not np.all(np.isfinite(rate)):
            self.rejected += 1
            self.get_logger().warn(f"wrench rate with NaN/Inf rejected ({self.rejected} so far); zero rate used",
                                   throttle_duration_sec=1.0)
            rate = np.zeros(6)
        res = self.alloc.step(rate, dt)
        frame = msg.header.frame_id
        cmd = self._pack_cmd[frame](stamp, res.omega, res.alpha)
        since = lambda x: np.where(np.isnan(x), -1.0, x)  # noqa: E731   (-1: not excluded)
        st = self._pack_status[frame](
            stamp, res.condition_number, res.force_efficiency, res.rotor_speed_saturated,
            res.rotor_acceleration_saturated, res.tilt_rate_saturated, res.efficient_active, res.unwinding_active,
            res.bias_active, res.force_rate_error, res.torque_rate_error, ~np.asarray(self.alloc.rotor_ok, bool),
            ~np.asarray(self.alloc.tilt_ok, bool), since(np.asarray(self.alloc.rotor_excluded_since, float)),
            since(np.asarray(self.alloc.tilt_excluded_since, float)))
        self._last_stamp = stamp
        self._sent[stamp] = (res.omega, res.alpha)
        if len(self._sent) > 200:                # a plant flies a command within a few ticks of its stamp
            del self._sent[min(self._sent)]
        self.answer.send(stamp, cmd, st)


def main(argv=None) -> int:
    """Run the allocator node as a process of its own; returns the exit code."""
    return run_node(NAME, AllocatorNode, argv)


if __name__ == "__main__":
    sys.exit(main())
