"""The ``terrain-jump`` command line: one entry point, one module per subcommand.

:mod:`~terrain_jump.cli.main` builds the parser from the subcommand modules
(``simulate``, ``plan``, ``reach``, ``bench``, ``launch``, ``call``, ``demo``);
:mod:`~terrain_jump.cli.args` holds the argument types and arguments they share.
A subcommand that talks to running nodes imports :mod:`terrain_jump.ros` only
when it runs.
"""

from terrain_jump.cli.main import build_parser, main

__all__ = ["build_parser", "main"]
