"""Where the suite's files are: parameter files, message definitions, the checkout.

One place answers "where is params/?" for every user (the CLI, the nodes, the
launcher, the tests), from a source checkout and from an installed workspace:

1. ``$TERRAIN_JUMP_PARAMS``, when set (a lab's own parameter set);
2. the source checkout this package was imported from (``<checkout>/params``);
3. an installed ``terrain_bringup`` package (``<prefix>/share/terrain_bringup/params``
   on ``$AMENT_PREFIX_PATH``), as ``colcon build`` installs it on a lab machine.
"""

from __future__ import annotations

import os
from pathlib import Path

from terrain_jump.errors import ResourceError

#: The directory of this package (``terrain_jump/terrain_jump``).
PACKAGE_DIR = Path(__file__).resolve().parent
#: The ROS package that installs the parameter files and the suite launch file.
BRINGUP_PACKAGE = "terrain_bringup"
#: The ROS package of the message, service and action definitions.
MSGS_PACKAGE = "terrain_msgs"


def source_checkout() -> Path | None:
    """The repository this package runs from, or None when it is installed elsewhere."""
    root = PACKAGE_DIR.parents[1]
    if (root / "params" / "robot.yaml").is_file() and (root / MSGS_PACKAGE).is_dir():
        return root
    return None


def repo_root() -> Path:
    """The source checkout; raises ResourceError when running from an install."""
    root = source_checkout()
    if root is None:
        raise ResourceError(
            f"terrain_jump runs from {PACKAGE_DIR}, not from a source checkout "
            f"(no params/robot.yaml and {MSGS_PACKAGE}/ beside it)"
        )
    return root


def _installed_share(package: str) -> Path | None:
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        share = Path(prefix) / "share" / package
        if prefix and (share / "package.xml").is_file():
            return share
    return None


def default_params_dir() -> Path:
    """The parameter directory (robot.yaml, terrains/, node files); see the module doc.

    Raises ResourceError, saying where it looked, when none of the three is there.
    """
    env = os.environ.get("TERRAIN_JUMP_PARAMS", "").strip()
    if env:
        path = Path(env).expanduser()
        if not path.is_dir():
            raise ResourceError(f"TERRAIN_JUMP_PARAMS={env} is not a directory")
        return path
    root = source_checkout()
    if root is not None:
        return root / "params"
    share = _installed_share(BRINGUP_PACKAGE)
    if share is not None and (share / "params" / "robot.yaml").is_file():
        return share / "params"
    if share is not None:
        installed = f"the installed {BRINGUP_PACKAGE} ({share}) has no params/robot.yaml"
    else:
        prefixes = os.environ.get("AMENT_PREFIX_PATH", "").strip() or "empty"
        installed = f"no {BRINGUP_PACKAGE} on AMENT_PREFIX_PATH ({prefixes})"
    raise ResourceError(
        "no parameter directory (robot.yaml, terrains/): TERRAIN_JUMP_PARAMS is not set, "
        f"terrain_jump runs from {PACKAGE_DIR}, not from a source checkout, and {installed}. "
        "Set TERRAIN_JUMP_PARAMS to a parameter directory, or build and source a workspace "
        f"that installs {BRINGUP_PACKAGE} (colcon build; source install/setup.bash)"
    )


def msg_definitions_dir() -> Path:
    """The directory holding ``msg/``, ``srv/`` and ``action/`` of terrain_msgs."""
    root = source_checkout()
    if root is not None:
        return root / MSGS_PACKAGE
    share = _installed_share(MSGS_PACKAGE)
    if share is not None:
        return share
    raise ResourceError(
        f"no {MSGS_PACKAGE} definitions: run from the source checkout or source a workspace "
        f"that installs {MSGS_PACKAGE}"
    )
