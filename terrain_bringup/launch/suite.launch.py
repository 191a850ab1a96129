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
what it changes; it is checked as the launcher checks it (``lab`` needs one
that sets the executor's plugin). A node's ``extra_params`` come between its
own file and ``params_file``; the nodes after one with a ``ready_file`` start
once it has written that file (in the working directory of ``ros2 launch``,
where the nodes run: a ``sim-copley-serial`` drive's pty link is there too).

The nodes find robot.yaml and terrains/ through
``terrain_jump.resources.default_params_dir()``: the source checkout when
the core runs from one, else this package's installed params/.
"""

import os
import sys
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction, Shutdown, TimerAction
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
        launcher.check_required_parameters(Path(overrides), profile.required_parameters)
    elif profile.required_parameters:
        needed = ", ".join(f"{n}.{k}" for n, k in profile.required_parameters)
        raise RuntimeError(f"profile {profile.name!r} needs params_file:=FILE setting {needed}")

    params_dir = Path(get_package_share_directory(PACKAGE)) / "params"
    # Colour codes only for a terminal: a log file or a pipe gets plain text.
    tty = sys.stdout.isatty()
    groups = [[]]  # nodes that start together; each later group waits for a ready file
    waits = []
    for spec in profile.nodes:
        files = []
        for name in (spec.params_file, *spec.extra_params):
            path = params_dir / name
            if not path.is_file():
                raise RuntimeError(
                    f"{PACKAGE} installs no {name} for node {spec.name} ({path}): "
                    "rebuild the workspace (colcon build)"
                )
            files.append(str(path))
        files += [overrides] if overrides else []
        groups[-1].append(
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
        if spec.ready_file:
            ready = Path(spec.ready_file).resolve()
            ready.unlink(missing_ok=True)  # a file left by an earlier run is not this one's
            waits.append(ready)
            groups.append([])
    return _after_ready(groups, waits)


def _after_ready(groups, waits):
    """The first group now, each next one once the file before it exists (polled)."""
    if not waits:
        return list(groups[0])

    def poll(context, *args, **kwargs):
        if waits[0].exists():
            return _after_ready(groups[1:], waits[1:])
        return [TimerAction(period=0.2, actions=[OpaqueFunction(function=poll)])]

    return [*groups[0], TimerAction(period=0.2, actions=[OpaqueFunction(function=poll)])]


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
