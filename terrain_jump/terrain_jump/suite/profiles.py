"""Launch profiles: which nodes ``terrain-jump launch PROFILE`` starts.

A profile is plain data (ROS-free). Each node runs as its own process,
``<workspace>/lib/<package>/<executable> --ros-args --params-file
<params_dir>/<params_file> -r __node:=<name>``.

Later issues add their nodes to ``SIM_NODES``; ``ros2 launch terrain_bringup
suite.launch.py`` reads these profiles when it runs, so it starts the same
nodes with no list of its own. A node's package must also be an
``exec_depend`` of terrain_bringup/package.xml (tests/test_bringup.py checks).
"""

from __future__ import annotations

from dataclasses import dataclass

from terrain_jump.errors import TerrainJumpError


class ProfileError(TerrainJumpError, ValueError):
    """Unknown or unavailable profile; the message says which and why."""


@dataclass(frozen=True)
class NodeSpec:
    """One node of a profile."""

    name: str  # ROS node name (-r __node:=name), also its section in params files
    package: str  # ament package that installs the executable
    executable: str  # console script in <prefix>/lib/<package>/
    params_file: str  # file name in params/ (also installed in share/<package>/params/)


@dataclass(frozen=True)
class Profile:
    """A named set of nodes; ``unavailable`` non-empty means it cannot run yet."""

    name: str
    description: str
    nodes: tuple[NodeSpec, ...]
    unavailable: str = ""


SIM_NODES: tuple[NodeSpec, ...] = (
    NodeSpec("planner_node", "planner_node", "planner_node", "planner_node.yaml"),
    NodeSpec("executor_node", "executor_node", "executor_node", "executor_node.yaml"),
    NodeSpec("observer_node", "observer_node", "observer_node", "observer_node.yaml"),
)

PROFILES: dict[str, Profile] = {
    "sim": Profile(
        "sim",
        "the suite with the simulated rig (planner, executor with the sim plugin, observer "
        "recording a bag per jump; no hardware)",
        SIM_NODES,
    ),
    "lab": Profile(
        "lab",
        "the suite driving the real Copley amplifier",
        (),
        unavailable="the lab profile needs the copley hardware plugin, not yet available",
    ),
}

DEFAULT_PROFILE = "sim"


def get_profile(name: str) -> Profile:
    """The profile called ``name``, ready to run; ProfileError otherwise."""
    profile = PROFILES.get(name)
    if profile is None:
        known = ", ".join(sorted(PROFILES))
        raise ProfileError(f"unknown profile {name!r}; known profiles: {known}")
    if profile.unavailable:
        raise ProfileError(profile.unavailable)
    return profile


def describe_profiles() -> str:
    """One line per profile, for --help."""
    lines = []
    for p in PROFILES.values():
        nodes = ", ".join(n.name for n in p.nodes) or "-"
        state = f" [{p.unavailable}]" if p.unavailable else f" (nodes: {nodes})"
        default = " (default)" if p.name == DEFAULT_PROFILE else ""
        lines.append(f"  {p.name}{default}: {p.description}{state}")
    return "\n".join(lines)
