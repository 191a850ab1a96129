"""``terrain-jump plan`` and ``terrain-jump sweep``: plan jumps offline (no ROS)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from terrain_jump.cli.args import int_in_range, positive_float
from terrain_jump.errors import TerrainJumpError
from terrain_jump.params import load_model_params, terrain_names
from terrain_jump.plan import Plan, plan_summary, save_plan
from terrain_jump.planning import continuation, nlp
from terrain_jump.planning.planner import MAX_NODES, MIN_NODES
from terrain_jump.planning.request import PlanRequest
from terrain_jump.planning.service import PlanningService
from terrain_jump.resources import default_params_dir

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


def error(message: str) -> int:
    """Print a usage error the way every planning subcommand does; returns exit code 2."""
    print(f"terrain-jump: error: {message}", file=sys.stderr)
    return EXIT_USAGE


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
                        default=nlp.DEFAULT_NODES_PER_PHASE, metavar="N",
                        help=f"collocation nodes per phase (default "
                             f"{nlp.DEFAULT_NODES_PER_PHASE}, as in the paper)")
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


def add_parser(subparsers: Any) -> None:
    """Register ``plan`` and ``sweep``."""
    plan = subparsers.add_parser(
        "plan",
        help="plan one jump (collocation NLP + IPOPT, verified by simulation)",
        description="Plan the open-loop actuator command for a jump whose rod rises HEIGHT "
        "metres at the CoM apex. The plan is verified by forward simulation and corrected "
        "for the collocation error. Warm-starts from the on-disk solution cache unless "
        "--cold. Exit code: 0 planned, 1 no plan (unreachable, solver failed), 2 bad input.",
    )
    add_terrain_arguments(plan)
    plan.add_argument("--height", type=positive_float, required=True, metavar="METRES",
                      help="target apex height: rise of the rod at the CoM apex [m]")
    plan.add_argument("--out", type=Path, metavar="PLAN.json",
                      help="write the plan (what `terrain-jump simulate` executes)")
    plan.add_argument("--cold", action="store_true",
                      help="start from zeros, as the paper did (ignore the solution cache)")
    plan.add_argument("--time-limit", type=positive_float, default=5.0, metavar="S",
                      help="IPOPT wall-clock limit per solve [s] (default 5)")
    add_cache_argument(plan)
    plan.set_defaults(func=run_plan)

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
    sweep.add_argument("--out-dir", type=Path, metavar="DIR",
                       help="write each plan as DIR/<terrain>_<mm>mm.json")
    sweep.set_defaults(func=run_sweep)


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


def run_plan(args: argparse.Namespace) -> int:
    """Plan one jump and report it."""
    problem = check_terrain_arguments(args)
    if problem:
        return error(problem)
    try:
        service = PlanningService(
            params_dir=args.params_dir or default_params_dir(),
            default_terrain=args.terrain,
            default_nodes_per_phase=args.nodes,
            default_time_limit_s=args.time_limit,
            cache_dir=args.cache_dir,
        )
        response = service.plan(PlanRequest(args.height, args.terrain, args.nodes, args.cold,
                                             args.time_limit))
    except TerrainJumpError as exc:
        return error(str(exc))
    plan = response.plan
    summary: dict[str, Any] = {
        "success": response.success,
        "status": str(response.status),
        "message": response.message,
        "terrain": args.terrain,
        "target_apex_height_m": args.height,
        **plan_summary(plan),
        "total_time_s": response.total_time_s,
        "out": str(args.out) if (args.out and plan) else None,
    }
    if plan is not None and args.out:
        save_plan(plan, args.out)
    if plan is not None and args.plot:
        from terrain_jump.plots.plan import plot_plan
        from terrain_jump.simulation.simulator import simulate

        sim = simulate(load_model_params(args.terrain, args.params_dir), plan.command())
        plot_plan(plan, args.plot, simulation=sim)
        summary["plot"] = str(args.plot)
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(response.message)
        if plan is not None:
            print(f"  plan id      {plan.id}")
            print(f"  liftoff      {plan.liftoff_time_s * 1e3:.1f} ms, apex "
                  f"{plan.apex_time_s * 1e3:.1f} ms")
            print(f"  objective    {plan.objective:.5f} m^2/s (integral of squared actuator "
                  f"velocity)")
            print(f"  solver       {plan.solver_status}, {plan.iterations} iterations, "
                  f"{plan.solve_time_s * 1e3:.0f} ms IPOPT, {response.total_time_s * 1e3:.0f} ms "
                  f"total")
            if args.out:
                print(f"  written to   {args.out}")
            if args.plot:
                print(f"  plot         {args.plot}")
    return EXIT_OK if response.success else EXIT_FAILED


def run_sweep(args: argparse.Namespace) -> int:
    """Plan a range of heights by continuation."""
    problem = check_terrain_arguments(args)
    if problem:
        return error(problem)
    try:
        params = load_model_params(args.terrain, args.params_dir)
    except TerrainJumpError as exc:
        return error(str(exc))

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
