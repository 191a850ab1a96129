"""Launch profiles: which nodes ``terrain-jump launch PROFILE`` starts.

A profile is plain data (ROS-free). Each node runs as its own process,
``<workspace>/lib/<package>/<executable> --ros-args --params-file
<params_dir>/<params_file> -r __node:=<name>``.

A node's ``extra_params`` (files of params/ with a section per node of the
profile) come after its own file and before ``--params``: a ``sim-*``
profile's driver settings, the same for the executor and the simulated
counterpart. A node with a ``ready_file`` is waited for: the nodes after it
start once it has written that file in the run directory (the simulated drive
answers, so the executor's configure finds it).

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
    extra_params: tuple[str, ...] = ()  # files in params/ applied after params_file
    ready_file: str = ""  # later nodes start once this file is in the run directory


@dataclass(frozen=True)
class Profile:
    """A named set of nodes; ``unavailable`` non-empty means it cannot run yet."""

    name: str
    description: str
    nodes: tuple[NodeSpec, ...]
    unavailable: str = ""
    #: (node, parameter) pairs that ``--params FILE`` must set; non-empty: --params is needed
    required_parameters: tuple[tuple[str, str], ...] = ()


SIM_NODES: tuple[NodeSpec, ...] = (
    NodeSpec("planner_node", "planner_node", "planner_node", "planner_node.yaml"),
    NodeSpec("executor_node", "executor_node", "executor_node", "executor_node.yaml"),
    NodeSpec("observer_node", "observer_node", "observer_node", "observer_node.yaml"),
)

_PLANNER, _EXECUTOR, _OBSERVER = SIM_NODES


def _driver_nodes(counterpart: NodeSpec, driver_file: str) -> tuple[NodeSpec, ...]:
    """Planner, the simulated counterpart (waited for), the executor with the driver, and
    the observer (the counterpart is the rig's camera on /rod_track)."""
    extra = (driver_file,)
    return (
        _PLANNER,
        NodeSpec(counterpart.name, counterpart.package, counterpart.executable,
                 counterpart.params_file, extra, counterpart.ready_file),
        NodeSpec(_EXECUTOR.name, _EXECUTOR.package, _EXECUTOR.executable,
                 _EXECUTOR.params_file, extra),
        _OBSERVER,
    )


COPLEY_DRIVE_SIM = NodeSpec("copley_drive_sim", "executor_node", "copley_drive_sim",
                            "copley_drive_sim.yaml", ready_file="copley_drive_sim.ready")
SIM_CONTROLLER = NodeSpec("joint_trajectory_controller", "executor_node", "sim_controller",
                          "sim_controller.yaml", ready_file="sim_controller.ready")

PROFILES: dict[str, Profile] = {
    "sim": Profile(
        "sim",
        "the suite with the simulated rig (planner, executor with the sim plugin, observer "
        "recording a bag per jump; no hardware)",
        SIM_NODES,
    ),
    "sim-copley-serial": Profile(
        "sim-copley-serial",
        "the copley driver over serial (115200 baud) against a simulated drive on a pty",
        _driver_nodes(COPLEY_DRIVE_SIM, "sim/copley_serial.yaml"),
    ),
    "sim-copley-can": Profile(
        "sim-copley-can",
        "the copley driver over CANopen against a simulated drive on udp_multicast CAN",
        _driver_nodes(COPLEY_DRIVE_SIM, "sim/copley_can.yaml"),
    ),
    "sim-ros2-control": Profile(
        "sim-ros2-control",
        "the ros2_control bridge against a simulated joint_trajectory_controller",
        _driver_nodes(SIM_CONTROLLER, "sim/ros2_control.yaml"),
    ),
    "lab": Profile(
        "lab",
        "the suite driving the lab's hardware: planner, executor with the plugin and its "
        "port or interface from --params FILE (params/lab/*.yaml), observer recording the "
        "lab tracker's /rod_track",
        SIM_NODES,
        required_parameters=(("executor_node", "plugin"),),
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
