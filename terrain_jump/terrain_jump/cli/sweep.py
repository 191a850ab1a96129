"""``terrain-jump sweep``: plan a range of heights by continuation (no ROS)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from terrain_jump.cli.args import (
    add_terrain_arguments,
    check_terrain_arguments,
    output_path,
    parse_heights,
)
from terrain_jump.cli.exits import EXIT_FAILED, EXIT_OK, report_error
from terrain_jump.errors import TerrainJumpError
from terrain_jump.params import load_model_params
from terrain_jump.plan import Plan, save_plan
from terrain_jump.planning import continuation

PROG = "terrain-jump sweep"


def add_parser(subparsers: Any) -> None:
    """Register ``sweep``."""
    sweep = subparsers.add_parser(
        "sweep",
        help="plan a range of heights by continuation and compare the strategies",
        description="Plan every target height in turn, each warm-started from its neighbour "
        "(continuation), print a table and optionally draw the strategies side by side "
        "(the paper's Fig. 6). --compare-cold also solves each target from zeros and flags "
        "where that lands in another family of local optima.",
    )
    add_terrain_arguments(sweep)
    sweep.add_argument("--heights", type=parse_heights, required=True, metavar="SPEC",
                       help="START:STOP:STEP in metres (STOP included), e.g. 0.03:0.10:0.005, "
                            "or a comma-separated list")
    sweep.add_argument("--compare-cold", action="store_true",
                       help="also solve every target from zeros and compare objectives")
    sweep.add_argument("--out-dir", type=output_path, metavar="DIR",
                       help="write each plan as DIR/<terrain>_<mm>mm.json")
    sweep.set_defaults(func=run_sweep)


def run_sweep(args: argparse.Namespace) -> int:
    """Plan a range of heights by continuation."""
    problem = check_terrain_arguments(args)
    if problem:
        return report_error(PROG, problem)
    try:
        params = load_model_params(args.terrain, args.params_dir)
    except TerrainJumpError as exc:
        return report_error(PROG, str(exc))

    def progress(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    entries = continuation.sweep(params, args.heights, nodes_per_phase=args.nodes,
                                 compare_cold=args.compare_cold, progress=progress)
    rows = []
    plans: list[Plan] = []
    for e in entries:
        plan = e.outcome.plan
        row: dict[str, Any] = {
            "target_apex_height_m": e.target_m,
            "success": e.outcome.success,
            "message": e.outcome.message,
            "predicted_apex_height_m": plan.predicted_apex_height_m if plan else None,
            "objective": plan.objective if plan else None,
            "iterations": e.outcome.iterations,
            "solve_time_s": e.outcome.solve_time_s,
            "peak_motor_force_n": max(abs(f) for f in plan.motor_force) if plan else None,
            "max_actuator_stroke_m": (
                max(abs(m - r) for m, r in zip(plan.z_m, plan.z_r)) if plan else None
            ),
            "liftoff_time_s": plan.liftoff_time_s if plan else None,
        }
        if e.cold is not None:
            row["cold_objective"] = e.cold.plan.objective if e.cold.plan else None
            row["cold_solve_time_s"] = e.cold.solve_time_s
            row["cold_other_family"] = e.other_family
        rows.append(row)
        if plan is not None:
            plans.append(plan)
            if args.out_dir:
                save_plan(plan, args.out_dir / f"{args.terrain}_{e.target_m * 1e3:.1f}mm.json")
    if args.plot and plans:
        from terrain_jump.plots.plan import plot_sweep

        plot_sweep({args.terrain: plans}, args.plot)
    failed = [r for r in rows if not r["success"]]
    if args.json:
        print(json.dumps({"terrain": args.terrain, "nodes_per_phase": args.nodes,
                          "plans": rows, "failed": len(failed)}, indent=1))
    else:
        head = (f"{'target mm':>9} {'ok':>3} {'pred mm':>8} {'objective':>10} {'iters':>5} "
                f"{'solve ms':>8} {'|F|max N':>8} {'stroke mm':>9} {'liftoff ms':>10}")
        if args.compare_cold:
            head += f" {'cold obj':>10} {'family':>8}"
        print(head)
        for r in rows:
            ok = r["success"]
            line = (f"{r['target_apex_height_m'] * 1e3:9.1f} {'yes' if ok else 'NO':>3} "
                    + (f"{r['predicted_apex_height_m'] * 1e3:8.2f} {r['objective']:10.5f} "
                       f"{r['iterations']:5d} {r['solve_time_s'] * 1e3:8.0f} "
                       f"{r['peak_motor_force_n']:8.1f} {r['max_actuator_stroke_m'] * 1e3:9.1f} "
                       f"{r['liftoff_time_s'] * 1e3:10.1f}" if ok else f"  {r['message']}"))
            if args.compare_cold and ok:
                cold = r.get("cold_objective")
                line += (f" {cold:10.5f} {'OTHER' if r['cold_other_family'] else 'same':>8}"
                         if cold is not None else f" {'failed':>10}")
            print(line)
        if args.plot and plans:
            print(f"plot: {args.plot}")
    return EXIT_OK if not failed else EXIT_FAILED
