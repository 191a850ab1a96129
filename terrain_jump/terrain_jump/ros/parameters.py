"""The suite's nodes' parameter tables, as ROS-free data (nothing here imports rclpy).

The planner node declares :data:`PLANNER_PARAMETERS` (through
:mod:`terrain_jump.ros.node`), and ``terrain-jump launch`` / ``demo`` check
``--params`` overrides against :data:`NODE_PARAMETERS` before any node starts
(:func:`terrain_jump.suite.launcher.resolve_nodes`). Ranges and defaults come
from :mod:`terrain_jump.planning.request`, their one source.
"""

from __future__ import annotations

from terrain_jump.parameter_spec import ParameterSpec, check_parameter_table
from terrain_jump.planning.request import (
    DEFAULT_NODES_PER_PHASE,
    DEFAULT_TIME_LIMIT_S,
    MAX_TIME_LIMIT_RANGE_S,
    MAX_TIME_LIMIT_S,
    NODES_PER_PHASE_RANGE,
    TIME_LIMIT_RANGE_S,
)

#: The planner node's parameters (planner_node/planner_node/planner_node.py declares
#: them; params/planner_node.yaml documents them). Ranges are enforced by rclpy.
PLANNER_PARAMETERS: tuple[ParameterSpec, ...] = check_parameter_table((
    ParameterSpec(
        "params_dir",
        "",
        "Directory with robot.yaml and terrains/*.yaml; empty: the repository's "
        "params/ (terrain_jump.params.default_params_dir()).",
        read_only=True,
    ),
    ParameterSpec(
        "default_terrain",
        "poppy_seeds",
        "Terrain profile (file name in <params_dir>/terrains/ without .yaml) used "
        "when a request leaves `terrain` empty.",
    ),
    ParameterSpec(
        "default_nodes_per_phase",
        DEFAULT_NODES_PER_PHASE,
        "[-] Collocation nodes per phase when a request leaves nodes_per_phase 0 "
        "(the paper uses 31).",
        int_range=NODES_PER_PHASE_RANGE,
    ),
    ParameterSpec(
        "default_time_limit_s",
        DEFAULT_TIME_LIMIT_S,
        "[s] IPOPT wall-clock limit per solve when a request leaves time_limit 0.",
        float_range=TIME_LIMIT_RANGE_S,
    ),
    ParameterSpec(
        "max_time_limit_s",
        MAX_TIME_LIMIT_S,
        "[s] Highest time_limit a request may ask for (the planner solves one request "
        "at a time: one client must not hold it for long); a request above is refused.",
        float_range=MAX_TIME_LIMIT_RANGE_S,
    ),
    ParameterSpec(
        "cache_dir",
        "",
        "Solution cache directory (warm starts); empty: ~/.cache/terrain_jump.",
        read_only=True,
    ),
    ParameterSpec(
        "prefill_cache",
        False,
        "true: fill the solution cache in a background thread at start-up; "
        "requests are served between its solves.",
        read_only=True,
    ),
))

#: Parameter tables by executable (``NodeSpec.executable`` of the profiles).
NODE_PARAMETERS: dict[str, tuple[ParameterSpec, ...]] = {
    "planner_node": PLANNER_PARAMETERS,
}
