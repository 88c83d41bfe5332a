"""Trajectory publisher: the full-state reference of a waypoint trajectory, on every /clock tick.

    python -m tiltrotor_ros.nodes.trajectory --ros-args -p trajectory.file:=f_roll_flip

The waypoint file (a name from params/trajectories/ or a path) is validated before anything flies:
bad times, values, fields, points or paths outside the flight volume, and wrenches beyond the rotor
limits stop the node (exit 2) with the file, the waypoint and the problem. For each /clock it publishes
/nuc/reference stamped with that time (the trajectory's last state after its end), so a lockstep
controller gets the reference of its own tick.
"""

from __future__ import annotations

import sys
from pathlib import Path

from tiltrotor_msgs.msg import FullStateReference
from tiltrotor_ros.core import so3
from tiltrotor_ros.core.trajectory import check_feasible, flight_volume, library, load_trajectory
from tiltrotor_ros.core.vehicle import Vehicle
from tiltrotor_ros.nodes.base import BusNode, FramePackers, declare_params, load_params, run_node
from tiltrotor_ros.nodes.handshake import ReadyGate
from tiltrotor_ros.nodes.topics import RELIABLE, TOPICS

NAME = "trajectory"


def resolve(name_or_path: str, vehicle: str = "omav") -> Path:
    """The file of a trajectory given by its name (core/trajectory.py library of ``vehicle``) or its path."""
    lib = library(vehicle)
    return lib[name_or_path] if name_or_path in lib else Path(name_or_path)


class TrajectoryNode(BusNode):
    """The trajectory publisher (module docstring): loads trajectory.file (a name of vehicle.type's library or a
    path) and checks it against the flight volume and the vehicle's limits; then for each /clock publishes
    /nuc/reference stamped with that time. ``bus``: the LocalBus of a composed process (None: a process of its
    own)."""

    def __init__(self, argv, bus=None):
        super().__init__(NAME, bus)
        params = declare_params(self, load_params(NAME, argv), ("trajectory", "vehicle", "graph"))
        self.traj = load_trajectory(resolve(params["trajectory.file"], params["vehicle.type"]), flight_volume(params))
        if params["vehicle.type"] == "fasthex":
            from tiltrotor_ros.sim.fasthex import check_flight

            check_flight(self.traj, params)
        else:
            check_feasible(self.traj, Vehicle.from_params(params), params["trajectory.max_rotor_speed_fraction"])
        self.pub = self.create_publisher(FullStateReference, TOPICS["reference"], RELIABLE)
        self.ready_gate = ReadyGate(self, params["graph.await_readers"])   # start-up handshake
        self.take(TOPICS["clock"], self._on_clock, RELIABLE)
        self._pack = FramePackers("tiltrotor_msgs/msg/FullStateReference", "header.stamp", "position", "orientation",
                                  "velocity", "acceleration", "jerk", "angular_velocity", "angular_acceleration",
                                  "angular_jerk")["world"]
        self.get_logger().info(f"trajectory {self.traj.name} ({self.traj.source}), {self.traj.duration:g} s")

    def _on_clock(self, msg):
        """A rosgraph_msgs/Clock (wire view)."""
        r = self.traj.sample(msg.clock * 1e-9)
        self.pub.publish(self._pack(msg.clock, r.p, so3.quat_xyzw(r.R), r.v, r.a, r.j, r.omega, r.psi, r.zeta))


def main(argv=None) -> int:
    """Run the trajectory node as a process of its own; returns the exit code."""
    return run_node(NAME, TrajectoryNode, argv)


if __name__ == "__main__":
    sys.exit(main())
