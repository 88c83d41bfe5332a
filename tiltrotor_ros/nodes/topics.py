"""The graph's names: every topic with its message type, which nodes consume it, and the QoS profiles
(README.md "Topics"). No node code here: tools import it to know the graph."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# The one documented list of topic names (README.md "Topics").
TOPICS = {
    "clock": "/clock",
    "imu": "/pixhawk/imu",
    "mocap": "/vicon/omav/pose",
    "actuator_state": "/pixhawk/actuator_state",
    "actuator_command": "/pixhawk/actuator_command",
    "ground_truth": "/sim/ground_truth",
    "ground_truth_accel": "/sim/ground_truth_acceleration",
    "imu_bias": "/sim/imu_bias",
    "plant_status": "/sim/plant_status",
    "failsafe": "/sim/failsafe",
    "scenario": "/sim/scenario",
    "lockstep": "/sim/lockstep",
    "odometry": "/nuc/odometry",
    "acceleration": "/nuc/acceleration",
    "estimator_status": "/nuc/estimator_status",
    "reference": "/nuc/reference",
    "jerk_command": "/nuc/jerk_command",
    "controller_status": "/nuc/controller_status",
    "allocation_status": "/nuc/allocation_status",
    "tf": "/tf",
    "tf_static": "/tf_static",
    "viz_vehicle": "/viz/vehicle",
    "viz_path": "/viz/path",
}

#: The topics only the visualisation node publishes (nodes/viz.py; scripts/run.sh --viz off: none of them).
VIZ_TOPICS = ("tf", "tf_static", "viz_vehicle", "viz_path")

#: Message type of each topic of the graph (the recorder subscribes to these at once, before their
#: publishers exist, so that no early message is lost to discovery).
TOPIC_TYPES = {
    "clock": "rosgraph_msgs/msg/Clock", "imu": "sensor_msgs/msg/Imu", "mocap": "geometry_msgs/msg/PoseStamped",
    "actuator_state": "tiltrotor_msgs/msg/ActuatorState", "actuator_command": "tiltrotor_msgs/msg/ActuatorCommand",
    "ground_truth": "nav_msgs/msg/Odometry", "ground_truth_accel": "tiltrotor_msgs/msg/AccelerationEstimate",
    "imu_bias": "sensor_msgs/msg/Imu", "plant_status": "tiltrotor_msgs/msg/PlantStatus",
    "failsafe": "tiltrotor_msgs/msg/FailsafeEvent", "scenario": "tiltrotor_msgs/msg/ScenarioEvent",
    "lockstep": "tiltrotor_msgs/msg/LockstepTick",
    "odometry": "nav_msgs/msg/Odometry", "acceleration": "tiltrotor_msgs/msg/AccelerationEstimate",
    "estimator_status": "tiltrotor_msgs/msg/EstimatorStatus", "reference": "tiltrotor_msgs/msg/FullStateReference",
    "jerk_command": "tiltrotor_msgs/msg/BodyJerk", "controller_status": "tiltrotor_msgs/msg/ControllerStatus",
    "allocation_status": "tiltrotor_msgs/msg/AllocationStatus",
    "tf": "tf2_msgs/msg/TFMessage", "tf_static": "tf2_msgs/msg/TFMessage",
    "viz_vehicle": "visualization_msgs/msg/MarkerArray", "viz_path": "visualization_msgs/msg/MarkerArray",
}

#: Message type of each topic name of the graph
TOPIC_TYPE = {TOPICS[k]: t for k, t in TOPIC_TYPES.items()}

#: Which nodes of the graph subscribe to which topic (besides a recorder, which takes every topic). A node's
#: start-up handshake waits for those of them that are among its graph.peers (ReadyGate).
CONSUMERS = {
    "imu": ("estimator",), "mocap": ("estimator",), "lockstep": ("estimator",), "actuator_state": ("allocator", "viz"),
    "clock": ("trajectory",), "ground_truth": ("viz",),
    "odometry": ("controller", "viz"), "acceleration": ("controller",), "estimator_status": ("controller", "viz"),
    "reference": ("controller", "viz"), "jerk_command": ("allocator",), "actuator_command": ("plant",),
}

#: Which node of the NUC side publishes which topic: in a composed process (graph/compose.py) a topic whose
#: publisher and a consumer are both inside it is handed on in the process (nodes/base.py LocalBus).
PRODUCERS = {
    "odometry": "estimator", "acceleration": "estimator", "estimator_status": "estimator",
    "reference": "trajectory", "jerk_command": "controller", "controller_status": "controller",
    "actuator_command": "allocator", "allocation_status": "allocator",
}


def local_topics(nodes) -> frozenset[str]:
    """The topic names that nodes composed into one process hand on to each other in it: published by one of
    ``nodes`` and consumed by another."""
    inside = set(nodes)
    return frozenset(TOPICS[k] for k, p in PRODUCERS.items()
                     if p in inside and any(c in inside for c in CONSUMERS.get(k, ())))


#: Reliable, volatile, depth 100: nothing is lost between processes on one machine in lockstep.
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


#: The start-up handshake: each node announces its name here once it is ready (see ReadyGate). Transient
#: local, so an announcement made before the plant's subscription matched still reaches it.
READY_TOPIC = "/graph/ready"
READY_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: /tf_static as tf2 expects it: reliable, transient local, so a listener that comes later still gets the fixed
#: frames (published once).
STATIC_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
