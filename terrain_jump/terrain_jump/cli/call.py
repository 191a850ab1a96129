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

The module is also the suite's small client library (:class:`PlanJumpClient`),
used by ``terrain-jump demo`` and ``bench/bench_service.py``. rclpy is
imported only inside functions, after
:func:`terrain_jump.suite.workspace.ensure_ros_environment`.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from terrain_jump import topics
from terrain_jump.cli.args import int_in_range, positive_float
from terrain_jump.errors import TerrainJumpError
from terrain_jump.plan import plan_summary
from terrain_jump.planning.planner import MAX_NODES, MIN_NODES
from terrain_jump.planning.request import DEFAULT_TIME_LIMIT_S

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
PROG = "terrain-jump call plan"
DEFAULT_TIMEOUT_S = 10.0
#: Time a request may take on top of --timeout, in multiples of its IPOPT time
#: limit: a plan can need a few solves (corrections, a cold retry after a warm
#: start that led nowhere) plus their verification.
SOLVES_PER_REQUEST = 4


class NoServiceError(TerrainJumpError, RuntimeError):
    """No /plan_jump service appeared, or it did not answer in time."""


def domain_id(env: dict[str, str] | os._Environ[str] = os.environ) -> int:
    """The ROS_DOMAIN_ID this process talks on (0 when unset, as ROS does)."""
    text = env.get("ROS_DOMAIN_ID", "").strip()
    try:
        return int(text) if text else 0
    except ValueError:
        return 0


def no_service_message(domain: int | None = None) -> str:
    """What to say when nothing serves /plan_jump."""
    domain = domain_id() if domain is None else domain
    return (
        f"no {topics.PLAN_JUMP_SERVICE} service on ROS_DOMAIN_ID={domain} "
        f"(is `terrain-jump launch` running?)"
    )


@dataclass
class CallResult:
    """One answered request: the response, the plan and the client's timing."""

    response: Any  # terrain_msgs.srv.PlanJump.Response
    round_trip_s: float  # call_async to the response being available here

    @property
    def success(self) -> bool:
        return bool(self.response.success)

    @property
    def message(self) -> str:
        return str(self.response.message)

    def plan(self) -> Any:
        """The returned plan as a core :class:`terrain_jump.plan.Plan` (None on failure)."""
        if not self.response.success:
            return None
        return jump_plan_to_plan(self.response.plan)


def jump_plan_to_plan(msg: Any, *, validate: bool = True) -> Any:
    """A ``terrain_msgs/msg/JumpPlan`` as a core Plan.

    Uses the planner node's own conversion (``terrain_jump.ros.conversions``, in
    the workspace), so the client and the node cannot disagree; falls back to
    a field-by-field copy when that package is not importable.
    """
    try:  # (imported by name: the repo's planner_node/ dir would confuse mypy)
        conversions = importlib.import_module("terrain_jump.ros.conversions")
    except ImportError:
        return _fallback_msg_to_plan(msg, validate=validate)
    return conversions.msg_to_plan(msg, validate=validate)


# (Plan field, JumpPlan field) where the names differ (units in the core names).
_RENAMED = {
    "target_apex_height_m": "target_apex_height",
    "predicted_apex_height_m": "predicted_apex_height",
    "liftoff_time_s": "liftoff_time",
    "apex_time_s": "apex_time",
    "solve_time_s": "solve_time",
}


def _fallback_msg_to_plan(msg: Any, *, validate: bool) -> Any:
    import dataclasses

    from terrain_jump.plan import Plan

    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(Plan):
        if f.name == "stamp_unix_s":
            kwargs[f.name] = msg.stamp.sec + msg.stamp.nanosec * 1e-9
            continue
        value = getattr(msg, _RENAMED.get(f.name, f.name))
        if isinstance(value, (str, bool, int, float)):
            kwargs[f.name] = value
        else:  # sequences (array.array, lists of str)
            kwargs[f.name] = list(value)
    kwargs["iterations"] = int(kwargs["iterations"])
    plan = Plan(**kwargs)
    if validate:
        plan.validate()
    return plan


class PlanJumpClient:
    """A /plan_jump client node on its own rclpy Context (no signal handlers).

    Safe to use from a worker thread (``terrain-jump demo`` runs the launcher
    in the main thread). ``close()`` (or ``with``) shuts its context down.
    """

    def __init__(self, *, node_name: str = "terrain_jump_client", domain: int | None = None):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        PlanJump = importlib.import_module("terrain_msgs.srv").PlanJump

        self.domain = domain_id() if domain is None else domain
        self.PlanJump = PlanJump
        self._context = Context()
        rclpy.init(
            context=self._context, domain_id=self.domain,
            signal_handler_options=SignalHandlerOptions.NO,
        )
        self._node = rclpy.create_node(node_name, context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._client = self._node.create_client(PlanJump, topics.PLAN_JUMP_SERVICE)
        self._lock = threading.Lock()

    def __enter__(self) -> PlanJumpClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def wait_for_service(
        self, timeout_s: float, *, should_stop: Any = None, poll_s: float = 0.1
    ) -> None:
        """Wait until /plan_jump is served; NoServiceError after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while True:
            if self._client.service_is_ready():
                return
            if should_stop is not None and should_stop():
                raise NoServiceError("stopped while waiting for the service")
            left = deadline - time.monotonic()
            if left <= 0:
                raise NoServiceError(no_service_message(self.domain))
            self._executor.spin_once(timeout_sec=min(poll_s, left))

    def count_servers(self, settle_s: float = 0.0) -> int:
        """How many /plan_jump servers this client sees (after ``settle_s`` of discovery)."""
        deadline = time.monotonic() + settle_s
        while time.monotonic() < deadline:
            self._executor.spin_once(timeout_sec=min(0.05, max(deadline - time.monotonic(), 0)))
        return int(self._node.count_services(topics.PLAN_JUMP_SERVICE))

    def request(
        self,
        target_apex_height: float,
        terrain: str = "",
        *,
        nodes_per_phase: int = 0,
        cold_start: bool = False,
        time_limit: float = 0.0,
    ) -> Any:
        """A PlanJump request (0 / empty fields: the node's defaults)."""
        return self.PlanJump.Request(
            target_apex_height=float(target_apex_height),
            terrain=str(terrain),
            nodes_per_phase=int(nodes_per_phase),
            cold_start=bool(cold_start),
            time_limit=float(time_limit),
        )

    def call(self, request: Any, timeout_s: float, *, should_stop: Any = None) -> CallResult:
        """Send one request and wait for its answer; NoServiceError on time-out.

        The round trip is measured from just before ``call_async`` to the
        moment the executor has the response here.
        """
        with self._lock:
            start = time.perf_counter()
            future = self._client.call_async(request)
            deadline = time.monotonic() + timeout_s
            while not future.done():
                left = deadline - time.monotonic()
                if left <= 0 or (should_stop is not None and should_stop()):
                    self._client.remove_pending_request(future)
                    if left <= 0:
                        raise NoServiceError(
                            f"{topics.PLAN_JUMP_SERVICE} on ROS_DOMAIN_ID={self.domain} gave no "
                            f"answer within {timeout_s:.1f} s (the planner may still be solving)"
                        )
                    raise NoServiceError("stopped while waiting for the answer")
                self._executor.spin_once(timeout_sec=min(0.1, left))
            elapsed = time.perf_counter() - start
            return CallResult(future.result(), elapsed)

    def close(self) -> None:
        import rclpy

        try:
            self._executor.shutdown(timeout_sec=1.0)
            self._node.destroy_node()
        finally:
            if self._context.ok():
                rclpy.shutdown(context=self._context)


def answer_timeout_s(timeout_s: float, time_limit_s: float) -> float:
    """How long to wait for an answer once the service is there."""
    limit = time_limit_s if time_limit_s > 0 else DEFAULT_TIME_LIMIT_S
    return timeout_s + SOLVES_PER_REQUEST * limit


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
    plan.add_argument("--out", type=Path, metavar="PLAN.json",
                      help="write the returned plan as a plan file (`terrain-jump simulate` "
                           "executes it)")
    plan.add_argument("--json", action="store_true", help="print one JSON object")
    plan.add_argument("--timeout", type=positive_float, default=DEFAULT_TIMEOUT_S,
                      metavar="S",
                      help=f"seconds to wait for the service to appear (default "
                           f"{DEFAULT_TIMEOUT_S:g}); the answer may take this plus "
                           f"{SOLVES_PER_REQUEST} time limits")
    plan.set_defaults(func=run_plan)
    call.set_defaults(func=lambda args: _no_service_given(call))
    return call


def _no_service_given(parser: argparse.ArgumentParser) -> int:
    parser.print_help(sys.stderr)
    return EXIT_USAGE


def _error(text: str) -> int:
    print(f"{PROG}: error: {text}", file=sys.stderr)
    return EXIT_USAGE


def summary_of(result: CallResult, request: Any, plan: Any) -> dict[str, Any]:
    """The JSON-ready figures of one call (``plan``: the returned core Plan, or None)."""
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
    if args.out is not None:
        parent = args.out.expanduser().resolve().parent
        if not parent.is_dir():
            return _error(f"--out: directory {parent} does not exist")
    from terrain_jump.suite import workspace

    try:
        workspace.ensure_ros_environment()  # re-executes this process when needed
    except workspace.WorkspaceNotBuiltError as exc:
        return _error(str(exc))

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
