"""Names of jump bags: they sort by time and say which jump they hold.

``<UTC time>_<plan id>_<terrain>_<target>``, e.g.
``20261216T203813.123456Z_plan-3f2a_poppy_seeds_50.0mm``: the time first, fixed
width, so ``ls`` and ``sorted()`` list bags in the order they were recorded; the
other parts with every character outside ``[A-Za-z0-9.-]`` replaced by ``-``
(``_`` separates the parts, so it may not appear inside one) and cut to a length
a file system takes.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from datetime import UTC, datetime

from terrain_jump.bags.errors import BagError

_UNSAFE = re.compile(r"[^A-Za-z0-9.-]+")
_TIME_FORMAT = "%Y%m%dT%H%M%S.%fZ"
_NAME = re.compile(r"^(\d{8}T\d{6}\.\d{6}Z)_([^_]+)_([^_]+)_(\d+(?:\.\d+)?)mm$")
MAX_PART_CHARS = 64


def _safe(text: str, what: str) -> str:
    cleaned = _UNSAFE.sub("-", text).strip("-")[:MAX_PART_CHARS]
    if not cleaned:
        raise BagError(f"the {what} {text!r} leaves nothing usable in a bag name")
    return cleaned


@dataclass(frozen=True)
class BagName:
    """The parts of a jump bag's name."""

    start_time: datetime
    plan_id: str
    terrain: str
    target_apex_height_m: float

    def __str__(self) -> str:
        stamp = self.start_time.astimezone(UTC).strftime(_TIME_FORMAT)
        target_mm = self.target_apex_height_m * 1e3
        if not (target_mm >= 0.0 and target_mm < 1e6):
            raise BagError(f"target apex height {self.target_apex_height_m!r} m is not a "
                           "height for a bag name")
        return (f"{stamp}_{_safe(self.plan_id, 'plan id')}_{_safe(self.terrain, 'terrain')}_"
                f"{target_mm:.1f}mm")


def bag_name(start_time_ns: int, plan_id: str, terrain: str,
             target_apex_height_m: float) -> str:
    """The directory name of a jump's bag (see the module)."""
    start = datetime.fromtimestamp(start_time_ns / 1e9, tz=UTC)
    return str(BagName(start, plan_id, terrain, target_apex_height_m))


def parse_bag_name(name: str) -> BagName:
    """The parts of a name made by ``bag_name`` (ids and terrains as cleaned there)."""
    match = _NAME.match(name)
    if match is None:
        raise BagError(f"{name!r} is not a jump bag name (<time>_<plan>_<terrain>_<mm>mm)")
    start = datetime.strptime(match.group(1), _TIME_FORMAT).replace(tzinfo=UTC)
    return BagName(start, match.group(2), match.group(3), float(match.group(4)) / 1e3)


def bag_name_matches_plan(path: str, plan_id: str) -> bool:
    """True when the bag at ``path`` (its last component) was named for ``plan_id``."""
    name = path.rstrip("/").rsplit("/", 1)[-1]
    try:
        parsed = parse_bag_name(name)
        return bool(plan_id) and parsed.plan_id == _safe(plan_id, "plan id")
    except BagError:
        return False
