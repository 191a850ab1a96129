"""Every ROS name the suite uses (topics, services, actions), with its type and
QoS, as plain data. ROS-free: the nodes turn the QoS dictionaries into
``rclpy.qos.QoSProfile`` objects, and offline tools (bags, analysis) use the
same names, so the two cannot drift.

QoS dictionaries use the words of ``ros2 topic info --verbose`` and rosbag2's
``offered_qos_profiles``: ``reliability`` is ``"reliable"`` or
``"best_effort"``, ``durability`` is ``"volatile"`` or ``"transient_local"``,
``history`` is ``"keep_last"`` (with ``depth``) or ``"keep_all"``.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal

Kind = Literal["topic", "service", "action"]

#: Latched data: the latest value only, delivered to late subscribers
#: (use it on the publisher AND the subscriber).
LATCHED_QOS = MappingProxyType(
    {
        "reliability": "reliable",
        "durability": "transient_local",
        "history": "keep_last",
        "depth": 1,
    }
)

#: Events that must all arrive (apex observations): a small reliable queue.
EVENT_QOS = MappingProxyType(
    {"reliability": "reliable", "durability": "volatile", "history": "keep_last", "depth": 10}
)

#: Batched samples recorded at the amplifier / camera rate: reliable, with a
#: queue deep enough to ride out a slow subscriber (a recorder) for a second
#: at the batch rates used (about 50 batches per second).
STREAM_QOS = MappingProxyType(
    {"reliability": "reliable", "durability": "volatile", "history": "keep_last", "depth": 100}
)

# --- planner ---------------------------------------------------------------
PLAN_JUMP_SERVICE = "/plan_jump"
PLAN_JUMP_SERVICE_TYPE = "terrain_msgs/srv/PlanJump"

JUMP_PLAN_TOPIC = "/jump_plan"  # the latest successful plan, latched
JUMP_PLAN_TYPE = "terrain_msgs/msg/JumpPlan"
JUMP_PLAN_QOS = LATCHED_QOS

# --- executor --------------------------------------------------------------
EXECUTE_JUMP_ACTION = "/execute_jump"
EXECUTE_JUMP_ACTION_TYPE = "terrain_msgs/action/ExecuteJump"

ACTUATOR_STATE_TOPIC = "/actuator_state"
ACTUATOR_STATE_TYPE = "terrain_msgs/msg/ActuatorStateBatch"
ACTUATOR_STATE_QOS = STREAM_QOS

# --- camera / observer -----------------------------------------------------
ROD_TRACK_TOPIC = "/rod_track"
ROD_TRACK_TYPE = "terrain_msgs/msg/RodTrackBatch"
ROD_TRACK_QOS = STREAM_QOS

APEX_TOPIC = "/apex"
APEX_TYPE = "terrain_msgs/msg/ApexObservation"
APEX_QOS = EVENT_QOS


@dataclass(frozen=True)
class Endpoint:
    """One named ROS endpoint of the suite."""

    name: str
    type: str
    kind: Kind
    qos: MappingProxyType | None = None  # topics only


ENDPOINTS: tuple[Endpoint, ...] = (
    Endpoint(PLAN_JUMP_SERVICE, PLAN_JUMP_SERVICE_TYPE, "service"),
    Endpoint(JUMP_PLAN_TOPIC, JUMP_PLAN_TYPE, "topic", JUMP_PLAN_QOS),
    Endpoint(EXECUTE_JUMP_ACTION, EXECUTE_JUMP_ACTION_TYPE, "action"),
    Endpoint(ACTUATOR_STATE_TOPIC, ACTUATOR_STATE_TYPE, "topic", ACTUATOR_STATE_QOS),
    Endpoint(ROD_TRACK_TOPIC, ROD_TRACK_TYPE, "topic", ROD_TRACK_QOS),
    Endpoint(APEX_TOPIC, APEX_TYPE, "topic", APEX_QOS),
)

#: Topics that a jump's bag records.
RECORDED_TOPICS: tuple[str, ...] = (
    JUMP_PLAN_TOPIC,
    ACTUATOR_STATE_TOPIC,
    ROD_TRACK_TOPIC,
    APEX_TOPIC,
)


def endpoint(name: str) -> Endpoint:
    """The endpoint called ``name``; KeyError naming the known ones otherwise."""
    for ep in ENDPOINTS:
        if ep.name == name:
            return ep
    known = ", ".join(ep.name for ep in ENDPOINTS)
    raise KeyError(f"no endpoint named {name!r}; known: {known}")


def qos_for(topic: str) -> dict[str, object]:
    """The QoS dictionary of a topic (a copy)."""
    ep = endpoint(topic)
    if ep.qos is None:
        raise KeyError(f"{topic!r} is a {ep.kind}, which has no topic QoS here")
    return dict(ep.qos)
