"""The type store of the suite's bags: ROS 2 Jazzy's standard types plus terrain_msgs.

terrain_msgs is registered from its .msg and .action texts, read at run time from
where ``resources.msg_definitions_dir()`` finds them (the checkout or an installed
workspace), so a bag embeds exactly the definitions the nodes were built from. An
action contributes its three parts as ``terrain_msgs/action/<Name>_Goal``,
``_Result`` and ``_Feedback`` (the names rosidl gives them), which lets a bag
record the executor's goal and result as messages.
"""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path
from typing import Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.base import TypesysError

from terrain_jump.bags.errors import BagError
from terrain_jump.resources import MSGS_PACKAGE, msg_definitions_dir

_BUILTIN = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
            "int32", "uint32", "int64", "uint64", "string", "wstring", "time", "duration"}
_FIELD = re.compile(r"^(\s*)([A-Za-z][A-Za-z0-9_]*)(\b.*)$")


def _qualify(text: str, package: str) -> str:
    """An action part's text with its package-relative message types made absolute
    (``JumpPlan plan`` -> ``terrain_msgs/JumpPlan plan``): in an .action file they
    resolve to the package's msg/, which rosbags would look up under action/."""
    lines = []
    for line in text.splitlines():
        match = _FIELD.match(line)
        if match and match.group(2) not in _BUILTIN and match.group(2)[0].isupper():
            line = f"{match.group(1)}{package}/{match.group(2)}{match.group(3)}"
        lines.append(line)
    return "\n".join(lines) + "\n"


def terrain_msgs_types(definitions_dir: Path) -> dict[str, Any]:
    """rosbags type definitions of every message and action part of terrain_msgs."""
    types: dict[str, Any] = {}
    msg_dir = definitions_dir / "msg"
    if not msg_dir.is_dir():
        raise BagError(f"no message definitions in {msg_dir}")
    try:
        for path in sorted(msg_dir.glob("*.msg")):
            types.update(get_types_from_msg(path.read_text(), f"{MSGS_PACKAGE}/msg/{path.stem}"))
        for path in sorted((definitions_dir / "action").glob("*.action")):
            parts = re.split(r"^---\s*$", path.read_text(), flags=re.MULTILINE)
            if len(parts) != 3:
                raise BagError(f"{path}: an action has three parts separated by ---, found "
                               f"{len(parts)}")
            for suffix, part in zip(("Goal", "Result", "Feedback"), parts, strict=True):
                types.update(get_types_from_msg(_qualify(part, MSGS_PACKAGE),
                                                f"{MSGS_PACKAGE}/action/{path.stem}_{suffix}"))
    except TypesysError as exc:
        raise BagError(f"cannot parse the definitions in {definitions_dir}: {exc}") from exc
    return types


@lru_cache(maxsize=4)
def _typestore_for(definitions_dir: Path) -> Any:
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(terrain_msgs_types(definitions_dir))
    return store


def bag_typestore(definitions_dir: Path | None = None) -> Any:
    """Jazzy's standard types plus terrain_msgs (cached per definitions directory)."""
    return _typestore_for((definitions_dir or msg_definitions_dir()).resolve())
