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
