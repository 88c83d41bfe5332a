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

from rosgraph_msgs.msg import Clock

from tiltrotor_msgs.msg import FullStateReference
from tiltrotor_ros.core import so3
from tiltrotor_ros.core.trajectory import check_feasible, library, load_trajectory
from tiltrotor_ros.core.vehicle import Vehicle
from tiltrotor_ros.nodes.base import BusNode, declare_params, load_params, run_node, stamp_to_ns
from tiltrotor_ros.nodes.handshake import ReadyGate
from tiltrotor_ros.nodes.topics import RELIABLE, TOPICS
from tiltrotor_ros.nodes.convert import set_vec

NAME = "trajectory"


def resolve(name_or_path: str) -> Path:
    lib = library()
    return lib[name_or_path] if name_or_path in lib else Path(name_or_path)


class TrajectoryNode(BusNode):
    def __init__(self, argv, bus=None):
        super().__init__(NAME, bus)
        params = declare_params(self, load_params(NAME, argv), ("trajectory", "vehicle", "graph"))
        self.traj = load_trajectory(resolve(params["trajectory.file"]))
        check_feasible(self.traj, Vehicle.from_params(params), params["trajectory.max_rotor_speed_fraction"])
        self.pub = self.create_publisher(FullStateReference, TOPICS["reference"], RELIABLE)
        self.ready_gate = ReadyGate(self, params["graph.await_readers"])   # start-up handshake
        self.create_subscription(Clock, TOPICS["clock"], self._on_clock, RELIABLE)
        self.get_logger().info(f"trajectory {self.traj.name} ({self.traj.source}), {self.traj.duration:g} s")

    def _on_clock(self, msg: Clock):
        r = self.traj.sample(stamp_to_ns(msg.clock) * 1e-9)
        out = FullStateReference()
        out.header.stamp = msg.clock
        out.header.frame_id = "world"
        out.position.x, out.position.y, out.position.z = (float(x) for x in r.p)
        q = so3.quat_xyzw(r.R)
        out.orientation.x, out.orientation.y, out.orientation.z, out.orientation.w = (float(x) for x in q)
        for field, v in (("velocity", r.v), ("acceleration", r.a), ("jerk", r.j), ("angular_velocity", r.omega),
                         ("angular_acceleration", r.psi), ("angular_jerk", r.zeta)):
            set_vec(v, getattr(out, field))
        self.pub.publish(out)


def main(argv=None) -> int:
    return run_node(NAME, TrajectoryNode, argv)


if __name__ == "__main__":
    sys.exit(main())
