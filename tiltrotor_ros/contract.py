"""For a node of your own in the OMAV graph (scripts/run.sh --node ROLE=COMMAND; docs/contract.md): the start-up
announcement and the graph's names, for a Python node built on rclpy.

    import rclpy
    from tiltrotor_ros.contract import announce_when_ready

    rclpy.init(args=sys.argv)
    node = rclpy.create_node("my_controller")          # renamed to its role by the graph (-r __node:=controller)
    ... create the publishers and subscriptions of the role (contract.TOPICS) ...
    announce_when_ready(node)
    rclpy.spin(node)

A node in another language does what :func:`announce_when_ready` does (docs/contract.md "Ready"): it reads the
string parameter graph.await_topic_readers ("node@/topic,..."), waits until, for each entry, that node has a
subscription on the topic and every subscription on a topic it publishes is matched by its publisher, and then
publishes its node name (std_msgs/String) on /graph/ready, reliable and transient local, depth 1, again every
0.5 s.
"""

from __future__ import annotations

from tiltrotor_ros.nodes.topics import READY_QOS, READY_TOPIC, RELIABLE, produced_by

__all__ = ["announce_when_ready", "problems", "MUST", "optional", "READY_TOPIC", "READY_QOS", "RELIABLE",
           "PARAMETER"]

#: the parameter that lists the readers a node waits for before it announces itself
PARAMETER = "graph.await_topic_readers"


def announce_when_ready(node):
    """Announce ``node`` on /graph/ready once each reader of graph.await_topic_readers (the graph gives it; empty
    when the node runs alone) has a subscription on its topic, matched by the node's publisher. Polled by a
    steady timer of the node; returns the gate (``.ready`` says whether it has announced)."""
    from tiltrotor_ros.nodes.handshake import ReadyGate

    if not node.has_parameter(PARAMETER):
        node.declare_parameter(PARAMETER, "")
    return ReadyGate(node, "", peers="", topic_readers=node.get_parameter(PARAMETER).value)


def problems(observer, name: str, role: str, published: bool = False) -> list[str]:
    """What node ``name``, seen from node ``observer``, does against the contract of ``role``: a topic of the
    graph it publishes that is another role's, one it publishes or takes with a type that is not the graph's, and
    (``published``: once it has announced itself) a topic the role must publish that it has no publisher on or
    one the role takes that it has no subscription on. One line each; empty: none."""
    from tiltrotor_ros.nodes.topics import GRAPH

    out = []
    for t in GRAPH:
        pubs = [i for i in observer.get_publishers_info_by_topic(t.name) if i.node_name == name]
        subs = [i for i in observer.get_subscriptions_info_by_topic(t.name) if i.node_name == name]
        if pubs and t.producer != role:
            out.append(f"publishes {t.name}, which the {t.producer} publishes (a node in the role of the {role} "
                       "publishes only that role's topics)")
        for i in pubs + subs:
            if i.topic_type != t.type:
                how = "publishes" if i in pubs else "subscribes to"
                out.append(f"{how} {t.name} as {i.topic_type}; the graph's type of it is {t.type}")
        if published and t.producer == role and t.key in MUST[role] and not pubs:
            out.append(f"has no publisher on {t.name} ({t.type}), which the {role} must publish")
        if published and role in t.consumers and not subs:
            out.append(f"has no subscription on {t.name} ({t.type}), which the {role} takes (the {t.producer} waits "
                       "for it before it announces itself)")
    return out


#: what a node in each role must publish, every tick it is asked (keys of nodes/topics.py TOPICS; the last one is
#: its answer to the tick); the role's other topics it may leave out
MUST = {"estimator": ("odometry", "acceleration", "estimator_status"), "controller": ("jerk_command",),
        "allocator": ("actuator_command",), "trajectory": ("reference",)}


def optional(role: str) -> tuple[str, ...]:
    """The keys of the topics a node in ``role`` may leave out."""
    return tuple(t.key for t in produced_by(role) if t.key not in MUST[role])
