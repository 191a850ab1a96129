"""The terrain_jump suite for ``ros2 launch`` (labs with ROS 2 Jazzy from apt).

    ros2 launch planner_node suite.launch.py
    ros2 launch planner_node suite.launch.py params_file:=/path/to/overrides.yaml

Equivalent to ``terrain-jump launch sim``: the same nodes, names and parameter
files (installed with each package under share/<package>/params/), and the
whole launch stops when any node exits. ``params_file`` is applied after each
node's own file, like ``terrain-jump launch --params FILE``: a ROS parameter
file with a section per node name (or ``/**``) holding only what it changes.

Keep the node list in step with terrain_jump/terrain_jump/launch_profiles.py
(profile ``sim``); tests/test_launcher.py checks that they agree.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction, Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

# (package, executable, node name, params file in share/<package>/params/)
SUITE_NODES = [
    ("planner_node", "planner_node", "planner_node", "planner_node.yaml"),
]


def _nodes(context, *args, **kwargs):
    overrides = LaunchConfiguration("params_file").perform(context).strip()
    if overrides and not os.path.isfile(overrides):
        raise RuntimeError(f"params_file {overrides!r} does not exist")
    actions = []
    for package, executable, name, params in SUITE_NODES:
        files = [os.path.join(get_package_share_directory(package), "params", params)]
        if overrides:
            files.append(overrides)
        actions.append(
            Node(
                package=package,
                executable=executable,
                name=name,
                parameters=files,
                output="screen",
                emulate_tty=True,
                on_exit=[Shutdown(reason=f"{name} exited")],
            )
        )
    return actions


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "params_file",
                default_value="",
                description="Extra ROS parameter file applied after the nodes' own "
                "(sections per node name); empty: none.",
            ),
            OpaqueFunction(function=_nodes),
        ]
    )
