"""Exit codes and the one error printer of every ``terrain-jump`` subcommand.

The contract: 0 success, 1 the job ran and failed (no plan, a node died),
2 bad input (a flag, a file, a missing service), 130 interrupted (Ctrl-C),
141 the reader of stdout closed the pipe (as a shell tool killed by SIGPIPE).
An error is one line on stderr, ``<prog>: error: <what is wrong>``, as argparse
words its own; no traceback unless ``terrain-jump --debug`` asks for it.
"""

from __future__ import annotations

import os
import sys

from terrain_jump.errors import (
    CommandError,
    ParameterError,
    PlanFileError,
    ResourceError,
    TerrainJumpError,
)
from terrain_jump.files import OutputPathError

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
EXIT_SIGPIPE = 141


class UsageError(TerrainJumpError, ValueError):
    """A command-line input that cannot be used (reported, exit code 2)."""


# Errors that say the input (a flag, a file the user named) is bad: exit 2.
_BAD_INPUT: tuple[type[TerrainJumpError], ...] = (
    ParameterError, PlanFileError, CommandError, ResourceError, OutputPathError, UsageError,
)

# ROS 2 domain ids: 0..232 (the DDS port formula leaves no room above with Fast DDS).
MAX_ROS_DOMAIN_ID = 232


def exit_code_for(error: TerrainJumpError) -> int:
    """2 for an error of the input (parameters, a plan file, an output path), else 1."""
    return EXIT_USAGE if isinstance(error, _BAD_INPUT) else EXIT_FAILED


def ros_domain_problem(environ: dict[str, str] | None = None) -> str | None:
    """What is wrong with $ROS_DOMAIN_ID (unset or empty is fine: domain 0), or None."""
    text = (os.environ if environ is None else environ).get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return None
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not (text.isascii() and text.isdigit() and 0 <= value <= MAX_ROS_DOMAIN_ID):
        return (f"ROS_DOMAIN_ID must be an integer in [0, {MAX_ROS_DOMAIN_ID}], got "
                f"{text!r}")
    return None


def report_error(prog: str, message: str, code: int = EXIT_USAGE) -> int:
    """Print ``<prog>: error: <message>`` on stderr; returns ``code`` (default: bad input)."""
    one_line = " ".join(message.split())  # a message over several lines would break the contract
    # A path of non-UTF-8 bytes holds lone surrogates: shown escaped, never raising here.
    safe = one_line.encode("utf-8", "backslashreplace").decode("utf-8")
    print(f"{prog}: error: {safe}", file=sys.stderr, flush=True)
    return code
