"""Exit codes and the one error printer of every ``terrain-jump`` subcommand.

The contract: 0 success, 1 the job ran and failed (no plan, a node died),
2 bad input (a flag, a file, a missing service), 130 interrupted (Ctrl-C).
An error is one line on stderr, ``<prog>: error: <what is wrong>``, as argparse
words its own.
"""

from __future__ import annotations

import sys

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


def report_error(prog: str, message: str, code: int = EXIT_USAGE) -> int:
    """Print ``<prog>: error: <message>`` on stderr; returns ``code`` (default: bad input)."""
    print(f"{prog}: error: {message}", file=sys.stderr, flush=True)
    return code
