"""A node's parameter, as plain data (ROS-free), and the check of a value against it.

A node declares its table of :class:`ParameterSpec` through
:mod:`terrain_jump.ros.node` (which turns each into a ROS ParameterDescriptor, so
rclpy enforces types and ranges); ``terrain-jump launch`` checks the overrides of
``--params FILE`` against the same table with :meth:`ParameterSpec.check_value`
before any node starts, so a value the node would refuse
(``default_nodes_per_phase: "11"``) is refused by the launcher too, with the same
reason, instead of being ignored. The tables themselves are in
:mod:`terrain_jump.ros.parameters` (ROS-free too; their ranges come from the
planning layer, which this layer may not import).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from terrain_jump.errors import TerrainJumpError

ParameterDefault = bool | int | float | str


class ParameterSpecError(TerrainJumpError, ValueError):
    """A node's parameter table is inconsistent (a programming error, found at import)."""


@dataclass(frozen=True)
class ParameterSpec:
    """One declared parameter of a node.

    The ROS type follows the default's Python type (bool, int, float, str), as
    rclpy infers it; a range must match that type and contain the default.
    Descriptions start with the unit in brackets when there is one (``[s] ...``).
    """

    name: str
    default: ParameterDefault
    description: str
    read_only: bool = False
    int_range: tuple[int, int] | None = None
    float_range: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        where = f"parameter {self.name!r}"
        if not self.name or not self.description.strip():
            raise ParameterSpecError(f"{where}: a parameter needs a name and a description")
        if not isinstance(self.default, (bool, int, float, str)):
            raise ParameterSpecError(
                f"{where}: default {self.default!r} is a {type(self.default).__name__}; "
                f"expected bool, int, float or str"
            )
        if self.int_range is not None and self.float_range is not None:
            raise ParameterSpecError(f"{where}: give an integer or a float range, not both")
        if self.int_range is not None:
            self._check_range(self.int_range, int, "an integer range")
        if self.float_range is not None:
            self._check_range(self.float_range, float, "a float range")

    def _check_range(self, bounds: tuple[Any, Any], kind: type, label: str) -> None:
        where = f"parameter {self.name!r}"
        # bool is an int in Python, but a ROS bool has no range.
        if type(self.default) is not kind:
            raise ParameterSpecError(
                f"{where}: {label} needs a default of type {kind.__name__}, got "
                f"{self.default!r}"
            )
        low, high = bounds
        if not low <= high:
            raise ParameterSpecError(f"{where}: empty range [{low}, {high}]")
        if not low <= self.default <= high:
            raise ParameterSpecError(
                f"{where}: default {self.default!r} is outside its range [{low}, {high}]"
            )

    @property
    def type_name(self) -> str:
        """The ROS type in words: ``bool``, ``integer``, ``double`` or ``string``."""
        if isinstance(self.default, bool):  # before int: bool is an int subclass
            return "bool"
        if isinstance(self.default, int):
            return "integer"
        if isinstance(self.default, float):
            return "double"
        return "string"

    def check_value(self, value: object) -> str:
        """Why ``value`` (as YAML loads it) is refused for this parameter, or "".

        The rules are rclpy's: the type must be the declared one (YAML ``"11"`` is a
        string, ``31.0`` a double, ``2`` an integer, which a double parameter refuses
        too), and a value must lie in the declared range.
        """
        kind = self.type_name
        ok = {
            "bool": isinstance(value, bool),
            "integer": isinstance(value, int) and not isinstance(value, bool),
            "double": isinstance(value, float),
            "string": isinstance(value, str),
        }[kind]
        if not ok:
            return (
                f"{self.name} must be of type {kind} (as the node declares it), got "
                f"{value!r} ({_yaml_type(value)})"
            )
        if self.int_range is not None:
            low_i, high_i = self.int_range
            if not low_i <= int(value) <= high_i:  # type: ignore[call-overload]
                return f"{self.name} must be in [{low_i}, {high_i}], got {value!r}"
        if self.float_range is not None:
            low, high = self.float_range
            number = float(value)  # type: ignore[arg-type]
            if not (math.isfinite(number) and low <= number <= high):
                return f"{self.name} must be in [{low:g}, {high:g}], got {value!r}"
        return ""


def _yaml_type(value: object) -> str:
    """How the type of a loaded YAML value reads in ROS words."""
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "double"
    if isinstance(value, str):
        return "string"
    return type(value).__name__


def check_parameter_table(specs: Iterable[ParameterSpec]) -> tuple[ParameterSpec, ...]:
    """The table as a tuple; ParameterSpecError when a name appears twice."""
    table = tuple(specs)
    seen: set[str] = set()
    for spec in table:
        if spec.name in seen:
            raise ParameterSpecError(f"parameter {spec.name!r} appears twice in the table")
        seen.add(spec.name)
    return table
