"""terrain_jump.topics QoS dictionaries -> rclpy QoSProfile."""

from __future__ import annotations

from collections.abc import Mapping

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

_RELIABILITY = {
    "reliable": ReliabilityPolicy.RELIABLE,
    "best_effort": ReliabilityPolicy.BEST_EFFORT,
}
_DURABILITY = {
    "volatile": DurabilityPolicy.VOLATILE,
    "transient_local": DurabilityPolicy.TRANSIENT_LOCAL,
}
_HISTORY = {"keep_last": HistoryPolicy.KEEP_LAST, "keep_all": HistoryPolicy.KEEP_ALL}


def qos_profile(spec: Mapping[str, object]) -> QoSProfile:
    """Build the QoSProfile a ``terrain_jump.topics`` QoS dictionary describes."""
    unknown = set(spec) - {"reliability", "durability", "history", "depth"}
    if unknown:
        raise ValueError(f"unknown QoS keys {sorted(unknown)} in {dict(spec)}")
    try:
        reliability = _RELIABILITY[str(spec.get("reliability", "reliable"))]
        durability = _DURABILITY[str(spec.get("durability", "volatile"))]
        history = _HISTORY[str(spec.get("history", "keep_last"))]
    except KeyError as exc:
        raise ValueError(f"unknown QoS value {exc.args[0]!r} in {dict(spec)}") from None
    depth = int(spec.get("depth", 10))  # type: ignore[call-overload]
    return QoSProfile(reliability=reliability, durability=durability, history=history, depth=depth)


#: Queue depth of /plan_jump's server and clients. rclpy's default (10) loses
#: requests under a burst at the server, and at a client its own answer: every client
#: of a service reads all its answers and keeps its own by id, so with a keep-last
#: queue of 10 the answers to ten others can push one's own out before it is read.
PLAN_JUMP_QUEUE_DEPTH = 1000


def plan_jump_qos() -> QoSProfile:
    """The QoS of /plan_jump's server and clients (reliable, volatile, a deep queue)."""
    return QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
        history=HistoryPolicy.KEEP_LAST, depth=PLAN_JUMP_QUEUE_DEPTH,
    )
