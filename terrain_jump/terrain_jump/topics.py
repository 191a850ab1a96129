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

#: Camera frames for the observer's built-in tracker (the sim rig's rendered frames,
#: or a lab camera driver's): a second of frames at 1000 frames/s may queue.
CAMERA_IMAGE_TOPIC = "/camera/image_raw"
CAMERA_IMAGE_TYPE = "sensor_msgs/msg/Image"
CAMERA_IMAGE_QOS = MappingProxyType(
    {"reliability": "reliable", "durability": "volatile", "history": "keep_last", "depth": 1000}
)

#: The action's goal status (rclpy's action status QoS: latched, depth 1); the
#: observer follows the executor's goals on it.
EXECUTE_JUMP_STATUS_TOPIC = "/execute_jump/_action/status"
EXECUTE_JUMP_STATUS_TYPE = "action_msgs/msg/GoalStatusArray"
EXECUTE_JUMP_STATUS_QOS = LATCHED_QOS

#: The executor's result of each jump, as a bag records it (the observer fetches it
#: from the action's get_result service; nothing publishes it live).
EXECUTE_JUMP_RESULT_TOPIC = "/execute_jump/result"
EXECUTE_JUMP_RESULT_TYPE = "terrain_msgs/action/ExecuteJump_Result"
EXECUTE_JUMP_RESULT_QOS = EVENT_QOS

#: The path of each bag the observer finished (std_msgs/String; the bag's name holds
#: the plan id, bags.naming).
JUMP_BAG_TOPIC = "/jump_bag"
JUMP_BAG_TYPE = "std_msgs/msg/String"
JUMP_BAG_QOS = EVENT_QOS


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
    Endpoint(CAMERA_IMAGE_TOPIC, CAMERA_IMAGE_TYPE, "topic", CAMERA_IMAGE_QOS),
    Endpoint(EXECUTE_JUMP_STATUS_TOPIC, EXECUTE_JUMP_STATUS_TYPE, "topic",
             EXECUTE_JUMP_STATUS_QOS),
    Endpoint(EXECUTE_JUMP_RESULT_TOPIC, EXECUTE_JUMP_RESULT_TYPE, "topic",
             EXECUTE_JUMP_RESULT_QOS),
    Endpoint(JUMP_BAG_TOPIC, JUMP_BAG_TYPE, "topic", JUMP_BAG_QOS),
)

#: Topics that a jump's bag records.
RECORDED_TOPICS: tuple[str, ...] = (
    JUMP_PLAN_TOPIC,
    ACTUATOR_STATE_TOPIC,
    ROD_TRACK_TOPIC,
    APEX_TOPIC,
)

#: What the observer records besides: the goal status and the executor's result
#: (and CAMERA_IMAGE_TOPIC when it tracks frames).
OBSERVER_EXTRA_TOPICS: tuple[str, ...] = (EXECUTE_JUMP_STATUS_TOPIC, EXECUTE_JUMP_RESULT_TOPIC)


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
