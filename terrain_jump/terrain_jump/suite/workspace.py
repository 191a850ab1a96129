"""Find the repo's colcon-built ROS 2 workspace and give a process its environment.

ROS-free: nothing here imports rclpy. The core is installed editable, so the
workspace is found relative to this file (``<repo>/ros2_ws/install``), or at
``$TERRAIN_JUMP_WS`` (a colcon workspace or its ``install`` directory).

- :func:`ros_environment` returns the environment a process needs to use rclpy
  and the workspace's packages (what ``source ros2_ws/install/setup.bash`` plus
  the venv's ROS prefix give a shell): pass it to ``subprocess`` to start nodes
  (``<install>/<pkg>/lib/<pkg>/<exe>``, see :func:`node_executable`).
- :func:`ensure_ros_environment` makes the *current* process such a process:
  when its environment lacks the workspace it re-executes itself (``os.execve``
  of ``sys.executable`` with the original arguments), because the dynamic
  loader reads ``LD_LIBRARY_PATH`` only at start-up. The CLI's ROS subcommands
  call it first, so ``.venv/bin/terrain-jump <ros subcommand>`` works with
  nothing sourced.
- ``python -m terrain_jump.suite.workspace [CMD ...]`` runs CMD in that environment
  (or prints it as ``export`` lines).

A workspace that is not built raises :class:`WorkspaceNotBuiltError`, whose
message says to run ``make setup``.
"""

from __future__ import annotations

import os
import shlex
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from terrain_jump.errors import TerrainJumpError
from terrain_jump.resources import repo_root

ENV_WS = "TERRAIN_JUMP_WS"
"""Environment variable overriding where the workspace is (workspace or install dir)."""
_ENV_MARK = "TERRAIN_JUMP_WS_ACTIVE"  # set in the environment we build (loop guard)
_BOOTSTRAP_GUARD = "_ROS_WHEELS_BOOTSTRAP_COMPLETE"  # the ROS wheels' .pth re-exec hook
_PY_SITE = f"lib/python{sys.version_info.major}.{sys.version_info.minor}/site-packages"
# Variables that must hold the workspace (and the venv's ROS prefix) for rclpy
# and the generated message packages to load.
_REQUIRED_VARS = ("AMENT_PREFIX_PATH", "PYTHONPATH", "LD_LIBRARY_PATH")


class WorkspaceNotBuiltError(TerrainJumpError, RuntimeError):
    """The colcon workspace (or the venv's ROS 2 installation) is missing."""


@dataclass(frozen=True)
class Workspace:
    """A built colcon workspace and the ROS 2 prefix (venv) it was built against."""

    install: Path
    """``ros2_ws/install``."""
    ros_prefix: Path
    """The venv prefix holding the ROS 2 Jazzy wheels (``share/``, ``lib/``)."""
    packages: tuple[str, ...]
    """Packages installed in the workspace, dependencies first."""
    merged: bool = False
    """colcon's ``--merge-install`` layout (one prefix) instead of one per package."""

    def prefix(self, package: str) -> Path:
        """Install prefix of one package of the workspace."""
        return self.install if self.merged else self.install / package

    def prefixes(self) -> list[Path]:
        """Install prefixes of the workspace's packages, dependencies first."""
        if self.merged:
            return [self.install]
        return [self.install / p for p in self.packages]


def _make_hint() -> str:
    return f"run `make setup` in {repo_root()}"


def _find_ros_prefix() -> Path:
    """The prefix with the ROS 2 wheels: this interpreter's, else the repo's .venv."""
    candidates = [Path(sys.prefix), repo_root() / ".venv"]
    for prefix in candidates:
        if (prefix / "share" / "ament_index" / "resource_index" / "packages" / "rclpy").is_file():
            return prefix.resolve()
    raise WorkspaceNotBuiltError(
        "ROS 2 (the rclpy wheels) is not installed in "
        + " or ".join(str(c) for c in candidates)
        + f": {_make_hint()}"
    )


def _install_dir() -> Path:
    override = os.environ.get(ENV_WS)
    if override:
        path = Path(override).expanduser().resolve()
        if (path / "install").is_dir() and not (path / ".colcon_install_layout").exists():
            path = path / "install"
        return path
    return repo_root() / "ros2_ws" / "install"


def _order_packages(deps: Mapping[str, set[str]]) -> tuple[str, ...]:
    """Topological order (dependencies first), alphabetical among equals (like colcon)."""
    ordered: list[str] = []
    pending = {name: set(d) & set(deps) for name, d in deps.items()}
    while pending:
        ready = sorted(n for n, d in pending.items() if not d)
        if not ready:  # a cycle: give up ordering the rest
            ready = sorted(pending)
        for name in ready:
            ordered.append(name)
            del pending[name]
        for d in pending.values():
            d.difference_update(ready)
    return tuple(ordered)


def find_workspace() -> Workspace:
    """Locate the built workspace; raises :class:`WorkspaceNotBuiltError`."""
    install = _install_dir()
    layout_file = install / ".colcon_install_layout"
    source = f"${ENV_WS}" if os.environ.get(ENV_WS) else "the repo"
    if not layout_file.is_file():
        raise WorkspaceNotBuiltError(
            f"the ROS workspace of {source} is not built ({install} has no colcon install): "
            f"{_make_hint()}"
        )
    merged = layout_file.read_text().strip() == "merged"
    deps: dict[str, set[str]] = {}
    if merged:
        index = install / "share" / "colcon-core" / "packages"
        for f in sorted(index.glob("*")) if index.is_dir() else []:
            deps[f.name] = set(filter(None, f.read_text().strip().split(os.pathsep)))
    else:
        for pkg_dir in sorted(install.iterdir()):
            f = pkg_dir / "share" / "colcon-core" / "packages" / pkg_dir.name
            if f.is_file():
                deps[pkg_dir.name] = set(filter(None, f.read_text().strip().split(os.pathsep)))
    if not deps:
        raise WorkspaceNotBuiltError(
            f"the ROS workspace {install} holds no package: {_make_hint()}"
        )
    return Workspace(
        install=install, ros_prefix=_find_ros_prefix(), packages=_order_packages(deps),
        merged=merged,
    )


def node_executable(package: str, executable: str, ws: Workspace | None = None) -> Path:
    """``<install>/<package>/lib/<package>/<executable>``; raises if it is not built."""
    ws = ws or find_workspace()
    exe = ws.prefix(package) / "lib" / package / executable
    if not (exe.is_file() and os.access(exe, os.X_OK)):
        raise WorkspaceNotBuiltError(
            f"{package}/{executable} is not built (expected {exe}): {_make_hint()}"
        )
    return exe


# --- colcon's .dsv environment hooks ----------------------------------------


def _dsv_commands(prefix: Path, package: str) -> list[tuple[str, str, str]]:
    """The ``(type, variable, value)`` lines a package's ``package.dsv`` implies."""
    commands: list[tuple[str, str, str]] = []
    seen: set[Path] = set()

    def read(dsv: Path) -> None:
        if dsv in seen or not dsv.is_file():
            return
        seen.add(dsv)
        for line in dsv.read_text().splitlines():
            parts = line.strip().split(";")
            if len(parts) < 2:
                continue
            kind = parts[0]
            if kind == "source":
                # A hook script (.sh, .bash, .ps1, ...) stands for its .dsv twin.
                read((prefix / parts[1]).with_suffix(".dsv"))
            elif len(parts) >= 3:
                commands.append((kind, parts[1], ";".join(parts[2:])))

    read(prefix / "share" / package / "package.dsv")
    return commands


def _prepend(env: dict[str, str], name: str, values: Sequence[str | Path]) -> None:
    """Put ``values`` first in the path-list variable ``name``, without duplicates."""
    new = [str(v) for v in values]
    old = [p for p in env.get(name, "").split(os.pathsep) if p and p not in new]
    merged: list[str] = []
    for p in new + old:
        if p not in merged:
            merged.append(p)
    if merged:
        env[name] = os.pathsep.join(merged)


def _ros_prefix_libs(ros_prefix: Path) -> list[Path]:
    """What the wheels' bootstrap hook puts on LD_LIBRARY_PATH."""
    site = ros_prefix / _PY_SITE
    return [ros_prefix / "lib", *sorted(p for p in site.glob("ros_*.libs") if p.is_dir())]


def _wanted(ws: Workspace) -> dict[str, list[str]]:
    """Entries each variable needs, in order (first wins), from the dsv hooks."""
    wanted: dict[str, list[str]] = {}
    # Hooks of later packages end up first (colcon prepends in topological order).
    for package in reversed(ws.packages):
        prefix = ws.prefix(package)
        for kind, name, value in _dsv_commands(prefix, package):
            if not kind.startswith(("prepend-non-duplicate", "append-non-duplicate")):
                continue
            path = prefix / value if value and not os.path.isabs(value) else Path(value or prefix)
            if kind.endswith("-if-exists") and not path.exists():
                continue
            entries = wanted.setdefault(name, [])
            if str(path) not in entries:
                entries.append(str(path))
    ros = ws.ros_prefix
    for name in ("AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH"):
        wanted.setdefault(name, [str(p) for p in ws.prefixes()])
        wanted[name].append(str(ros))
    wanted.setdefault("LD_LIBRARY_PATH", []).extend(str(p) for p in _ros_prefix_libs(ros))
    wanted.setdefault("PATH", []).append(str(ros / "bin"))
    wanted.setdefault("PYTHONPATH", [])
    return wanted


def ros_environment(
    base: Mapping[str, str] | None = None, ws: Workspace | None = None
) -> dict[str, str]:
    """The environment for a process using rclpy and the workspace's packages.

    ``base`` (default ``os.environ``) with the workspace's prefixes and the
    venv's ROS prefix put first in AMENT_PREFIX_PATH, CMAKE_PREFIX_PATH,
    PYTHONPATH, LD_LIBRARY_PATH and PATH, ROS_AUTOMATIC_DISCOVERY_RANGE
    defaulting to LOCALHOST, and the wheels' re-exec hook marked as done (the
    library path is already complete). Raises :class:`WorkspaceNotBuiltError`.
    """
    ws = ws or find_workspace()
    env = dict(os.environ if base is None else base)
    for name, entries in _wanted(ws).items():
        _prepend(env, name, entries)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env[_BOOTSTRAP_GUARD] = "1"
    env[_ENV_MARK] = str(ws.install)
    return env


def environment_ready(env: Mapping[str, str] | None = None, ws: Workspace | None = None) -> bool:
    """Whether ``env`` (default: this process's) already holds the workspace."""
    env = os.environ if env is None else env
    ws = ws or find_workspace()
    wanted = _wanted(ws)
    for name in _REQUIRED_VARS:
        have = {os.path.realpath(p) for p in env.get(name, "").split(os.pathsep) if p}
        if not {os.path.realpath(p) for p in wanted.get(name, [])} <= have:
            return False
    return True


def ensure_ros_environment(reexec: bool = True) -> Workspace:
    """Make this process able to import rclpy and the workspace's packages.

    If the environment lacks the workspace, re-execute the process with
    :func:`ros_environment` (``reexec=True``; does not return) or raise
    :class:`WorkspaceNotBuiltError` (``reexec=False``). Returns the workspace
    when the environment is already right.
    """
    ws = find_workspace()
    if environment_ready(ws=ws):
        return ws
    if os.environ.get(_ENV_MARK) == str(ws.install):
        raise WorkspaceNotBuiltError(
            f"the environment of {ws.install} was set up, but is still incomplete "
            f"(was it modified after start-up?): {_make_hint()}"
        )
    if not reexec:
        raise WorkspaceNotBuiltError(
            f"this process was started without the ROS workspace {ws.install} in its "
            "environment: use terrain_jump.suite.workspace.ros_environment() for child "
            "processes, or `source tools/ws_env.sh`"
        )
    env = ros_environment(ws=ws)
    argv = [sys.executable, *sys.orig_argv[1:]]
    sys.stdout.flush()
    sys.stderr.flush()
    os.execve(sys.executable, argv, env)
    raise AssertionError("unreachable")  # pragma: no cover


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m terrain_jump.suite.workspace [--print | [--] CMD ...]``."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] in (["-h"], ["--help"]):
        print(
            "usage: python -m terrain_jump.suite.workspace [--print | [--] CMD [ARG ...]]\n"
            "Run CMD with the ROS workspace's environment, or print it as sh export lines."
        )
        return 0
    try:
        env = ros_environment()
    except WorkspaceNotBuiltError as exc:
        print(f"terrain_jump.suite.workspace: error: {exc}", file=sys.stderr)
        return 1
    if not args or args == ["--print"]:
        for name in sorted(set(_wanted(find_workspace())) | {"ROS_AUTOMATIC_DISCOVERY_RANGE"}):
            print(f"export {name}={shlex.quote(env[name])}")
        return 0
    if args[0] == "--":
        args = args[1:]
    os.execvpe(args[0], args, env)
    return 127  # pragma: no cover


if __name__ == "__main__":
    sys.exit(main())
