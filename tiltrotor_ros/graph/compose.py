"""Several nodes in one process, spun by one executor: the NUC side as it runs on one computer.

    python -m tiltrotor_ros.graph.compose estimator,controller,allocator,trajectory [--ros-args ...]

Each node is the same class as in its own process (nodes/<name>.py), with the same name, parameters and
topics: they share the process and its executor (nodes/base.py make_executor), and a topic that one of them
publishes and another consumes (nodes/topics.py local_topics) is handed on inside the process as well as
published over DDS, for the recorder and the other processes (nodes/base.py LocalBus); the process's DDS
publishes but the actuator command's are made after the chain has run (the plant waits for that one). The ROS
arguments apply to every node in the process; each node declares only the parameter sections it uses,
so per-node arguments (controller.type, trajectory.file, ...) can be given together.

Exit codes: 0 done or interrupted, 2 bad arguments or parameters.
"""

from __future__ import annotations

import importlib
import sys

#: The nodes of the NUC side (the vehicle's onboard computer), composed into one process by default
#: (tools/mission.py --nuc-process one); the plant and the recorder have processes of their own.
NUC_NODES = ("estimator", "controller", "allocator", "trajectory")
#: the NUC nodes of each vehicle (vehicle.type): the FAST-Hex's regulator is its controller and allocation in one
VEHICLE_NUC_NODES = {"omav": NUC_NODES, "fasthex": ("estimator", "regulator", "trajectory")}

#: The nodes a composed process can hold: {name: (module, class)}. The plant and the recorder drive their
#: own loops (the world side and the bag) and stay processes of their own.
COMPOSABLE = {
    "estimator": ("tiltrotor_ros.nodes.estimator", "EstimatorNode"),
    "controller": ("tiltrotor_ros.nodes.controller", "ControllerNode"),
    "regulator": ("tiltrotor_ros.nodes.regulator", "RegulatorNode"),
    "allocator": ("tiltrotor_ros.nodes.allocator", "AllocatorNode"),
    "trajectory": ("tiltrotor_ros.nodes.trajectory", "TrajectoryNode"),
    "echo_commander": ("tiltrotor_ros.stand_ins.echo_commander", "EchoCommander"),
    # the recorder records what the others publish and take, from the process (nodes/base.py LocalBus.record);
    # the visualisation takes its inputs from the recorder (nodes/viz.py); both are built after the others
    "recorder": ("tiltrotor_ros.nodes.recorder", "RecorderNode"),
    "viz": ("tiltrotor_ros.nodes.viz", "VizNode"),
}
#: built last, in this order: the recorder needs every other node's topics, the visualisation the recorder
LAST = ("recorder", "viz")


def module_of(name: str) -> str:
    """The module whose main() runs the node ``name`` as a process of its own (the flight stack's are in
    tiltrotor_ros/nodes/, the stand-ins of benchmarks and tests in tiltrotor_ros/stand_ins/)."""
    return COMPOSABLE[name][0] if name in COMPOSABLE else f"tiltrotor_ros.nodes.{name}"


def node_classes(names: list[str]) -> list:
    """The node classes of ``names`` (ValueError naming an unknown or repeated one)."""
    unknown = [n for n in names if n not in COMPOSABLE]
    if unknown or not names or len(set(names)) != len(names):
        raise ValueError(f"nodes {','.join(names) or '(none)'}: give each of {', '.join(COMPOSABLE)} at most once "
                         f"(unknown: {', '.join(unknown) or 'none'})")
    return [getattr(importlib.import_module(COMPOSABLE[n][0]), COMPOSABLE[n][1]) for n in names]


def main(argv=None) -> int:
    """Run the nodes named in ``argv[1]`` (comma-separated) in this process with one executor and a LocalBus;
    returns the exit code (2 for bad arguments)."""
    from tiltrotor_ros.nodes.base import LocalBus, run_nodes
    from tiltrotor_ros.nodes.handshake import names as split_names
    from tiltrotor_ros.nodes.topics import TOPICS, local_topics

    argv = list(sys.argv if argv is None else argv)
    ros = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    if ros != 2:
        print("compose: usage: python -m tiltrotor_ros.graph.compose NODE[,NODE...] [--ros-args ...]",
              file=sys.stderr)
        return 2
    names = split_names(argv[1])
    if "viz" in names and "recorder" not in names:
        print("compose: viz runs in a process only with the recorder (it takes its inputs from it)", file=sys.stderr)
        return 2
    names = [n for n in names if n not in LAST] + [n for n in LAST if n in names]
    try:
        classes = node_classes(names)
    except ValueError as exc:
        print(f"compose: {exc}", file=sys.stderr)
        return 2
    built: dict = {}

    def maker(name, cls):
        def make(argv, bus):
            built[name] = cls(argv, recorder=built["recorder"]) if name == "viz" else cls(argv, bus=bus)
            return built[name]
        return make

    # the plant's lockstep tick waits for the actuator command: it goes out at once, every other publish after it
    bus = LocalBus(local_topics(names), names, urgent=(TOPICS["actuator_command"],))
    return run_nodes("+".join(names), [maker(n, c) for n, c in zip(names, classes)], argv, bus=bus)


if __name__ == "__main__":
    sys.exit(main())
