"""Arguments shared by the ``terrain-jump`` subcommands: argparse ``type=`` parsers and
the terrain, node-count, parameter-directory and cache options of plan, sweep and reach."""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from pathlib import Path

from terrain_jump.errors import TerrainJumpError
from terrain_jump.files import OutputPathError, writable_target
from terrain_jump.params import load_model_params, terrain_names
from terrain_jump.planning.request import DEFAULT_NODES_PER_PHASE, NODES_PER_PHASE_RANGE
from terrain_jump.resources import default_params_dir

MIN_NODES, MAX_NODES = NODES_PER_PHASE_RANGE
# Limits of a sane size: a hop of this robot is centimetres, a solve seconds.
MAX_HEIGHT_M = 10.0
MAX_TIME_LIMIT_S = 600.0
PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def positive_float(text: str) -> float:
    """A finite number > 0 (heights, times)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0.0:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def positive_float_at_most(limit: float, unit: str) -> Callable[[str], float]:
    """A finite number in (0, limit]; the message names the limit and its unit."""

    def parse(text: str) -> float:
        value = positive_float(text)
        if value > limit:
            raise argparse.ArgumentTypeError(f"must be at most {limit:g} {unit}, got {text!r}")
        return value

    return parse


height_m = positive_float_at_most(MAX_HEIGHT_M, "m (a hop of this robot is centimetres)")
time_limit_s = positive_float_at_most(MAX_TIME_LIMIT_S, "s")


def output_file_problem(path: str | os.PathLike[str], flag: str, *,
                        suffixes: tuple[str, ...] = ()) -> str | None:
    """What keeps ``flag PATH`` from being written (an empty path, a directory, a special
    file, a missing or unwritable directory, a suffix not in ``suffixes``), or None."""
    text = os.fspath(path)
    try:
        target = writable_target(text)
    except OutputPathError as exc:
        return f"{flag}: {exc}"
    except OSError as exc:  # a path the system refuses outright (too long, a loop)
        return f"{flag} {text!r}: {exc.strerror or exc}"
    except ValueError as exc:  # a NUL byte
        return f"{flag} {text!r}: not a usable path ({exc})"
    if suffixes and target.suffix.lower() not in suffixes and Path(
            text).suffix.lower() not in suffixes:
        return f"{flag} {text!r}: the file must end in {', '.join(suffixes)}"
    writable = os.access(target, os.W_OK) if target.exists() else os.access(
        target.parent, os.W_OK | os.X_OK)
    if not writable:
        return f"{flag} {text!r}: not writable (permission denied)"
    return None


def output_dir_problem(path: str | os.PathLike[str], flag: str) -> str | None:
    """What keeps ``flag DIR`` (an existing directory files are written into) from being
    used, or None."""
    text = os.fspath(path)
    if not text.strip():
        return f"{flag}: the directory path is empty"
    directory = Path(text).expanduser()
    if not _is_dir(directory):
        return f"{flag}: {text!r} is not a directory"
    if not os.access(directory, os.W_OK | os.X_OK):
        return f"{flag}: {text} is not writable (permission denied)"
    return None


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


def output_path(text: str) -> Path:
    """A path to write (checked later, before any work, by :func:`check_outputs`);
    an empty one is refused here."""
    if not text.strip():
        raise argparse.ArgumentTypeError("the path is empty")
    return Path(text)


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
        parser.add_argument("--plot", type=output_path, metavar="FILE.png",
                            help="draw the result (.png, .pdf or .svg)")


def add_cache_argument(parser: argparse.ArgumentParser) -> None:
    """--cache-dir: where solutions and reachable ranges are kept."""
    parser.add_argument("--cache-dir", type=Path, default=None, metavar="DIR",
                        help="solution cache (default $TERRAIN_JUMP_CACHE or "
                             "~/.cache/terrain_jump)")


def _is_dir(path: Path) -> bool:
    """Path.is_dir, False for a path the system refuses (too long, a loop) too."""
    try:
        return path.is_dir()
    except (OSError, ValueError):
        return False


def check_terrain_arguments(args: argparse.Namespace) -> str | None:
    """What is wrong with --terrain / --params-dir (its files are loaded) / output paths,
    or None. Checked before any work, so that nothing is solved for an unusable output."""
    params_dir = args.params_dir or default_params_dir()
    if not _is_dir(params_dir / "terrains"):
        return f"no terrains/ directory in {params_dir}"
    known = terrain_names(params_dir)
    if args.terrain not in known:
        return f"unknown terrain {args.terrain!r}; known terrains: {', '.join(known)}"
    try:
        load_model_params(args.terrain, params_dir)
    except TerrainJumpError as exc:  # a broken robot.yaml or terrain file: bad input
        return str(exc)
    return check_outputs(args)


def check_outputs(args: argparse.Namespace) -> str | None:
    """What is wrong with --out, --plot and --out-dir (those the subcommand has), or None."""
    out = getattr(args, "out", None)
    if out is not None:
        problem = output_file_problem(out, "--out")
        if problem:
            return problem
    plot = getattr(args, "plot", None)
    if plot is not None:
        problem = output_file_problem(plot, "--plot", suffixes=PLOT_SUFFIXES)
        if problem:
            return problem
    out_dir = getattr(args, "out_dir", None)
    if out_dir is not None:
        return output_dir_problem(out_dir, "--out-dir")
    return None
