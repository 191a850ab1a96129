"""``terrain-jump reach``: the reachable hop heights of a terrain (no ROS).

The range is found once per parameter set and node count (continuation and
bisection on verified plans, seconds) and kept in the solution cache, where
``terrain-jump plan`` and the planner node find it: a target outside it is
then refused before any solve.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from terrain_jump import nlp
from terrain_jump.cli_args import int_in_range
from terrain_jump.errors import TerrainJumpError
from terrain_jump.params import default_params_dir, terrain_names
from terrain_jump.planner import MAX_NODES, MIN_NODES
from terrain_jump.planning_service import PlanningService

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


def add_parser(subparsers: Any) -> None:
    """Register ``reach``."""
    reach = subparsers.add_parser(
        "reach",
        help="the reachable hop heights of a terrain (found once, then cached)",
        description="Print the lowest and highest hop height with a verified plan on a "
        "terrain under the force and stroke limits. Read from the solution cache, or found "
        "by continuation and bisection on verified plans (10-30 s, progress on stderr) and "
        "stored there, so that `terrain-jump plan` and the planner node refuse targets "
        "outside it at once. Exit code: 0 found, 1 no plan at all, 2 bad input.",
    )
    reach.add_argument("--terrain", required=True, metavar="NAME",
                       help="terrain profile in PARAMS_DIR/terrains/ (e.g. rigid, poppy_seeds)")
    reach.add_argument("--nodes", type=int_in_range(MIN_NODES, MAX_NODES),
                       default=nlp.DEFAULT_NODES_PER_PHASE, metavar="N",
                       help=f"collocation nodes per phase (default {nlp.DEFAULT_NODES_PER_PHASE})")
    reach.add_argument("--params-dir", type=Path, default=None, metavar="DIR",
                       help="directory with robot.yaml and terrains/ "
                            "(default: the repo's params/)")
    reach.add_argument("--cache-dir", type=Path, default=None, metavar="DIR",
                       help="solution cache "
                            "(default $TERRAIN_JUMP_CACHE or ~/.cache/terrain_jump)")
    reach.add_argument("--recompute", action="store_true",
                       help="find the range again even if the cache has it")
    reach.add_argument("--json", action="store_true", help="print one JSON object (for scripts)")
    reach.set_defaults(func=run_reach)


def run_reach(args: argparse.Namespace) -> int:
    """Print (and if needed find) a terrain's reachable range."""
    params_dir = args.params_dir or default_params_dir()
    if not (params_dir / "terrains").is_dir():
        print(f"terrain-jump: error: no terrains/ directory in {params_dir}", file=sys.stderr)
        return EXIT_USAGE
    known = terrain_names(params_dir)
    if args.terrain not in known:
        print(f"terrain-jump: error: unknown terrain {args.terrain!r}; known terrains: "
              f"{', '.join(known)}", file=sys.stderr)
        return EXIT_USAGE
    start = time.perf_counter()
    try:
        service = PlanningService(params_dir=params_dir, default_terrain=args.terrain,
                                  default_nodes_per_phase=args.nodes, cache_dir=args.cache_dir)
        cached = None if args.recompute else service.reachable_range(args.terrain, args.nodes)
        if cached is None and not args.json:
            print(f"finding the reachable range on {args.terrain} (verified plans, "
                  f"10-30 s) ...", file=sys.stderr)

        def progress(line: str) -> None:
            print(f"  {line}", file=sys.stderr, flush=True)

        found = cached or service.find_reachable_range(
            args.terrain, args.nodes, recompute=args.recompute, progress=progress)
        directory = service.cache_for(args.terrain, args.nodes).directory
    except TerrainJumpError as exc:
        print(f"terrain-jump: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    elapsed = time.perf_counter() - start
    if args.json:
        print(json.dumps({
            "success": found is not None,
            "terrain": args.terrain,
            "nodes_per_phase": args.nodes,
            "lowest_apex_height_m": None if found is None else found[0],
            "highest_apex_height_m": None if found is None else found[1],
            "from_cache": cached is not None,
            "time_s": elapsed,
            "cache_directory": str(directory),
        }))
    elif found is None:
        print(f"no verified plan on {args.terrain} even for the lowest hop")
    else:
        how = "from the cache" if cached is not None else f"found in {elapsed:.1f} s, cached"
        print(f"{args.terrain}: reachable {found[0] * 1e3:.1f} to {found[1] * 1e3:.1f} mm "
              f"({how} in {directory})")
    return EXIT_OK if found is not None else EXIT_FAILED
