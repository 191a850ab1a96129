"""Arguments shared by the ``terrain-jump`` subcommands: argparse ``type=`` parsers and
the terrain, node-count, parameter-directory and cache options of plan, sweep and reach."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path

from terrain_jump.params import terrain_names
from terrain_jump.planning.request import DEFAULT_NODES_PER_PHASE, NODES_PER_PHASE_RANGE
from terrain_jump.resources import default_params_dir

MIN_NODES, MAX_NODES = NODES_PER_PHASE_RANGE


def positive_float(text: str) -> float:
    """A finite number > 0 (heights, times)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0.0:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def int_in_range(low: int, high: int, *, zero_means: str = "") -> Callable[[str], int]:
    """An integer in [low, high]; with ``zero_means``, 0 is accepted too and the
    message says what it stands for (e.g. "the node's default")."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if zero_means and value == 0:
            return value
        if not low <= value <= high:
            extra = f" (0: {zero_means})" if zero_means else ""
            raise argparse.ArgumentTypeError(f"must be in [{low}, {high}]{extra}, got {value}")
        return value

    return parse


def parse_heights(text: str) -> list[float]:
    """``START:STOP:STEP`` (metres, STOP included) or a comma-separated list."""
    try:
        if ":" in text:
            parts = [float(v) for v in text.split(":")]
            if len(parts) != 3:
                raise ValueError
            start, stop, step = parts
            if not all(math.isfinite(v) for v in parts) or step <= 0 or stop < start:
                raise ValueError
            count = int(math.floor((stop - start) / step + 1e-9)) + 1
            if count > 1000:
                raise argparse.ArgumentTypeError(f"{count} heights is too many (max 1000)")
            heights = [round(start + k * step, 6) for k in range(count)]
        else:
            heights = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected START:STOP:STEP or a comma-separated list of heights in metres, "
            f"got {text!r}"
        ) from None
    if not heights or any(not math.isfinite(h) or h <= 0 for h in heights):
        raise argparse.ArgumentTypeError(f"heights must be finite and > 0 m, got {text!r}")
    return heights


def add_terrain_arguments(parser: argparse.ArgumentParser, *, plot: bool = True) -> None:
    """--terrain, --nodes, --params-dir, --json (and --plot): shared by plan, sweep, reach."""
    parser.add_argument("--terrain", required=True, metavar="NAME",
                        help="terrain profile in PARAMS_DIR/terrains/ (e.g. rigid, poppy_seeds)")
    parser.add_argument("--nodes", type=int_in_range(MIN_NODES, MAX_NODES),
                        default=DEFAULT_NODES_PER_PHASE, metavar="N",
                        help=f"collocation nodes per phase (default "
                             f"{DEFAULT_NODES_PER_PHASE}, as in the paper)")
    parser.add_argument("--params-dir", type=Path, default=None, metavar="DIR",
                        help="directory with robot.yaml and terrains/ "
                             "(default: the repo's params/)")
    parser.add_argument("--json", action="store_true", help="print one JSON object (for scripts)")
    if plot:
        parser.add_argument("--plot", type=Path, metavar="FILE.png", help="draw the result")


def add_cache_argument(parser: argparse.ArgumentParser) -> None:
    """--cache-dir: where solutions and reachable ranges are kept."""
    parser.add_argument("--cache-dir", type=Path, default=None, metavar="DIR",
                        help="solution cache (default $TERRAIN_JUMP_CACHE or "
                             "~/.cache/terrain_jump)")


def check_terrain_arguments(args: argparse.Namespace) -> str | None:
    """What is wrong with --terrain / --params-dir / output paths, or None."""
    params_dir = args.params_dir or default_params_dir()
    if not (params_dir / "terrains").is_dir():
        return f"no terrains/ directory in {params_dir}"
    known = terrain_names(params_dir)
    if args.terrain not in known:
        return f"unknown terrain {args.terrain!r}; known terrains: {', '.join(known)}"
    for name in ("out", "plot"):
        path = getattr(args, name, None)
        if path is not None and not path.parent.resolve().is_dir():
            return f"--{name}: directory {path.parent} does not exist"
    out_dir = getattr(args, "out_dir", None)
    if out_dir is not None and not out_dir.is_dir():
        return f"--out-dir: {out_dir} is not a directory"
    return None
