"""The graph's names: one record per topic (name, message type, producer, consumers, rate, QoS; README.md
"Topics", docs/contract.md) and the start-up handshake's topic. No node code here: tools import it to know the
graph."""

from __future__ import annotations

from dataclasses import dataclass

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Reliable, volatile, depth 100: nothing is lost between processes on one machine in lockstep.
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

#: /tf_static as tf2 expects it: reliable, transient local, so a listener that comes later still gets the fixed
#: frames (published once).
STATIC_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: the QoS profiles of the graph's topics, by the name a Topic record gives
QOS = {"reliable": RELIABLE, "static": STATIC_QOS}


@dataclass(frozen=True)
class Topic:
    """One topic of the graph: its ``key`` (what the code calls it), ``name``, message ``type``, the node that
    publishes it (``producer``), the nodes that subscribe to it (``consumers``, besides a recorder, which takes
    every topic), its ``rate`` and its QoS (``qos``, a key of QOS; :attr:`profile`; docs/contract.md)."""

    key: str
    name: str
    type: str
    producer: str
    consumers: tuple[str, ...] = ()
    rate: str = "every control tick"
    qos: str = "reliable"

    @property
    def profile(self) -> QoSProfile:
        """The topic's QoS profile (QOS[qos])."""
        return QOS[self.qos]


#: Every topic of the graph (README.md "Topics", docs/contract.md): the one record each, in this order.
GRAPH: tuple[Topic, ...] = (
    Topic("clock", "/clock", "rosgraph_msgs/msg/Clock", "plant", ("trajectory",)),
    Topic("imu", "/pixhawk/imu", "sensor_msgs/msg/Imu", "plant", ("estimator",), "sim.imu_rate"),
    Topic("mocap", "/vicon/omav/pose", "geometry_msgs/msg/PoseStamped", "plant", ("estimator",), "sim.mocap_rate"),
    Topic("actuator_state", "/pixhawk/actuator_state", "tiltrotor_msgs/msg/ActuatorState", "plant",
          ("allocator", "viz")),
    # with the FAST-Hex (vehicle.type fasthex) the regulator publishes it (nodes/regulator.py)
    Topic("actuator_command", "/pixhawk/actuator_command", "tiltrotor_msgs/msg/ActuatorCommand", "allocator",
          ("plant",)),
    Topic("ground_truth", "/sim/ground_truth", "nav_msgs/msg/Odometry", "plant", ("viz",)),
    Topic("ground_truth_accel", "/sim/ground_truth_acceleration", "tiltrotor_msgs/msg/AccelerationEstimate",
          "plant"),
    Topic("imu_bias", "/sim/imu_bias", "sensor_msgs/msg/Imu", "plant"),
    Topic("power", "/sim/power", "tiltrotor_msgs/msg/PowerState", "plant"),
    Topic("plant_status", "/sim/plant_status", "tiltrotor_msgs/msg/PlantStatus", "plant", (),
          "every 10th control tick and the last"),
    Topic("failsafe", "/sim/failsafe", "tiltrotor_msgs/msg/FailsafeEvent", "plant", (), "when the failsafe changes"),
    Topic("scenario", "/sim/scenario", "tiltrotor_msgs/msg/ScenarioEvent", "plant", (),
          "the scenario at the start, each event as it happens"),
    Topic("lockstep", "/sim/lockstep", "tiltrotor_msgs/msg/LockstepTick", "plant", ("estimator",),
          "lockstep only, every control tick"),
    Topic("odometry", "/nuc/odometry", "nav_msgs/msg/Odometry", "estimator", ("controller", "regulator", "viz")),
    Topic("acceleration", "/nuc/acceleration", "tiltrotor_msgs/msg/AccelerationEstimate", "estimator",
          ("controller", "regulator")),
    Topic("estimator_status", "/nuc/estimator_status", "tiltrotor_msgs/msg/EstimatorStatus", "estimator",
          ("controller", "regulator", "viz")),
    Topic("reference", "/nuc/reference", "tiltrotor_msgs/msg/FullStateReference", "trajectory",
          ("controller", "regulator", "viz"), "every /clock (sim.reference_rate)"),
    Topic("jerk_command", "/nuc/jerk_command", "tiltrotor_msgs/msg/BodyJerk", "controller", ("allocator",)),
    Topic("controller_status", "/nuc/controller_status", "tiltrotor_msgs/msg/ControllerStatus", "controller"),
    Topic("allocation_status", "/nuc/allocation_status", "tiltrotor_msgs/msg/AllocationStatus", "allocator"),
    Topic("tf", "/tf", "tf2_msgs/msg/TFMessage", "viz", (), "viz.rate (sim time)"),
    Topic("tf_static", "/tf_static", "tf2_msgs/msg/TFMessage", "viz", (), "once", "static"),
    Topic("viz_vehicle", "/viz/vehicle", "visualization_msgs/msg/MarkerArray", "viz", (), "viz.rate (sim time)"),
    Topic("viz_path", "/viz/path", "visualization_msgs/msg/MarkerArray", "viz", (), "viz.path_rate (sim time)"),
)

#: The records by key and by name
BY_KEY = {t.key: t for t in GRAPH}
BY_NAME = {t.name: t for t in GRAPH}

# Views of GRAPH that the nodes and tools look things up in:
#: topic name by key
TOPICS = {t.key: t.name for t in GRAPH}
#: message type by key (the recorder subscribes to these at once, before their publishers exist, so that no
#: early message is lost to discovery)
TOPIC_TYPES = {t.key: t.type for t in GRAPH}
#: message type by topic name
TOPIC_TYPE = {t.name: t.type for t in GRAPH}
#: the topics only the visualisation node publishes (nodes/viz.py; scripts/run.sh --viz off: none of them)
VIZ_TOPICS = tuple(t.key for t in GRAPH if t.producer == "viz")
#: which nodes subscribe to which topic (besides a recorder). A node's start-up handshake waits for those of
#: them that are among its graph.peers (ReadyGate).
CONSUMERS = {t.key: t.consumers for t in GRAPH if t.consumers}
#: which node publishes which topic: in a composed process (graph/compose.py) a topic whose publisher and a
#: consumer are both inside it is handed on in the process (nodes/base.py LocalBus)
PRODUCERS = {t.key: t.producer for t in GRAPH}


def produced_by(node: str) -> tuple[Topic, ...]:
    """The topics ``node`` publishes."""
    return tuple(t for t in GRAPH if t.producer == node)


def consumed_by(node: str) -> tuple[Topic, ...]:
    """The topics ``node`` subscribes to."""
    return tuple(t for t in GRAPH if node in t.consumers)


def local_topics(nodes) -> frozenset[str]:
    """The topic names that nodes composed into one process hand on to each other in it: published by one of
    ``nodes`` and consumed by another."""
    inside = set(nodes)
    return frozenset(TOPICS[k] for k, p in PRODUCERS.items()
                     if p in inside and any(c in inside for c in CONSUMERS.get(k, ())))


#: The start-up handshake: each node announces its name here once it is ready (see ReadyGate). Transient
#: local, so an announcement made before the plant's subscription matched still reaches it.
READY_TOPIC = "/graph/ready"
READY_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
