"""``terrain-jump plan``: plan one jump offline (no ROS), verified by simulation."""

from __future__ import annotations

import argparse
import json
from typing import Any

from terrain_jump.cli.args import (
    add_cache_argument,
    add_terrain_arguments,
    check_terrain_arguments,
    height_m,
    output_path,
    time_limit_s,
)
from terrain_jump.cli.exits import EXIT_FAILED, EXIT_OK, report_error
from terrain_jump.errors import TerrainJumpError
from terrain_jump.params import load_model_params
from terrain_jump.plan import plan_summary, save_plan
from terrain_jump.planning.outcome import PlanStatus
from terrain_jump.planning.request import OFFLINE_TIME_LIMIT_S, PlanRequest
from terrain_jump.planning.service import PlanningService
from terrain_jump.resources import default_params_dir

PROG = "terrain-jump plan"


def add_parser(subparsers: Any) -> None:
    """Register ``plan``."""
    plan = subparsers.add_parser(
        "plan",
        help="plan one jump (collocation NLP + IPOPT, verified by simulation)",
        description="Plan the open-loop actuator command for a jump whose rod rises HEIGHT "
        "metres at the CoM apex. The plan is verified by forward simulation and corrected "
        "for the collocation error. Warm-starts from the on-disk solution cache unless "
        "--cold. Exit code: 0 planned, 1 no plan (unreachable, solver failed), 2 bad input.",
    )
    add_terrain_arguments(plan)
    plan.add_argument("--height", type=height_m, required=True, metavar="METRES",
                      help="target apex height: rise of the rod at the CoM apex [m]")
    plan.add_argument("--out", type=output_path, metavar="PLAN.json",
                      help="write the plan (what `terrain-jump simulate` executes)")
    plan.add_argument("--cold", action="store_true",
                      help="start from zeros, as the paper did (ignore the solution cache)")
    plan.add_argument("--time-limit", type=time_limit_s, default=OFFLINE_TIME_LIMIT_S,
                      metavar="S", help="IPOPT wall-clock limit per solve [s] "
                      f"(default {OFFLINE_TIME_LIMIT_S:g})")
    add_cache_argument(plan)
    plan.set_defaults(func=run_plan)


def run_plan(args: argparse.Namespace) -> int:
    """Plan one jump and report it."""
    problem = check_terrain_arguments(args)
    if problem:
        return report_error(PROG, problem)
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
        return report_error(PROG, str(exc))
    if response.status.refused and response.status is not PlanStatus.OUT_OF_RANGE:
        return report_error(PROG, response.message)  # a bad request: bad input, exit 2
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
