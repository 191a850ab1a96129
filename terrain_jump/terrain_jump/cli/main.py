"""The ``terrain-jump`` command: one entry point, a subcommand per task.

Each subcommand lives in its own module exposing ``add_parser(subparsers)``;
the parser it adds sets ``func`` (called with the parsed args, returns the
exit code). Modules that need ROS import rclpy only inside ``func``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

# Modules providing subcommands, in the order `--help` lists them.
SUBCOMMAND_MODULES: tuple[str, ...] = (
    "terrain_jump.cli.simulate",
    "terrain_jump.cli.plan",
    "terrain_jump.cli.sweep",
    "terrain_jump.cli.reach",
    "terrain_jump.cli.bench",
    "terrain_jump.cli.launch",
    "terrain_jump.cli.call",
    "terrain_jump.cli.demo",
)


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every available subcommand."""
    parser = argparse.ArgumentParser(
        prog="terrain-jump",
        description="Plan, simulate, execute and analyse terrain-aware jumps of a "
        "spring-legged hopper on rigid ground and granular media.",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # subcommand not written yet
                continue
            raise
        module.add_parser(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
