"""``terrain-jump jump``: plan a jump on the running suite and execute it on the rig.

    terrain-jump jump --height 0.06 --terrain poppy_seeds [--plugin NAME] [--dry-run] [--json]

Asks ``/plan_jump`` (``terrain_msgs/srv/PlanJump``) for the plan, sends it to
``/execute_jump`` (``terrain_msgs/action/ExecuteJump``), shows the action's
feedback while the jump runs, and prints what happened: the executor's
status and message, the streaming figures, and how high the ball rose as the
rig's camera reported it on ``/rod_track`` (the ``sim`` rig is its own camera);
with an observer running, also its apex fit (``/apex``) and the path of the
jump's bag (``/jump_bag``): ``observed_apex_height_m`` and ``bag`` in --json.

Exit codes: 0 executed (or, --dry-run, every check passed); 1 the planner or
the executor refused or failed (the message says why); 2 bad input, or no
service / action server answering within --timeout.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from terrain_jump import topics
from terrain_jump.cli.args import positive_float
from terrain_jump.cli.exits import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    report_error,
    ros_domain_problem,
)

PROG = "terrain-jump jump"
DEFAULT_TIMEOUT_S = 10.0
#: How long a jump may take on top of --timeout [s] (a whole jump through landing to
#: rest lasts about a second; a loaded machine runs the sim rig slower than real time).
EXECUTE_MARGIN_S = 60.0

DESCRIPTION = """\
Plan a jump on the running suite and execute it on the rig:

  1. asks /plan_jump for the target apex height on the terrain, like
     `terrain-jump call plan`;
  2. sends the plan to /execute_jump (terrain_msgs/action/ExecuteJump), the same
     as `ros2 action send_goal /execute_jump terrain_msgs/action/ExecuteJump
     "{plan_id: <id>}" --feedback`, and shows its progress;
  3. prints how the jump ended, the streaming figures (segments, late and
     missed ones, the buffer's lowest fill) and the hop height the rig's camera
     reported on /rod_track.

Start the suite first (`terrain-jump launch sim`, same ROS_DOMAIN_ID). Ctrl-C
cancels the jump (the rig stops in a safe state).

Exit code: 0 executed (--dry-run: every check passed), 1 the planner or the
executor refused or failed (the message says why), 2 bad input or no server
answering within --timeout."""


def _plugin_name(text: str) -> str:
    name = text.strip()
    if not name or not all(c.isalnum() or c in "_-." for c in name):
        raise argparse.ArgumentTypeError(
            f"expected a plugin name (an entry point of terrain_jump.hardware, e.g. sim), "
            f"got {text!r}")
    return name


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``jump`` subcommand."""
    parser = subparsers.add_parser(
        "jump",
        help="plan a jump on the running suite and execute it (/plan_jump, /execute_jump)",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--height", type=positive_float, required=True, metavar="METRES",
                        help="target apex height: rise of the rod at the CoM apex [m]")
    parser.add_argument("--terrain", default="", metavar="NAME",
                        help="terrain profile to plan for (default: the planner's "
                             "default_terrain); the executor refuses a plan for another "
                             "terrain than its rig's unless --allow-other-rig")
    parser.add_argument("--plugin", type=_plugin_name, default=None, metavar="NAME",
                        help="the hardware plugin the jump is meant for; the executor "
                             "refuses the goal when it runs another one (default: any)")
    parser.add_argument("--dry-run", action="store_true",
                        help="run every check of the plan on the executor, move nothing")
    parser.add_argument("--allow-other-rig", action="store_true",
                        help="execute a plan made for another terrain or parameter set "
                             "than the rig's (the paper's control group)")
    parser.add_argument("--time-limit", type=positive_float, default=0.0, metavar="S",
                        help="IPOPT wall-clock limit for the plan [s] (default: the node's)")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object (progress lines go to stderr)")
    parser.add_argument("--timeout", type=positive_float, default=DEFAULT_TIMEOUT_S,
                        metavar="S",
                        help=f"seconds to wait for /plan_jump and /execute_jump to appear "
                             f"(default {DEFAULT_TIMEOUT_S:g})")
    parser.set_defaults(func=run)
    return parser


def _error(text: str) -> int:
    return report_error(PROG, text)


def summary_of(plan: Any, target_m: float, plan_message: str, outcome: Any) -> dict[str, Any]:
    """The JSON-ready figures of one jump (``outcome``: the ExecuteOutcome, or None
    when no plan was made)."""
    from terrain_jump.ros.clients import GOAL_STATUS_NAMES, domain_id

    s: dict[str, Any] = {
        "success": bool(outcome is not None and outcome.success),
        "message": outcome.message if outcome is not None else plan_message,
        "plan_message": plan_message,
        "plan_id": plan.id if plan is not None else "",
        "terrain": plan.terrain if plan is not None else "",
        "target_apex_height_m": target_m,
        "predicted_apex_height_m": plan.predicted_apex_height_m if plan is not None else None,
        "hop_height_m": None,
        "ros_domain_id": domain_id(),
    }
    if outcome is not None:
        r = outcome.result
        s.update({
            "status": r.status, "goal_status": GOAL_STATUS_NAMES.get(outcome.goal_status, "?"),
            "hop_height_m": outcome.hop_height_m, "camera_samples": len(outcome.rod_height_m),
            "segments_sent": r.samples_sent, "late_segments": r.late_samples,
            "missed_segments": r.missed_samples, "min_buffer_fill": r.min_buffer_fill,
            "buffer_depth": r.buffer_depth, "max_lateness_s": r.max_lateness,
            "lateness_p99_s": r.lateness_p99, "duration_s": r.duration,
            "round_trip_s": outcome.round_trip_s, "feedback_messages": outcome.feedback_count,
            # The observer's: its apex fit on the camera's track, and the jump's bag.
            "observed_apex_height_m": (None if outcome.observed_apex is None
                                       else float(outcome.observed_apex.apex_height)),
            "bag": outcome.bag or None,
        })
    return s


def format_summary(s: dict[str, Any]) -> str:
    """The human-readable report of one jump."""
    lines = [f"success: {'true' if s['success'] else 'false'}", f"message: {s['message']}"]
    if s["plan_id"]:
        lines += [f"  plan id        {s['plan_id']}",
                  f"  target         {s['target_apex_height_m'] * 1e3:.2f} mm on {s['terrain']}",
                  f"  predicted apex {s['predicted_apex_height_m'] * 1e3:.2f} mm"]
    if "status" in s:
        hop = s["hop_height_m"]
        seen = ("no camera samples" if hop is None else
                f"{hop * 1e3:.2f} mm ({s['camera_samples']} camera samples on "
                f"{topics.ROD_TRACK_TOPIC})")
        lines.append(f"  status         {s['status']}")
        if s["segments_sent"]:  # something moved: what the camera saw, how streaming went
            lines += [
                f"  hop height     {seen}",
                f"  segments       {s['segments_sent']} sent, {s['late_segments']} late, "
                f"{s['missed_segments']} missed; buffer at least {s['min_buffer_fill']} of "
                f"{s['buffer_depth']}",
                f"  lateness       max {s['max_lateness_s'] * 1e3:.2f} ms, p99 "
                f"{s['lateness_p99_s'] * 1e3:.2f} ms; streaming {s['duration_s']:.2f} s",
            ]
        if s.get("observed_apex_height_m") is not None:
            lines.append(f"  observed apex  {s['observed_apex_height_m'] * 1e3:.2f} mm "
                         f"(the observer's fit on {topics.APEX_TOPIC})")
        if s.get("bag"):
            lines.append(f"  bag            {s['bag']}")
        if s["status"] == "rejected" and "made for" in s["message"]:
            lines.append("  (--allow-other-rig executes a plan made for another terrain or "
                         "parameter set)")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``terrain-jump jump``."""
    domain_problem = ros_domain_problem()
    if domain_problem:
        return _error(domain_problem)
    terrain = args.terrain.strip()
    from terrain_jump.suite import workspace

    try:
        workspace.ensure_ros_environment()  # re-executes this process when needed
    except workspace.WorkspaceNotBuiltError as exc:
        return _error(str(exc))
    from terrain_jump.ros.clients import (
        ExecuteJumpClient,
        NoServiceError,
        PlanJumpClient,
        answer_timeout_s,
    )

    def progress(text: str) -> None:
        print(f"[jump] {text}", file=sys.stderr if args.json else sys.stdout, flush=True)

    try:
        planner, executor = PlanJumpClient(), ExecuteJumpClient()
    except Exception as exc:  # rclpy refusing the domain id, etc.
        return _error(f"cannot start a ROS client: {type(exc).__name__}: {exc}")
    try:
        try:
            planner.wait_for_service(args.timeout)
            executor.wait_for_server(args.timeout)
        except NoServiceError as exc:
            return _error(str(exc))
        progress(f"asking {topics.PLAN_JUMP_SERVICE} for {args.height * 1e3:.1f} mm on "
                 f"{terrain or 'the default terrain'} ...")
        try:
            answer = planner.call(
                planner.request(args.height, terrain, time_limit=args.time_limit),
                answer_timeout_s(args.timeout, args.time_limit))
        except NoServiceError as exc:
            return _error(str(exc))
        plan = answer.plan() if answer.success else None
        if plan is None:
            summary = summary_of(None, args.height, answer.message, None)
        else:
            progress(f"planned {plan.id}: predicted apex {plan.predicted_apex_height_m * 1e3:.2f}"
                     f" mm; {'checking' if args.dry_run else 'executing'} on "
                     f"{topics.EXECUTE_JUMP_ACTION} ...")
            goal = executor.goal(answer.response.plan, dry_run=args.dry_run,
                                 allow_other_rig=args.allow_other_rig, plugin=args.plugin or "")
            shown = [-1]

            def on_feedback(fb: Any) -> None:
                step = int(fb.progress * 10)  # a line every 10 %
                if step > shown[0]:
                    shown[0] = step
                    progress(f"  {fb.progress * 100:5.1f} %  t = {fb.elapsed * 1e3:6.1f} ms  "
                             f"z_d {fb.commanded_position * 1e3:+7.2f} mm  measured "
                             f"{fb.measured_position * 1e3:+7.2f} mm  ({fb.samples_sent} "
                             f"segments)")

            try:
                outcome = executor.execute(goal, args.timeout + EXECUTE_MARGIN_S,
                                           on_feedback=on_feedback)
            except NoServiceError as exc:
                return _error(str(exc))
            summary = summary_of(plan, args.height, answer.message, outcome)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        planner.close()
        executor.close()
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(format_summary(summary))
    return EXIT_OK if summary["success"] else EXIT_FAILED


