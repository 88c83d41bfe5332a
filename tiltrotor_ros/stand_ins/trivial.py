"""Trivial nodes: the graph's topology, message types and rates without physics or math (the messaging
floors of scripts/bench.sh graph).

    python -m tiltrotor_ros.stand_ins.trivial plant|estimator|controller|allocator|trajectory [--objects]
        [--ros-args ...]

Each takes the name, topics, QoS and start-up handshake of the real node and answers the same events
with default messages stamped like the real ones: the plant is the real plant node (lockstep, resend,
status) around a plant without physics; the estimator answers each IMU sample with odometry,
acceleration and status; the controller each tick's odometry + acceleration + reference with a jerk
command and status; the allocator each jerk command with an actuator command and status; the
trajectory publisher each /clock with a reference.

By default they move messages as the real nodes do, over the wire layer (tiltrotor_ros/bagio/wire.py: raw
subscriptions decoded to views, bytes published from packers): the messaging floor. With ``--objects`` they
build, publish and take rclpy message objects instead (the floor of rclpy's object API, kept as a reference).
"""

from __future__ import annotations

import sys

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from tiltrotor_msgs.msg import (AccelerationEstimate, ActuatorCommand, ActuatorState, LockstepTick)
from tiltrotor_ros.nodes.base import declare_params, load_params, ns_to_stamp, run_node, stamp_to_ns, take
from tiltrotor_ros.nodes.handshake import ReadyGate
from tiltrotor_ros.nodes.topics import RELIABLE, TOPIC_TYPES, TOPICS
from tiltrotor_ros.nodes.plant import PlantNode
from tiltrotor_ros.sim.plant import Counters, ImuSample, MocapSample, Observation, PowerState
from tiltrotor_ros.bagio import wire

#: set by main(): rclpy message objects (True) or the wire layer
OBJECTS = False


class NullPlant:
    """The interface of sim.plant.Plant with nothing simulated: zero states on the real schedule."""

    def __init__(self, params):
        self.tick_ns = int(round(1e9 / params["sim.control_rate"]))
        self.mocap_period_ns = int(round(1e9 / params["sim.mocap_rate"]))
        self.latency_ns = int(round(params["sim.mocap.latency"] * 1e9))
        self.k = 0
        self.counters = Counters()
        self.failsafe = "off"
        self.failsafe_events = []          # never: nothing flies
        self.scenario, self.scenario_log = None, []

    @property
    def stamp_ns(self) -> int:
        """Sim time now, ns (a whole number of control ticks)."""
        return self.k * self.tick_ns

    @property
    def t(self) -> float:
        """Sim time now, s."""
        return self.stamp_ns * 1e-9

    def set_command(self, rotor_speed, tilt_angle) -> bool:
        """Accept (and count) any command; True."""
        self.counters.commands_accepted += 1
        return True

    def observe(self) -> Observation:
        """The tick's Observation: at rest at the origin, level, zero actuators and biases, a full battery; one IMU
        sample, and a pose when one measured sim.mocap.latency ago falls on the mocap schedule."""
        s, z3 = self.stamp_ns, np.zeros(3)
        measured = s - self.latency_ns
        mocap = [MocapSample(measured, z3, np.array([0.0, 0.0, 0.0, 1.0]))] \
            if measured >= 0 and measured % self.mocap_period_ns == 0 else []
        return Observation(s, [ImuSample(s, z3, z3)], mocap, np.zeros(12), np.zeros(6), np.zeros(6), z3,
                           np.array([0.0, 0.0, 0.0, 1.0]), z3, z3, z3, z3, z3, z3, self.failsafe,
                           PowerState(np.zeros(12), np.zeros(12), 0.0, 0.0, 1.0, 0.0))

    def advance(self) -> Observation:
        """Move to the next control tick; its Observation."""
        self.k += 1
        return self.observe()


class TrivialPlant(PlantNode):
    """The real plant node around a NullPlant; with ``--objects`` it takes the command and publishes the per-tick
    messages as rclpy message objects."""

    plant_class = NullPlant

    def __init__(self, argv):
        super().__init__(argv)
        if OBJECTS:                           # the command as an rclpy message object
            for sub in list(self.subscriptions):
                if sub.topic_name == TOPICS["actuator_command"]:
                    self.destroy_subscription(sub)
            self.create_subscription(ActuatorCommand, TOPICS["actuator_command"], self._on_command_object, RELIABLE)

    def _on_command_object(self, msg):
        self._on_command(_Stamped(stamp_to_ns(msg.header.stamp), msg))

    def _publish(self, o) -> None:
        if not OBJECTS:
            return super()._publish(o)
        # what the plant node published per tick with rclpy message objects
        clock = Clock()
        ns_to_stamp(o.stamp_ns, clock.clock)
        self.pub_clock.publish(clock)
        tick = LockstepTick()
        tick.header.stamp, tick.header.frame_id = clock.clock, "world"
        tick.mocap_stamps = [Time(sec=s.stamp_ns // 1_000_000_000, nanosec=s.stamp_ns % 1_000_000_000) for s in o.mocap]
        self.pub_lockstep.publish(tick)
        for s in o.mocap:
            m = PoseStamped()
            ns_to_stamp(s.stamp_ns, m.header.stamp)
            m.header.frame_id = "world"
            _fill(m.pose.position, s.position)
            _fill(m.pose.orientation, s.quat_xyzw)
            self.pub_mocap.publish(m)
        for s in o.imu:
            m = Imu()
            ns_to_stamp(s.stamp_ns, m.header.stamp)
            m.header.frame_id = "base_link"
            m.orientation_covariance[0] = -1.0
            _fill(m.angular_velocity, s.gyro)
            _fill(m.linear_acceleration, s.accel)
            m.angular_velocity_covariance[0::4] = [self._gyr_var] * 3
            m.linear_acceleration_covariance[0::4] = [self._acc_var] * 3
            self.pub_imu.publish(m)
        st = ActuatorState()
        st.header.stamp, st.header.frame_id = clock.clock, "base_link"
        st.rotor_speed, st.tilt_angle, st.tilt_rate = o.rotor_speed, o.tilt_angle, o.tilt_rate
        self.pub_state.publish(st)
        od = Odometry()
        od.header.stamp, od.header.frame_id, od.child_frame_id = clock.clock, "world", "base_link"
        _fill(od.pose.pose.position, o.position)
        _fill(od.pose.pose.orientation, o.quat_xyzw)
        _fill(od.twist.twist.linear, o.velocity)
        _fill(od.twist.twist.angular, o.angular_velocity)
        acc = AccelerationEstimate()
        acc.header.stamp, acc.header.frame_id = clock.clock, "world"
        _fill(acc.linear, o.acceleration)
        _fill(acc.angular, o.angular_acceleration)
        bias = Imu()
        bias.header.stamp, bias.header.frame_id = clock.clock, "base_link"
        bias.orientation_covariance[0] = -1.0
        _fill(bias.linear_acceleration, o.accel_bias)
        _fill(bias.angular_velocity, o.gyro_bias)
        for pub, m in ((self.pub_truth, od), (self.pub_truth_acc, acc), (self.pub_bias, bias)):
            pub.publish(m)


class _Stamped:
    """An ActuatorCommand object with the stamp of a wire view (what PlantNode._on_command reads)."""

    def __init__(self, stamp_ns, msg):
        self.header = wire.codec("std_msgs/msg/Header").view(stamp_ns, msg.header.frame_id)
        self.rotor_speed, self.tilt_angle = msg.rotor_speed, msg.tilt_angle


def _fill(xyz, values) -> None:
    for name, v in zip(("x", "y", "z", "w"), values):
        setattr(xyz, name, float(v))


class _Trivial(Node):
    def __init__(self, name, argv):
        super().__init__(name)
        self.params = declare_params(self, load_params(name, argv), ("sim", "graph"))

    def _gate(self):
        self.ready_gate = ReadyGate(self, self.params["graph.await_readers"])

    def _listen(self, key: str, callback) -> None:
        """Take topic ``key``: objects, or bytes decoded by the wire layer; ``callback(stamp_ns)``."""
        if OBJECTS:
            cls = wire.message_class(TOPIC_TYPES[key])
            self.create_subscription(cls, TOPICS[key], lambda m: callback(stamp_to_ns(
                m.clock if key == "clock" else m.header.stamp)), RELIABLE)
        else:
            take(self, TOPICS[key], lambda v: callback(v.clock if key == "clock" else v.header.stamp), RELIABLE)

    def _outputs(self, *keys):
        """Publishers of ``keys`` and a function that publishes a default message stamped ``ns`` on each."""
        pubs = [self.create_publisher(wire.message_class(TOPIC_TYPES[k]), TOPICS[k], RELIABLE) for k in keys]
        packers = [wire.codec(TOPIC_TYPES[k]).packer("header.stamp").pack for k in keys]

        def send(ns: int) -> None:
            for pub, pack in zip(pubs, packers):
                if OBJECTS:
                    out = pub.msg_type()
                    ns_to_stamp(ns, out.header.stamp)
                    pub.publish(out)
                else:
                    pub.publish(pack(ns))
        return pubs, send


class TrivialEstimator(_Trivial):
    """The estimator's stand-in: takes /vicon/omav/pose, /sim/lockstep and /pixhawk/imu, and answers each IMU sample
    with default /nuc/odometry, /nuc/acceleration and /nuc/estimator_status of its stamp."""

    def __init__(self, argv):
        super().__init__("estimator", argv)
        self._listen("mocap", lambda s: None)
        self._listen("lockstep", lambda s: None)
        self._listen("imu", self._on_imu)
        self.pubs, self._send = self._outputs("odometry", "acceleration", "estimator_status")
        self._gate()

    def _on_imu(self, stamp):
        self._send(stamp)


class TrivialController(_Trivial):
    """The controller's stand-in: takes /nuc/estimator_status, and answers each stamp once its /nuc/odometry,
    /nuc/acceleration and /nuc/reference have come with default /nuc/jerk_command and /nuc/controller_status."""

    def __init__(self, argv):
        super().__init__("controller", argv)
        self._parts: dict[int, set] = {}
        for k in ("odometry", "acceleration", "reference"):
            self._listen(k, lambda s, k=k: self._on_part(s, k))
        self._listen("estimator_status", lambda s: None)
        (self.pub_jerk, self.pub_status), self._send = self._outputs("jerk_command", "controller_status")
        self._gate()

    def _on_part(self, s, kind):
        parts = self._parts.setdefault(s, set())
        parts.add(kind)
        if len(parts) == 3:                         # the tick's state and reference: answer once
            del self._parts[s]
            self._parts = {k: v for k, v in self._parts.items() if k > s}
            self._send(s)


class TrivialAllocator(_Trivial):
    """The allocator's stand-in: takes /pixhawk/actuator_state, and answers each /nuc/jerk_command with default
    /pixhawk/actuator_command and /nuc/allocation_status of its stamp."""

    def __init__(self, argv):
        super().__init__("allocator", argv)
        self._listen("actuator_state", lambda s: None)
        self._listen("jerk_command", self._on_jerk)
        (self.pub_cmd, self.pub_status), self._send = self._outputs("actuator_command", "allocation_status")
        self._gate()

    def _on_jerk(self, stamp):
        self._send(stamp)                              # the order of the real allocator


class TrivialTrajectory(_Trivial):
    """The trajectory publisher's stand-in: answers each /clock with a default /nuc/reference of its time."""

    def __init__(self, argv):
        super().__init__("trajectory", argv)
        (self.pub,), self._send = self._outputs("reference")
        self._listen("clock", self._on_clock)
        self._gate()

    def _on_clock(self, stamp):
        self._send(stamp)


ROLES = {"plant": TrivialPlant, "estimator": TrivialEstimator, "controller": TrivialController,
         "allocator": TrivialAllocator, "trajectory": TrivialTrajectory}


def main(argv=None) -> int:
    """Run the stand-in of the role ``argv[1]`` (a key of ROLES), with rclpy message objects when ``--objects``
    follows it; returns the exit code (2 without a known role)."""
    global OBJECTS
    argv = list(sys.argv if argv is None else argv)
    role = argv[1] if len(argv) > 1 else ""
    if role not in ROLES:
        print(f"trivial: give a role first: {' | '.join(ROLES)}", file=sys.stderr)
        return 2
    rest = argv[2:]
    if rest[:1] == ["--objects"]:
        OBJECTS, rest = True, rest[1:]
    return run_node(role, ROLES[role], [argv[0], *rest])


if __name__ == "__main__":
    sys.exit(main())
