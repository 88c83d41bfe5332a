"""Trivial nodes: the graph's topology, message types and rates without physics or math (the messaging
floor of scripts/bench.sh graph).

    python -m tiltrotor_ros.nodes.trivial plant|estimator|controller|allocator|trajectory [--ros-args ...]

Each takes the name, topics, QoS and start-up handshake of the real node and answers the same events
with default messages stamped like the real ones: the plant is the real plant node (lockstep, resend,
status) around a plant without physics; the estimator answers each IMU sample with odometry,
acceleration and status; the controller each tick's odometry + acceleration + reference with a jerk
command and status; the allocator each jerk command with an actuator command and status; the
trajectory publisher each /clock with a reference.
"""

from __future__ import annotations

import sys

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from tiltrotor_msgs.msg import (AccelerationEstimate, ActuatorCommand, ActuatorState, AllocationStatus, BodyJerk,
                                ControllerStatus, EstimatorStatus, FullStateReference, LockstepTick)
from tiltrotor_ros.nodes.base import declare_params, load_params, run_node, stamp_to_ns
from tiltrotor_ros.nodes.handshake import ReadyGate
from tiltrotor_ros.nodes.topics import RELIABLE, TOPICS
from tiltrotor_ros.nodes.plant import PlantNode
from tiltrotor_ros.sim.plant import Counters, ImuSample, MocapSample, Observation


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
        return self.k * self.tick_ns

    @property
    def t(self) -> float:
        return self.stamp_ns * 1e-9

    def set_command(self, rotor_speed, tilt_angle) -> bool:
        self.counters.commands_accepted += 1
        return True

    def observe(self) -> Observation:
        s, z3 = self.stamp_ns, np.zeros(3)
        measured = s - self.latency_ns
        mocap = [MocapSample(measured, z3, np.array([0.0, 0.0, 0.0, 1.0]))] \
            if measured >= 0 and measured % self.mocap_period_ns == 0 else []
        return Observation(s, [ImuSample(s, z3, z3)], mocap, np.zeros(12), np.zeros(6), np.zeros(6), z3,
                           np.array([0.0, 0.0, 0.0, 1.0]), z3, z3, z3, z3, z3, z3, self.failsafe)

    def advance(self) -> Observation:
        self.k += 1
        return self.observe()


class TrivialPlant(PlantNode):
    plant_class = NullPlant


class _Trivial(Node):
    def __init__(self, name, argv):
        super().__init__(name)
        self.params = declare_params(self, load_params(name, argv), ("sim", "graph"))

    def _gate(self):
        self.ready_gate = ReadyGate(self, self.params["graph.await_readers"])


class TrivialEstimator(_Trivial):
    def __init__(self, argv):
        super().__init__("estimator", argv)
        self.create_subscription(PoseStamped, TOPICS["mocap"], lambda m: None, RELIABLE)
        self.create_subscription(LockstepTick, TOPICS["lockstep"], lambda m: None, RELIABLE)
        self.create_subscription(Imu, TOPICS["imu"], self._on_imu, RELIABLE)
        self.pubs = [self.create_publisher(t, TOPICS[k], RELIABLE) for t, k in
                     ((Odometry, "odometry"), (AccelerationEstimate, "acceleration"),
                      (EstimatorStatus, "estimator_status"))]
        self._gate()

    def _on_imu(self, msg):
        for pub in self.pubs:
            out = pub.msg_type()
            out.header.stamp = msg.header.stamp
            pub.publish(out)


class TrivialController(_Trivial):
    def __init__(self, argv):
        super().__init__("controller", argv)
        self._parts: dict[int, set] = {}
        for t, k in ((Odometry, "odometry"), (AccelerationEstimate, "acceleration"), (FullStateReference, "reference")):
            self.create_subscription(t, TOPICS[k], lambda m, k=k: self._on_part(m, k), RELIABLE)
        self.create_subscription(EstimatorStatus, TOPICS["estimator_status"], lambda m: None, RELIABLE)
        self.pub_jerk = self.create_publisher(BodyJerk, TOPICS["jerk_command"], RELIABLE)
        self.pub_status = self.create_publisher(ControllerStatus, TOPICS["controller_status"], RELIABLE)
        self._gate()

    def _on_part(self, msg, kind):
        s = stamp_to_ns(msg.header.stamp)
        parts = self._parts.setdefault(s, set())
        parts.add(kind)
        if len(parts) == 3:                         # the tick's state and reference: answer once
            del self._parts[s]
            self._parts = {k: v for k, v in self._parts.items() if k > s}
            for pub in (self.pub_jerk, self.pub_status):
                out = pub.msg_type()
                out.header.stamp = msg.header.stamp
                pub.publish(out)


class TrivialAllocator(_Trivial):
    def __init__(self, argv):
        super().__init__("allocator", argv)
        self.create_subscription(ActuatorState, TOPICS["actuator_state"], lambda m: None, RELIABLE)
        self.create_subscription(BodyJerk, TOPICS["jerk_command"], self._on_jerk, RELIABLE)
        self.pub_cmd = self.create_publisher(ActuatorCommand, TOPICS["actuator_command"], RELIABLE)
        self.pub_status = self.create_publisher(AllocationStatus, TOPICS["allocation_status"], RELIABLE)
        self._gate()

    def _on_jerk(self, msg):
        for pub in (self.pub_cmd, self.pub_status):      # the order of the real allocator
            out = pub.msg_type()
            out.header.stamp = msg.header.stamp
            pub.publish(out)


class TrivialTrajectory(_Trivial):
    def __init__(self, argv):
        super().__init__("trajectory", argv)
        self.pub = self.create_publisher(FullStateReference, TOPICS["reference"], RELIABLE)
        self.create_subscription(Clock, TOPICS["clock"], self._on_clock, RELIABLE)
        self._gate()

    def _on_clock(self, msg):
        out = FullStateReference()
        out.header.stamp = msg.clock
        self.pub.publish(out)


ROLES = {"plant": TrivialPlant, "estimator": TrivialEstimator, "controller": TrivialController,
         "allocator": TrivialAllocator, "trajectory": TrivialTrajectory}


def main(argv=None) -> int:
    argv = list(sys.argv if argv is None else argv)
    role = argv[1] if len(argv) > 1 else ""
    if role not in ROLES:
        print(f"trivial: give a role first: {' | '.join(ROLES)}", file=sys.stderr)
        return 2
    return run_node(role, ROLES[role], [argv[0], *argv[2:]])


if __name__ == "__main__":
    sys.exit(main())
