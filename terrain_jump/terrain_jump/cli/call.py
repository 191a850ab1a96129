"""``terrain-jump call plan``: ask the running planner node for a jump over DDS.

    terrain-jump call plan --height 0.06 --terrain poppy_seeds [--out PLAN.json] [--json]

The ``terrain-jump`` equivalent of
``ros2 service call /plan_jump terrain_msgs/srv/PlanJump "{target_apex_height: 0.06, ...}"``
for machines without ros2cli: it sends one ``terrain_msgs/srv/PlanJump``
request to ``/plan_jump`` (on ``$ROS_DOMAIN_ID``) and reports the answer, with
the round-trip time of the request as this client saw it.

Exit codes: 0 planned; 1 the planner answered ``success: false`` (the message
says why: unreachable target, unknown terrain, busy, time limit...); 2 bad
input, or no ``/plan_jump`` service answered within ``--timeout``.

The client itself (:class:`terrain_jump.ros.clients.PlanJumpClient`) is imported
only when the subcommand runs, after
:func:`terrain_jump.suite.workspace.ensure_ros_environment`: the rest of the
CLI never loads rclpy.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING, Any

from terrain_jump import topics
from terrain_jump.cli.args import check_outputs, int_in_range, output_path, positive_float
from terrain_jump.cli.exits import (
    EXIT_FAILED,
    EXIT_OK,
    EXIT_USAGE,
    report_error,
    ros_domain_problem,
)
from terrain_jump.plan import plan_summary
from terrain_jump.planning.request import MAX_NODES, MIN_NODES, SOLVES_PER_REQUEST

if TYPE_CHECKING:
    from terrain_jump.ros.clients import CallResult

PROG = "terrain-jump call plan"
DEFAULT_TIMEOUT_S = 10.0


# --- the subcommand ------------------------------------------------------------


DESCRIPTION = """\
Call the running planner's /plan_jump service (terrain_msgs/srv/PlanJump) over
DDS on $ROS_DOMAIN_ID, like

  ros2 service call /plan_jump terrain_msgs/srv/PlanJump \\
      "{target_apex_height: 0.06, terrain: poppy_seeds}"

and print the outcome: success and message, the predicted apex, IPOPT's
iterations and solve time, and the request's round trip as seen here.
Start the suite first (`terrain-jump launch`, same ROS_DOMAIN_ID).

Exit code: 0 planned, 1 the planner refused or failed (success: false, the
message says why), 2 bad input or no service answering within --timeout.
"""


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``call`` (with its one service, ``plan``)."""
    call = subparsers.add_parser(
        "call",
        help="call a service of the running suite (plan: /plan_jump)",
        description="Call a service of the running suite over DDS (ROS_DOMAIN_ID as set).",
    )
    services = call.add_subparsers(dest="service", metavar="SERVICE")
    plan = services.add_parser(
        "plan",
        help="ask the running planner node for a jump (/plan_jump)",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    plan.add_argument("--height", type=positive_float, required=True, metavar="METRES",
                      help="target apex height: rise of the rod at the CoM apex [m]")
    plan.add_argument("--terrain", default="", metavar="NAME",
                      help="terrain profile (default: the node's default_terrain)")
    plan.add_argument("--nodes", type=int_in_range(MIN_NODES, MAX_NODES,
                                                   zero_means="the node's default"),
                      default=0, metavar="N",
                      help="collocation nodes per phase (default 0: the node's default, 31)")
    plan.add_argument("--cold", action="store_true",
                      help="cold start from zeros, as the paper did (ignore the node's cache)")
    plan.add_argument("--time-limit", type=positive_float, default=0.0, metavar="S",
                      help="IPOPT wall-clock limit for this solve [s] (default: the node's)")
    plan.add_argument("--out", type=output_path, metavar="PLAN.json",
                      help="write the returned plan as a plan file (`terrain-jump simulate` "
                           "executes it)")
    plan.add_argument("--json", action="store_true", help="print one JSON object")
    plan.add_argument("--timeout", type=positive_float, default=DEFAULT_TIMEOUT_S,
                      metavar="S",
                      help=f"seconds to wait for the service to appear (default "
                           f"{DEFAULT_TIMEOUT_S:g}); the answer may take this plus "
                           f"{SOLVES_PER_REQUEST} time limits (a request can need several "
                           f"solves)")
    plan.set_defaults(func=run_plan)
    call.set_defaults(func=lambda args: _no_service_given(call))
    return call


def _no_service_given(parser: argparse.ArgumentParser) -> int:
    parser.print_help(sys.stderr)
    return EXIT_USAGE


def _error(text: str) -> int:
    return report_error(PROG, text)


def summary_of(result: CallResult, request: Any, plan: Any) -> dict[str, Any]:
    """The JSON-ready figures of one call (``plan``: the returned core Plan, or None)."""
    from terrain_jump.ros.clients import domain_id

    return {
        "success": result.success,
        "message": result.message,
        "terrain": plan.terrain if plan is not None else request.terrain,
        "target_apex_height_m": request.target_apex_height,
        **plan_summary(plan),
        "round_trip_s": result.round_trip_s,
        "service": topics.PLAN_JUMP_SERVICE,
        "ros_domain_id": domain_id(),
    }


def format_summary(s: dict[str, Any]) -> str:
    """The human-readable report of one call."""
    lines = [f"success: {'true' if s['success'] else 'false'}", f"message: {s['message']}"]
    if s["success"]:
        warm = s["warm_start_from"] or "cold start (zeros)"
        lines += [
            f"  plan id        {s['plan_id']}",
            f"  terrain        {s['terrain']}",
            f"  target         {s['target_apex_height_m'] * 1e3:.2f} mm",
            f"  predicted apex {s['predicted_apex_height_m'] * 1e3:.2f} mm",
            f"  solver         {s['solver_status']}, {s['iterations']} iterations, "
            f"{s['solve_time_s'] * 1e3:.1f} ms IPOPT",
            f"  started from   {warm}",
            f"  samples        {s['samples']} (liftoff {s['liftoff_time_s'] * 1e3:.1f} ms, "
            f"apex {s['apex_time_s'] * 1e3:.1f} ms)",
        ]
    lines.append(
        f"  round trip     {s['round_trip_s'] * 1e3:.1f} ms (request to response over DDS, "
        f"ROS_DOMAIN_ID={s['ros_domain_id']})"
    )
    if s.get("out"):
        lines.append(f"  plan written   {s['out']}")
    return "\n".join(lines)


def run_plan(args: argparse.Namespace) -> int:
    """Entry point of ``terrain-jump call plan``."""
    domain_problem = ros_domain_problem()
    if domain_problem:
        return _error(domain_problem)
    out_problem = check_outputs(args)  # before any DDS traffic: no plan asked for in vain
    if out_problem:
        return _error(out_problem)
    from terrain_jump.suite import workspace

    try:
        workspace.ensure_ros_environment()  # re-executes this process when needed
    except workspace.WorkspaceNotBuiltError as exc:
        return _error(str(exc))
    from terrain_jump.ros.clients import NoServiceError, PlanJumpClient, answer_timeout_s

    try:
        client = PlanJumpClient()
    except Exception as exc:  # rclpy refusing the domain id, etc.
        return _error(f"cannot start a ROS client: {type(exc).__name__}: {exc}")
    try:
        req = client.request(
            args.height, args.terrain, nodes_per_phase=args.nodes, cold_start=args.cold,
            time_limit=args.time_limit,
        )
        try:
            client.wait_for_service(args.timeout)
            result = client.call(req, answer_timeout_s(args.timeout, args.time_limit))
        except NoServiceError as exc:
            return _error(str(exc))
        except KeyboardInterrupt:
            print(f"{PROG}: interrupted", file=sys.stderr)
            return 130
        plan = None
        if result.success:
            try:
                plan = result.plan()
            except Exception as exc:  # a plan this client cannot use
                return _error(f"the service returned a plan that is not executable: {exc}")
        summary = summary_of(result, req, plan)
        summary["out"] = None
        if plan is not None and args.out is not None:
            from terrain_jump.plan import save_plan

            summary["out"] = str(save_plan(plan, args.out))
    finally:
        client.close()
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(format_summary(summary))
    return EXIT_OK if summary["success"] else EXIT_FAILED
