"""The suite as processes: which nodes a profile starts, and the launcher that runs them.

* :mod:`~terrain_jump.suite.profiles`: launch profiles (``sim``, ``lab``) as plain data;
* :mod:`~terrain_jump.suite.launcher`: starts each node as its own process, supervises
  them and stops them all on Ctrl-C (what ``terrain-jump launch`` runs);
* :mod:`~terrain_jump.suite.workspace`: finds the colcon workspace ``make setup`` built
  and gives child processes its ROS environment.

``workspace`` is imported by name (``python -m terrain_jump.suite.workspace`` runs it).
ROS-free: nothing here imports rclpy. Errors: ``ProfileError``, ``LaunchError``,
``WorkspaceNotBuiltError`` (all :class:`~terrain_jump.errors.TerrainJumpError`).
"""

from terrain_jump.suite.launcher import Launcher, LaunchError
from terrain_jump.suite.profiles import NodeSpec, Profile, ProfileError, get_profile

__all__ = [
    "LaunchError",
    "Launcher",
    "NodeSpec",
    "Profile",
    "ProfileError",
    "get_profile",
]
