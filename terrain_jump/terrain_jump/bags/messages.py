"""Messages built and serialized without ROS (rosbags' CDR), for tests and offline tools.

The recorder itself never converts: it writes the CDR bytes it received. These
helpers make those bytes from the core's dataclasses (``Plan``,
``ApexObservation``, a track, a frame) so that bags can be written, and checked,
where no node runs. Fields a caller leaves out take ROS's defaults (0, "", empty).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rosbags.typesys.base import Nodetype

from terrain_jump import topics
from terrain_jump.bags.errors import BagError
from terrain_jump.bags.types import bag_typestore
from terrain_jump.observation.apex import ApexObservation
from terrain_jump.plan import Plan

_DTYPES = {"bool": np.bool_, "byte": np.uint8, "char": np.uint8, "int8": np.int8,
           "uint8": np.uint8, "int16": np.int16, "uint16": np.uint16, "int32": np.int32,
           "uint32": np.uint32, "int64": np.int64, "uint64": np.uint64, "float32": np.float32,
           "float64": np.float64}
_UNIT_SUFFIXES = ("_s", "_m", "_n")
IMAGE_TYPE = "sensor_msgs/msg/Image"


def _value(store: Any, desc: tuple[Any, Any], given: Any) -> Any:
    kind, detail = desc
    if kind == Nodetype.BASE:
        name = detail[0]
        if name == "string":
            return "" if given is None else str(given)
        return _DTYPES[name](0 if given is None else given).item()
    if kind == Nodetype.NAME:
        return build_message(detail, given or {}, typestore=store)
    sub, length = detail
    if sub[0] == Nodetype.BASE and sub[1][0] in _DTYPES:
        array: NDArray[Any] = np.asarray([] if given is None else given, dtype=_DTYPES[sub[1][0]])
        if kind == Nodetype.ARRAY and given is None:
            array = np.zeros(length, dtype=_DTYPES[sub[1][0]])
        return array
    return [_value(store, sub, item) for item in (given or [])]


def build_message(msgtype: str, fields: Mapping[str, Any] | Any = (), *,
                  typestore: Any | None = None) -> Any:
    """A rosbags message object of ``msgtype``; ``fields`` by name (a mapping, or a
    message object already), missing ones defaulted. Unknown names are an error."""
    store = typestore or bag_typestore()
    if not isinstance(fields, Mapping):
        return fields
    if msgtype not in store.fielddefs:
        raise BagError(f"unknown message type {msgtype!r}")
    _, fielddefs = store.fielddefs[msgtype]
    names = {name for name, _ in fielddefs}
    unknown = sorted(set(fields) - names)
    if unknown:
        raise BagError(f"{msgtype} has no field {', '.join(unknown)} (fields: "
                       f"{', '.join(sorted(names))})")
    values = {name: _value(store, desc, fields.get(name)) for name, desc in fielddefs}
    return store.types[msgtype](**values)


def serialize(msgtype: str, fields: Mapping[str, Any] | Any = (), *,
              typestore: Any | None = None) -> bytes:
    """CDR bytes of a message (``build_message`` then rosbags' serializer)."""
    store = typestore or bag_typestore()
    return bytes(store.serialize_cdr(build_message(msgtype, fields, typestore=store), msgtype))


def deserialize(msgtype: str, data: bytes, *, typestore: Any | None = None) -> Any:
    """A message object from CDR bytes."""
    return (typestore or bag_typestore()).deserialize_cdr(data, msgtype)


def stamp(time_ns: int) -> dict[str, int]:
    """A ``builtin_interfaces/Time`` as fields."""
    return {"sec": time_ns // 1_000_000_000, "nanosec": time_ns % 1_000_000_000}


def plan_cdr(plan: Plan, *, typestore: Any | None = None) -> bytes:
    """A ``Plan`` as a ``JumpPlan`` (field names without their unit suffixes)."""
    store = typestore or bag_typestore()
    names = {name for name, _ in store.fielddefs[topics.JUMP_PLAN_TYPE][1]}
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(plan):
        name = f.name
        if name not in names:
            name = next((name[: -len(s)] for s in _UNIT_SUFFIXES
                         if name.endswith(s) and name[: -len(s)] in names), name)
        if name in names:
            fields[name] = getattr(plan, f.name)
    fields["stamp"] = stamp(int(round(plan.stamp_unix_s * 1e9)))
    return serialize(topics.JUMP_PLAN_TYPE, fields, typestore=store)


def plan_from_message(message: Any) -> Plan:
    """A decoded ``JumpPlan`` (from a bag) as a core ``Plan``: the inverse of
    :func:`plan_cdr` (fields matched by name, with or without their unit suffix).
    Raises BagError when a field a plan needs is missing."""
    values: dict[str, Any] = {}
    for f in dataclasses.fields(Plan):
        name = f.name
        if not hasattr(message, name):
            name = next((name[: -len(s)] for s in _UNIT_SUFFIXES
                         if name.endswith(s) and hasattr(message, name[: -len(s)])), name)
        if f.name == "stamp_unix_s":
            stamp_msg = getattr(message, "stamp", None)
            values[f.name] = (0.0 if stamp_msg is None
                              else stamp_msg.sec + stamp_msg.nanosec * 1e-9)
            continue
        if not hasattr(message, name):
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise BagError(f"a JumpPlan message without the field {name!r}")
            continue
        value = getattr(message, name)
        if isinstance(value, np.ndarray):
            value = value.tolist()
        elif isinstance(value, list):
            value = [v.item() if isinstance(v, np.generic) else v for v in value]
        values[f.name] = value
    return Plan(**values)


def apex_cdr(observation: ApexObservation, *, stamp_ns: int, target_apex_height_m: float = 0.0,
             typestore: Any | None = None) -> bytes:
    """An ``ApexObservation`` as its message."""
    return serialize(topics.APEX_TYPE, {
        "stamp": stamp(stamp_ns), "plan_id": observation.plan_id,
        "apex_height": observation.apex_height_m, "apex_time": observation.apex_time_s,
        "target_apex_height": target_apex_height_m,
        "fit_rms_residual": observation.fit_rms_residual_m,
        "samples_used": observation.samples_used}, typestore=typestore)


def rod_track_cdr(plan_id: str, stamp_ns: int, time_s: Sequence[float] | NDArray[np.float64],
                  rod_height_m: Sequence[float] | NDArray[np.float64], *,
                  typestore: Any | None = None) -> bytes:
    """A batch of camera samples as a ``RodTrackBatch``."""
    return serialize(topics.ROD_TRACK_TYPE, {
        "stamp": stamp(stamp_ns), "plan_id": plan_id, "time": time_s,
        "rod_height": rod_height_m}, typestore=typestore)


def image_cdr(frame: NDArray[np.uint8], stamp_ns: int, *, frame_id: str = "camera",
              typestore: Any | None = None) -> bytes:
    """A mono8 (rows x columns) or rgb8 (rows x columns x 3) frame as a ``sensor_msgs/Image``."""
    if frame.dtype != np.uint8 or frame.ndim not in (2, 3) or (
            frame.ndim == 3 and frame.shape[2] != 3):
        raise BagError(f"a frame is uint8 rows x columns (x 3), got {frame.dtype} "
                       f"{frame.shape}")
    encoding = "mono8" if frame.ndim == 2 else "rgb8"
    rows, cols = frame.shape[:2]
    return serialize(IMAGE_TYPE, {
        "header": {"stamp": stamp(stamp_ns), "frame_id": frame_id}, "height": rows,
        "width": cols, "encoding": encoding, "is_bigendian": 0,
        "step": cols * (1 if frame.ndim == 2 else 3),
        "data": np.ascontiguousarray(frame).reshape(-1)}, typestore=typestore)
