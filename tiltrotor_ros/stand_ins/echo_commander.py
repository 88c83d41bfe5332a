"""Echo commander: a stand-in for the NUC that answers every actuator state with a fixed command.

    python -m tiltrotor_ros.stand_ins.echo_commander [--ros-args --params-file F ...]

For each /pixhawk/actuator_state it publishes /pixhawk/actuator_command with the same stamp: the
pseudo-inverse hover allocation of the initial attitude (no feedback). It lets the plant run in
lockstep without the estimator, controller and allocator: tests, and the messaging/physics benchmark.
"""

from __future__ import annotations

import sys

from scipy.spatial.transform import Rotation

from tiltrotor_msgs.msg import ActuatorCommand
from tiltrotor_ros.core.vehicle import Vehicle
from tiltrotor_ros.nodes.base import BusNode, FramePackers, declare_params, load_params, run_node
from tiltrotor_ros.nodes.handshake import ReadyGate
from tiltrotor_ros.nodes.topics import RELIABLE, TOPICS

NAME = "echo_commander"


class EchoCommander(BusNode):
    """The echo commander (module docstring): answers each /pixhawk/actuator_state with a /pixhawk/actuator_command
    of the same stamp and frame, the hover command of the initial attitude (sim.initial.rpy_deg). ``bus``: the
    LocalBus of a composed process (None: a process of its own)."""

    def __init__(self, argv, bus=None):
        super().__init__(NAME, bus)
        params = declare_params(self, load_params(NAME, argv), ("vehicle", "sim", "graph"))
        R0 = Rotation.from_euler("xyz", params["sim.initial.rpy_deg"], degrees=True).as_matrix()
        self.omega, self.alpha = Vehicle.from_params(params).hover(R0)
        self.pub = self.create_publisher(ActuatorCommand, TOPICS["actuator_command"], RELIABLE)
        self.ready_gate = ReadyGate(self, params["graph.await_readers"])   # start-up handshake
        self._pack = FramePackers("tiltrotor_msgs/msg/ActuatorCommand", "header.stamp", "rotor_speed", "tilt_angle")
        self.take(TOPICS["actuator_state"], self._echo, RELIABLE)

    def _echo(self, state):
        """An ActuatorState (wire view): the fixed command with its header."""
        self.pub.publish(self._pack[state.header.frame_id](state.header.stamp, self.omega, self.alpha))


def main(argv=None) -> int:
    """Run the echo commander as a process of its own; returns the exit code."""
    return run_node(NAME, EchoCommander, argv)


if __name__ == "__main__":
    sys.exit(main())
