"""``terrain-jump launch [PROFILE] [--params FILE] [--log-dir DIR]``: start the
suite's nodes as separate processes and supervise them (see launcher.py).

Needs no ROS environment in the calling shell: it finds the colcon-built
workspace itself (terrain_jump.suite.workspace) and gives the nodes its environment.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from terrain_jump.cli.exits import report_error, ros_domain_problem
from terrain_jump.suite.profiles import (
    DEFAULT_PROFILE,
    ProfileError,
    describe_profiles,
    get_profile,
)

DESCRIPTION = """\
Start the suite's ROS 2 nodes, each as its own process with its parameter
file from params/ (e.g. params/planner_node.yaml), and supervise them:

  - each node logs to <log dir>/<run>/<node>.log (printed at start-up);
  - Ctrl-C (or SIGTERM) stops them all: SIGINT, then SIGTERM and SIGKILL for
    a node that does not exit in time; a second Ctrl-C hurries it up;
  - if a node dies, the launcher says which one and why (exit code or
    signal, last lines of its log), stops the others, and exits with 1.

DDS discovery stays on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST)
unless that variable is set; ROS_DOMAIN_ID is passed on as set.
The same suite for `ros2 launch` on a machine with ROS 2 Jazzy from apt:
  ros2 launch terrain_bringup suite.launch.py [profile:=sim] [params_file:=FILE]
"""

EPILOG = """\
profiles:
{profiles}

examples:
  terrain-jump launch                      # the sim profile
  terrain-jump launch sim --params my.yaml # with parameter overrides
  # my.yaml:  planner_node: {{ros__parameters: {{default_terrain: rigid}}}}
  terrain-jump launch sim-copley-serial    # the copley driver against a simulated drive
  terrain-jump launch lab --params params/lab/copley_serial.yaml   # the lab's drive
  # then, in another shell:  terrain-jump jump --height 0.06 --terrain poppy_seeds
"""


def default_log_root(env: os._Environ[str] | dict[str, str] = os.environ) -> Path:
    """ROS's log directory ($ROS_LOG_DIR, $ROS_HOME/log or ~/.ros/log) / terrain_jump."""
    if env.get("ROS_LOG_DIR"):
        base = Path(env["ROS_LOG_DIR"])
    elif env.get("ROS_HOME"):
        base = Path(env["ROS_HOME"]) / "log"
    else:
        base = Path.home() / ".ros" / "log"
    return base.expanduser() / "terrain_jump"


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``launch`` subcommand."""
    parser = subparsers.add_parser(
        "launch",
        help="start the suite's ROS 2 nodes and supervise them (Ctrl-C stops all)",
        description=DESCRIPTION,
        epilog=EPILOG.format(profiles=describe_profiles()),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "profile",
        nargs="?",
        default=DEFAULT_PROFILE,
        metavar="PROFILE",
        help=f"which nodes to start (default: {DEFAULT_PROFILE}; see 'profiles' below)",
    )
    parser.add_argument(
        "--params",
        type=Path,
        metavar="FILE",
        help="ROS parameter file applied after each node's own params/ file: sections "
        "named by node (or '/**' for all), each 'ros__parameters: {...}' with only the "
        "keys to change",
    )
    parser.add_argument(
        "--log-dir",
        type=Path,
        metavar="DIR",
        help="where each run gets its directory of logs (default: $ROS_LOG_DIR/terrain_jump "
        "or ~/.ros/log/terrain_jump; <DIR>/latest points at the newest run)",
    )
    parser.set_defaults(func=run)
    return parser


def _error(text: str) -> int:
    return report_error("terrain-jump launch", text)


def run(args: argparse.Namespace) -> int:
    """Run ``terrain-jump launch``; returns the exit code."""
    from terrain_jump.resources import default_params_dir
    from terrain_jump.suite import launcher, workspace

    domain_problem = ros_domain_problem()
    if domain_problem:
        return _error(domain_problem)
    try:
        profile = get_profile(args.profile)
    except ProfileError as exc:
        return _error(str(exc))
    override = args.params.expanduser().resolve() if args.params is not None else None
    try:
        env = workspace.ros_environment()
    except workspace.WorkspaceNotBuiltError as exc:  # it says what is missing and what to run
        return _error(str(exc))
    params_dir = default_params_dir()
    try:
        from terrain_jump.ros.parameters import NODE_PARAMETERS  # ROS-free data

        nodes = launcher.resolve_nodes(
            profile, env=env, params_dir=params_dir, params_override=override,
            parameter_tables=NODE_PARAMETERS,  # overrides checked as the nodes will
        )
    except launcher.LaunchError as exc:
        return _error(str(exc))

    log_root = (args.log_dir or default_log_root()).expanduser().resolve()
    try:
        run_dir = launcher.make_run_dir(log_root, profile.name)
    except OSError as exc:
        return _error(f"cannot create a log directory under {log_root}: {exc}")
    node_env = launcher.node_environment(env, run_dir)
    print(
        f"terrain-jump launch: profile {profile.name}: {', '.join(n.name for n in nodes)}\n"
        f"  parameters: {params_dir}" + (f" + {override}" if override else "") + "\n"
        f"  ROS_DOMAIN_ID={node_env.get('ROS_DOMAIN_ID', '0 (unset)')} "
        f"ROS_AUTOMATIC_DISCOVERY_RANGE={node_env['ROS_AUTOMATIC_DISCOVERY_RANGE']}\n"
        f"  logs: {run_dir}",
        flush=True,
    )
    return launcher.Launcher(nodes, env=node_env, run_dir=run_dir).run()
