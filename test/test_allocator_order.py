"""The allocator node in lockstep does not depend on which of a tick's two inputs comes first: the plant's
/pixhawk/actuator_state and the controller's /nuc/jerk_command are different writers, and under load the jerk
command can arrive first. Its health check must see the tick's measurement before the tick's step (core
allocation.observe's contract); before this was enforced, runs under load excluded every actuator and fell.

Two allocator nodes (in this process, fed by hand, no graph) get the same ticks: one the state first, the other
the command first. Their commands, health models and exclusions must be identical at every tick. The actuators
are simulated here as first-order lags of the commands sent, with the vehicle's time constants."""

import math

import numpy as np
import rclpy

from tiltrotor_msgs.msg import ActuatorState, BodyJerk
from tiltrotor_ros.bagio import wire
from tiltrotor_ros.nodes.allocator import AllocatorNode
from tiltrotor_ros.nodes.base import ns_to_stamp

COMMAND = wire.codec("tiltrotor_msgs/msg/ActuatorCommand")


def _state(k, w, a):
    m = ActuatorState()
    ns_to_stamp(k * 10_000_000, m.header.stamp)
    m.rotor_speed, m.tilt_angle = [float(x) for x in w], [float(x) for x in a]
    return wire.view_of(m)


def _jerk(k):
    m = BodyJerk()
    ns_to_stamp(k * 10_000_000, m.header.stamp)
    t = k * 0.01
    # a brisk sideways push and back: the commands change fast enough for the order to matter
    m.force_rate.x, m.force_rate.y = 60.0 * math.sin(4.0 * t), 25.0 * math.cos(3.0 * t)
    m.torque_rate.z = 2.0 * math.sin(5.0 * t)
    return wire.view_of(m)


def test_the_order_of_a_ticks_state_and_command_does_not_change_the_allocation():
    rclpy.init()
    try:
        first, late = AllocatorNode(["allocator"]), AllocatorNode(["allocator"])
        assert first.lockstep and late.lockstep and first.alloc.fault_detection
        v = first.alloc.v
        w, _ = v.hover()
        actuators = {id(first): (w.copy(), np.zeros(6)), id(late): (w.copy(), np.zeros(6))}
        tau_w, tau_a = first.alloc.actuator_tau
        dt = 0.01
        for k in range(150):
            for node in (first, late):
                ws, a = actuators[id(node)]
                state, jerk = _state(k, ws, a), _jerk(k)
                if node is first:
                    node._on_state(state)
                    node._on_jerk(jerk)
                else:
                    node._on_jerk(jerk)
                    assert node.answer.stamp != k * 10_000_000          # it waits for the tick's state
                    node._on_state(state)
                assert node.answer.stamp == k * 10_000_000, "the tick was not answered"
                cmd = COMMAND.decode(node.answer._msgs[0])
                cw, ca = np.array(cmd.rotor_speed), np.array(cmd.tilt_angle)
                # the actuators respond to this command over the tick (first-order lags)
                actuators[id(node)] = (cw + (ws - cw) * math.exp(-dt / tau_w), ca + (a - ca) * math.exp(-dt / tau_a))
            a_cmd, b_cmd = (COMMAND.decode(n.answer._msgs[0]) for n in (first, late))
            assert list(a_cmd.rotor_speed) == list(b_cmd.rotor_speed), k
            assert list(a_cmd.tilt_angle) == list(b_cmd.tilt_angle), k
            for x, y in zip(first.alloc._model, late.alloc._model):
                assert np.array_equal(x, y), k
        assert all(first.alloc.rotor_ok) and all(first.alloc.tilt_ok)
        assert all(late.alloc.rotor_ok) and all(late.alloc.tilt_ok)
        # the commands did move (the check above compares something)
        speeds = np.array(COMMAND.decode(first.answer._msgs[0]).rotor_speed)
        assert np.abs(speeds - w).max() > 5.0
        first.destroy_node()
        late.destroy_node()
    finally:
        rclpy.try_shutdown()
