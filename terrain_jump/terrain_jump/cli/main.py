"""The ``terrain-jump`` command: one entry point, a subcommand per task.

Each subcommand lives in its own module exposing ``add_parser(subparsers)``;
the parser it adds sets ``func`` (called with the parsed args, returns the
exit code). Modules that need ROS import rclpy only inside ``func``.

The exit-code contract of every subcommand (cli/exits.py) is kept here, at the
top: an error class of the suite that escapes a subcommand is one line on
stderr (exit 2 for bad input, 1 for a failed job), anything else one line
"internal error: ..." (exit 1), Ctrl-C exits 130 and a reader that closed the
pipe ends the command quietly. ``--debug`` lets the traceback through.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any, NoReturn

from terrain_jump.cli.exits import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_SIGPIPE,
    EXIT_USAGE,
    exit_code_for,
    report_error,
)
from terrain_jump.errors import TerrainJumpError
from terrain_jump.planning.solution_cache import CacheWarning

PROG = "terrain-jump"

# Modules providing subcommands, in the order `--help` lists them.
SUBCOMMAND_MODULES: tuple[str, ...] = (
    "terrain_jump.cli.simulate",
    "terrain_jump.cli.plan",
    "terrain_jump.cli.sweep",
    "terrain_jump.cli.campaign",
    "terrain_jump.cli.calibrate",
    "terrain_jump.cli.reach",
    "terrain_jump.cli.bench",
    "terrain_jump.cli.launch",
    "terrain_jump.cli.call",
    "terrain_jump.cli.jump",
    "terrain_jump.cli.demo",
    "terrain_jump.cli.bag",
    "terrain_jump.cli.report",
    "terrain_jump.cli.drive_sim",
)


class OneLineParser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line on stderr, as the contract says
    (argparse's own print the usage first); subparsers are of the same class."""

    def error(self, message: str) -> NoReturn:
        """Print ``<prog>: error: <message>`` and exit 2."""
        report_error(self.prog, f"{message} (`{self.prog} --help` for the usage)")
        sys.exit(EXIT_USAGE)


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every available subcommand."""
    parser = OneLineParser(
        prog="terrain-jump",
        description="Plan, simulate, execute and analyse terrain-aware jumps of a "
        "spring-legged hopper on rigid ground and granular media.",
        epilog="Exit codes: 0 success, 1 the job ran and failed, 2 bad input (one line on "
        "stderr), 130 interrupted. --debug shows the traceback of an unexpected error.",
    )
    parser.add_argument("--debug", action="store_true",
                        help="let the Python traceback of an error through (for bug reports)")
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


def _commands(parser: argparse.ArgumentParser) -> list[str]:
    """The subcommand names of a parser."""
    for action in parser._actions:  # argparse keeps its subparsers only here
        if isinstance(action, argparse._SubParsersAction):
            return list(action.choices)
    return []


def _prog_of(args: argparse.Namespace) -> str:
    """``terrain-jump <subcommand>``, as the subcommand's own messages name it."""
    command = getattr(args, "command", None)
    return f"{PROG} {command}" if command else PROG


@contextmanager
def _warnings_as_lines(prog: str) -> Iterator[None]:
    """Show a warning of the suite (a bad cache entry moved aside, an unwritable cache)
    as one ``<prog>: warning: ...`` line on stderr, each message once."""

    original = warnings.showwarning

    def show(message: Warning | str, category: type[Warning], *rest: Any, **kw: Any) -> None:
        if issubclass(category, CacheWarning):
            text = " ".join(str(message).split()).encode("utf-8", "backslashreplace").decode()
            print(f"{prog}: warning: {text}", file=sys.stderr, flush=True)
        else:  # a library's warning keeps Python's own filters and format
            original(message, category, *rest, **kw)

    with warnings.catch_warnings():
        warnings.filterwarnings("default", category=CacheWarning)
        warnings.showwarning = show
        yield


def _silence_stdout() -> None:
    """Point stdout at /dev/null: the reader is gone, and the interpreter's own flush at
    exit must not raise BrokenPipeError again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # no real file descriptor (a capture)
        pass


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit code (0, 1, 2, 130 or 141, see exits.py)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        return report_error(PROG, f"give a COMMAND: {', '.join(_commands(parser))} "
                            f"(`{PROG} --help` says what each does)")
    prog = _prog_of(args)
    try:
        with _warnings_as_lines(prog):
            code = int(args.func(args) or 0)
            sys.stdout.flush()  # a closed pipe shows here, inside the handler
        return code
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_SIGPIPE
    except KeyboardInterrupt:
        if args.debug:
            raise
        return EXIT_INTERRUPTED
    except TerrainJumpError as exc:
        if args.debug:
            raise
        return report_error(prog, str(exc), exit_code_for(exc))
    except Exception as exc:
        if args.debug:
            raise
        return report_error(prog, f"internal error: {type(exc).__name__}: {exc}, run with "
                            f"`{PROG} --debug ...` for the traceback", EXIT_FAILED)


if __name__ == "__main__":
    sys.exit(main())
