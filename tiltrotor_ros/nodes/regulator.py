"""Regulator node: the FAST-Hex's controller and allocation in one (core/regulator.py), on the NUC.

    python -m tiltrotor_ros.nodes.regulator [--ros-args --params-file params/fasthex/vehicle.yaml ...]

Flown in place of the controller and the allocator when vehicle.type is fasthex (scripts/run.sh --vehicle
fasthex). It takes what the controller takes (/nuc/odometry + /nuc/acceleration, /nuc/reference, the estimator's
status: nodes/controller.py, whose state, reference and lockstep handling it shares) and answers each tick with
the rotor speeds itself, /pixhawk/actuator_command (slots 1..6; the tilt slots 1 and 2 carry the flight's alpha
and beta, which the plant flies from its own parameters), and /nuc/controller_status (controller "regulator").
The allocation is F(alpha(t), beta(t)) of the flight's tilt (vehicle.fasthex.*, sim/fasthex.py), the same the
plant flies. A tick without a state (the estimator initialises, or the state was rejected) is answered with the
last command (at first the hover speeds of the initial attitude).
"""

from __future__ import annotations

import sys

import numpy as np

from tiltrotor_msgs.msg import ActuatorCommand
from tiltrotor_ros.core.regulator import Gains, Regulator
from tiltrotor_ros.nodes.base import FramePackers, run_node
from tiltrotor_ros.nodes.controller import ControllerNode
from tiltrotor_ros.nodes.topics import RELIABLE, TOPICS

NAME = "regulator"


class RegulatorNode(ControllerNode):
    """The controller node with the FAST-Hex's regulator as its law and the actuator command as its output."""

    NAME = NAME
    SECTIONS = ("vehicle", "controller", "regulator", "sim", "graph")

    def _setup(self, params):
        from scipy.spatial.transform import Rotation

        from tiltrotor_ros.sim.fasthex import FastHexPlant

        self.body = FastHexPlant.vehicle_of(params)
        b = self.body
        self.ctl = Regulator(b.mass, b.inertia, b.gravity, b.c_f, b.w_min, b.w_max, Gains.from_params(params))
        self.kind = NAME
        R0 = Rotation.from_euler("xyz", params["sim.initial.rpy_deg"], degrees=True).as_matrix()
        self._last = b.hover(R0)[0]
        self._speeds = np.zeros(12)
        self._tilts = np.zeros(6)
        self._pack = FramePackers("tiltrotor_msgs/msg/ActuatorCommand", "header.stamp", "rotor_speed", "tilt_angle")
        return self.create_publisher(ActuatorCommand, TOPICS["actuator_command"], RELIABLE)

    def _command(self, stamp, frame) -> bytes:
        self._speeds[:6] = self._last
        self._tilts[:2] = self.body.profile.at(stamp * 1e-9)
        return self._pack[frame](stamp, self._speeds, self._tilts)

    def _idle(self, stamp, frame) -> bytes:
        return self._command(stamp, frame)

    def _law(self, stamp, frame, state, ref):
        out = self.ctl.update(state, ref, self.body.allocation(stamp * 1e-9))
        self._last = out.speeds
        return self._command(stamp, frame), out.position_error, out.attitude_error, out.saturated


def main(argv=None) -> int:
    """Run the regulator node as a process of its own; returns the exit code."""
    return run_node(NAME, RegulatorNode, argv)


if __name__ == "__main__":
    sys.exit(main())
