"""The terrain_jump suite for ``ros2 launch`` (labs with ROS 2 Jazzy from apt).

    ros2 launch terrain_bringup suite.launch.py
    ros2 launch terrain_bringup suite.launch.py profile:=sim params_file:=/path/to/overrides.yaml

Equivalent to ``terrain-jump launch PROFILE [--params FILE]``: the node list is
the launcher's own profile (``terrain_jump.suite.profiles``, imported when the
launch file runs, so there is no second list to keep in step), each node gets
its parameter file from share/terrain_bringup/params/ (installed from the
repository's params/), and the whole launch stops when any node exits.
``params_file`` is applied after each node's own file, like ``--params``: a
ROS parameter file with a section per node name (or ``/**``) holding only
what it changes; it is checked as the launcher checks it. A profile that
cannot run yet (``lab``) is refused with the launcher's message.

The nodes find robot.yaml and terrains/ through
``terrain_jump.resources.default_params_dir()``: the source checkout when
the core runs from one, else this package's installed params/.
"""

import os
import sys
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction, Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

PACKAGE = "terrain_bringup"


def _core():
    """The launcher's profiles and checks; a clear error when the core is missing."""
    try:
        from terrain_jump.suite import launcher, profiles
    except ImportError as exc:
        raise RuntimeError(
            f"{PACKAGE} suite.launch.py needs the terrain_jump core library in the Python "
            f"that runs ros2 launch ({sys.executable}): {exc}. Install it from the "
            "repository with `pip install -e terrain_jump` (see its README)."
        ) from exc
    return launcher, profiles


def _nodes(context, *args, **kwargs):
    launcher, profiles = _core()
    # ProfileError / LaunchError carry the launcher's own messages; launch
    # prints them and exits non-zero before any node starts.
    profile = profiles.get_profile(LaunchConfiguration("profile").perform(context).strip())
    names = [spec.name for spec in profile.nodes]
    overrides = LaunchConfiguration("params_file").perform(context).strip()
    if overrides:
        overrides = os.path.abspath(os.path.expanduser(overrides))
        launcher.check_params_file(Path(overrides), names)

    params_dir = Path(get_package_share_directory(PACKAGE)) / "params"
    # Colour codes only for a terminal: a log file or a pipe gets plain text.
    tty = sys.stdout.isatty()
    actions = []
    for spec in profile.nodes:
        own = params_dir / spec.params_file
        if not own.is_file():
            raise RuntimeError(
                f"{PACKAGE} installs no {spec.params_file} for node {spec.name} ({own}): "
                "rebuild the workspace (colcon build)"
            )
        files = [str(own)] + ([overrides] if overrides else [])
        actions.append(
            Node(
                package=spec.package,
                executable=spec.executable,
                name=spec.name,
                parameters=files,
                output="screen",
                emulate_tty=tty,
                on_exit=[Shutdown(reason=f"{spec.name} exited")],
            )
        )
    return actions


def generate_launch_description():
    _, profiles = _core()
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "profile",
                default_value=profiles.DEFAULT_PROFILE,
                choices=list(profiles.PROFILES),
                description="Launch profile of terrain_jump.suite.profiles (as for "
                "`terrain-jump launch PROFILE`).",
            ),
            DeclareLaunchArgument(
                "params_file",
                default_value="",
                description="Extra ROS parameter file applied after the nodes' own "
                "(sections per node name); empty: none.",
            ),
            OpaqueFunction(function=_nodes),
        ]
    )
