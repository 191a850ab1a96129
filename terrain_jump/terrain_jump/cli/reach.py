"""``terrain-jump reach``: the reachable hop heights of a terrain (no ROS).

The range is found once per parameter set and node count (continuation and
bisection on verified plans, each probe planned as the service plans a request
from an empty cache, within its iteration budget; seconds) and kept in the
solution cache, where
``terrain-jump plan`` and the planner node find it: a target outside it is
then refused before any solve.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from terrain_jump.cli.args import (
    add_cache_argument,
    add_terrain_arguments,
    check_terrain_arguments,
)
from terrain_jump.cli.exits import EXIT_FAILED, EXIT_OK, report_error
from terrain_jump.errors import TerrainJumpError
from terrain_jump.planning.service import PlanningService
from terrain_jump.resources import default_params_dir

PROG = "terrain-jump reach"


def add_parser(subparsers: Any) -> None:
    """Register ``reach``."""
    reach = subparsers.add_parser(
        "reach",
        help="the reachable hop heights of a terrain (found once, then cached)",
        description="Print the lowest and highest hop height with a verified plan on a "
        "terrain under the force and stroke limits, at a node count (--nodes). Read from the "
        "solution cache, or found by continuation and bisection on verified plans, each "
        "planned as the service plans a request from an empty cache within its iteration "
        "budget (5-25 s at 31 nodes, progress on stderr), and stored there, so that "
        "`terrain-jump plan` and the planner node plan every target inside it and refuse "
        "targets outside it at once. Exit code: 0 found, 1 no plan at all, 2 bad input.",
    )
    add_terrain_arguments(reach, plot=False)
    add_cache_argument(reach)
    reach.add_argument("--recompute", action="store_true",
                       help="find the range again even if the cache has it")
    reach.set_defaults(func=run_reach)


def run_reach(args: argparse.Namespace) -> int:
    """Print (and if needed find) a terrain's reachable range."""
    problem = check_terrain_arguments(args)
    if problem:
        return report_error(PROG, problem)
    start = time.perf_counter()
    try:
        service = PlanningService(params_dir=args.params_dir or default_params_dir(),
                                  default_terrain=args.terrain,
                                  default_nodes_per_phase=args.nodes, cache_dir=args.cache_dir)
        cached = None if args.recompute else service.reachable_range(args.terrain, args.nodes)
        found = cached
        if found is None:
            if not args.json:
                print(f"finding the reachable range on {args.terrain} at {args.nodes} nodes "
                      f"per phase (verified plans, seconds) ...", file=sys.stderr)
            found = service.find_reachable_range(
                args.terrain, args.nodes, recompute=True,
                progress=lambda line: print(f"  {line}", file=sys.stderr, flush=True))
        directory = service.cache_for(args.terrain, args.nodes).directory
    except TerrainJumpError as exc:
        return report_error(PROG, str(exc))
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
