"""``terrain-jump bench``: benchmarks that print a table (or JSON)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from terrain_jump.cli.args import int_in_range
from terrain_jump.cli.exits import report_error
from terrain_jump.planning import nlp
from terrain_jump.planning.request import NODES_PER_PHASE_RANGE


def add_parser(subparsers: Any) -> None:
    """Register ``bench plan``."""
    bench = subparsers.add_parser(
        "bench", help="benchmarks (planner speed and objectives)",
        description="Benchmarks. Times are medians over repeats on this machine; compare "
        "ratios within one run, not across machines.",
    )
    sub = bench.add_subparsers(dest="bench_command", metavar="BENCHMARK")
    plan = sub.add_parser(
        "plan", help="cold and warm solve times, iterations, objectives per terrain and target",
        description="For every target of the paper's ranges (rigid 30-100 mm, poppy seeds "
        "30-90 mm, 5 mm steps) or, with --range whole, of the whole reachable range (10 mm "
        "steps): IPOPT time from zeros (cold) and from the solution 5 mm lower (warm), a "
        "whole verified plan, a request through the planning service from a cache holding "
        "the range alone and with the target 5 mm lower (time and all its iterations), and "
        "the refusal time of an unreachable target.",
    )
    plan.add_argument("--range", choices=["paper", "whole"], default="paper", dest="range_mode",
                      help="targets: the paper's 30-100 mm (default) or the whole reachable "
                      "range as the service finds it")
    plan.add_argument("--terrain", action="append", dest="terrains", metavar="NAME",
                      help="terrain to benchmark (repeatable; default: rigid and poppy_seeds)")
    plan.add_argument("--repeats", type=int_in_range(1, 1000), default=3, metavar="R",
                      help="solves per target for the medians (default 3)")
    plan.add_argument("--nodes", type=int_in_range(*NODES_PER_PHASE_RANGE),
                      default=nlp.DEFAULT_NODES_PER_PHASE, metavar="N",
                      help="nodes per phase (default 31)")
    plan.add_argument("--no-plan", action="store_true",
                      help="skip the whole-plan column (verify + correct), faster")
    plan.add_argument("--params-dir", type=Path, default=None, metavar="DIR",
                      help="directory with robot.yaml and terrains/")
    plan.add_argument("--json", action="store_true", help="print one JSON object")
    plan.set_defaults(func=run_bench_plan)
    bench.set_defaults(func=lambda args: report_error(
        "terrain-jump bench", "give a BENCHMARK: plan (`terrain-jump bench --help`)"))


def run_bench_plan(args: argparse.Namespace) -> int:
    """Run the planner benchmark."""
    from terrain_jump.errors import TerrainJumpError
    from terrain_jump.params import load_model_params, terrain_names
    from terrain_jump.planning import bench as plan_bench
    from terrain_jump.resources import default_params_dir

    params_dir = args.params_dir or default_params_dir()
    try:
        has_terrains = (params_dir / "terrains").is_dir()
    except (OSError, ValueError):  # too long, a NUL byte
        has_terrains = False
    if not has_terrains:
        return report_error("terrain-jump bench plan", f"no terrains/ directory in "
                            f"{str(params_dir)!r}")
    known = terrain_names(params_dir)
    terrains = args.terrains or ["rigid", "poppy_seeds"]
    unknown = [t for t in terrains if t not in known]
    if unknown:
        return report_error("terrain-jump bench plan", f"unknown terrain {unknown[0]!r}; "
                            f"known terrains: {', '.join(known)}")
    for terrain in terrains:  # a broken parameter file is bad input, found before any solve
        try:
            load_model_params(terrain, args.params_dir)
        except TerrainJumpError as exc:
            return report_error("terrain-jump bench plan", str(exc))

    def progress(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    result = plan_bench.run(terrains=terrains, repeats=args.repeats, params_dir=args.params_dir,
                            nodes=args.nodes, with_plan=not args.no_plan, progress=progress,
                            range_mode=args.range_mode)
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(plan_bench.format_table(result))
    return 0
