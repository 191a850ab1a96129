"""The planner node: serves /plan_jump and latches the latest plan on /jump_plan.

Thin rclpy glue around ``terrain_jump.planning.service.PlanningService`` (the
core planner; no physics or optimisation here).

Threading: the /plan_jump callback runs in a ReentrantCallbackGroup on a
MultiThreadedExecutor, so a solve (up to its time limit, seconds) never blocks
the node's parameter services or anything else it serves. The core planner
solves one problem at a time: a request that arrives while another is being
solved is answered at once with ``success: false`` and a message starting
with ``busy:`` (call again when the first one has been answered). The cache
prefill (parameter ``prefill_cache``) runs in a background thread; the core
takes its solve lock per solve, so a request waits at most for the prefill's
current solve and is served between two of them.

Parameters (all declared with ranges; see params/planner_node.yaml):
``params_dir``, ``default_terrain``, ``default_nodes_per_phase``,
``default_time_limit_s``, ``cache_dir``, ``prefill_cache``. The three
``default_*`` may be changed at run time (``ros2 param set``); the others are
read-only.

The scaffolding every node shares (declaring the parameter table, refusing
unknown keys of the params file, StartupError, ``main()``'s executor and exit
codes) is :mod:`terrain_jump.ros.node`; this file is the planner's own glue.
"""

from __future__ import annotations

import sys
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import ReentrantCallbackGroup
from terrain_msgs.msg import JumpPlan
from terrain_msgs.srv import PlanJump

from terrain_jump import topics
from terrain_jump.planning.request import (
    DEFAULT_NODES_PER_PHASE,
    DEFAULT_TIME_LIMIT_S,
    NODES_PER_PHASE_RANGE,
    TIME_LIMIT_RANGE_S,
)
from terrain_jump.ros import conversions
from terrain_jump.ros.node import ParameterSpec, StartupError, SuiteNode, run_node
from terrain_jump.ros.qos import qos_profile

NODE_NAME = "planner_node"


@dataclass
class _Job:
    description: str
    started: float  # time.monotonic()


# Ranges are enforced by rclpy on the YAML too.
PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "params_dir",
        "",
        "Directory with robot.yaml and terrains/*.yaml; empty: the repository's "
        "params/ (terrain_jump.params.default_params_dir()).",
        read_only=True,
    ),
    ParameterSpec(
        "default_terrain",
        "poppy_seeds",
        "Terrain profile (file name in <params_dir>/terrains/ without .yaml) used "
        "when a request leaves `terrain` empty.",
    ),
    ParameterSpec(
        "default_nodes_per_phase",
        DEFAULT_NODES_PER_PHASE,
        "[-] Collocation nodes per phase when a request leaves nodes_per_phase 0 "
        "(the paper uses 31).",
        int_range=NODES_PER_PHASE_RANGE,
    ),
    ParameterSpec(
        "default_time_limit_s",
        DEFAULT_TIME_LIMIT_S,
        "[s] IPOPT wall-clock limit per solve when a request leaves time_limit 0.",
        float_range=TIME_LIMIT_RANGE_S,
    ),
    ParameterSpec(
        "cache_dir",
        "",
        "Solution cache directory (warm starts); empty: ~/.cache/terrain_jump.",
        read_only=True,
    ),
    ParameterSpec(
        "prefill_cache",
        False,
        "true: fill the solution cache in a background thread at start-up; "
        "requests are served between its solves.",
        read_only=True,
    ),
)


class PlannerNode(SuiteNode):
    """ROS face of the core PlanningService. Raises StartupError if it cannot run."""

    PARAMETERS = PARAMETERS  # the table above

    def __init__(self, *, node_name: str = NODE_NAME, argv: list[str] | None = None) -> None:
        super().__init__(node_name, argv=argv)  # declares PARAMETERS, refuses unknown keys

        self._state_lock = threading.Lock()  # guards _active
        self._active: _Job | None = None
        self._stopping = threading.Event()
        self._prefill_thread: threading.Thread | None = None

        self._service = self._make_planning_service()
        self._check_default_terrain()
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._publisher = self.create_publisher(
            JumpPlan, topics.JUMP_PLAN_TOPIC, qos_profile(topics.JUMP_PLAN_QOS)
        )
        self._srv = self.create_service(
            PlanJump,
            topics.PLAN_JUMP_SERVICE,
            self._on_plan_jump,
            callback_group=ReentrantCallbackGroup(),
        )
        if self.get_parameter("prefill_cache").value:
            self._prefill_thread = threading.Thread(
                target=self._prefill_loop, name="prefill_cache", daemon=True
            )
            self._prefill_thread.start()
        self.get_logger().info(
            f"ready: serving {topics.PLAN_JUMP_SERVICE}, latching plans on "
            f"{topics.JUMP_PLAN_TOPIC}; parameters from {self._params_dir}, default terrain "
            f"{self.get_parameter('default_terrain').value!r}, terrains: "
            f"{', '.join(self._service.known_terrains())}"
        )

    # -- start-up ------------------------------------------------------------
    def _make_planning_service(self) -> Any:
        try:
            from terrain_jump.planning.service import PlanningService
            from terrain_jump.resources import default_params_dir
        except ImportError as exc:
            raise StartupError(
                f"cannot import the core planner ({exc}); the node needs the terrain_jump "
                f"package with terrain_jump.planning.service and terrain_jump.params, "
                f"installed in the Python that runs this node ({sys.executable})"
            ) from exc

        params_dir_text = str(self.get_parameter("params_dir").value).strip()
        params_dir = (
            Path(params_dir_text).expanduser() if params_dir_text else default_params_dir()
        )
        if not params_dir.is_dir():
            raise StartupError(f"params_dir {str(params_dir)!r} is not a directory")
        cache_text = str(self.get_parameter("cache_dir").value).strip()
        cache_dir = Path(cache_text).expanduser() if cache_text else None
        self._params_dir = params_dir
        try:
            return PlanningService(
                params_dir=params_dir,
                default_terrain=str(self.get_parameter("default_terrain").value),
                default_nodes_per_phase=int(self.get_parameter("default_nodes_per_phase").value),
                default_time_limit_s=float(self.get_parameter("default_time_limit_s").value),
                cache_dir=cache_dir,
            )
        except Exception as exc:  # the core names the file and key
            raise StartupError(
                f"cannot set up the planner from {params_dir}: {type(exc).__name__}: {exc}"
            ) from exc

    def _check_default_terrain(self) -> None:
        terrain = str(self.get_parameter("default_terrain").value)
        reason = self._terrain_problem(terrain)
        if reason:
            raise StartupError(f"parameter default_terrain: {reason}")

    def _terrain_problem(self, terrain: str) -> str:
        known = self._service.known_terrains()
        if terrain in known:
            return ""
        return (
            f"{terrain!r} is not a terrain profile in {self._params_dir / 'terrains'} "
            f"(known: {', '.join(known) or 'none'})"
        )

    def _on_set_parameters(self, params: list[Any]) -> SetParametersResult:
        for p in params:
            if p.name == "default_terrain":
                reason = self._terrain_problem(str(p.value))
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    # -- /plan_jump ----------------------------------------------------------
    def _make_request(self, request: PlanJump.Request) -> Any:
        from terrain_jump.planning.request import PlanRequest

        terrain = request.terrain.strip() or str(self.get_parameter("default_terrain").value)
        nodes = int(request.nodes_per_phase) or int(
            self.get_parameter("default_nodes_per_phase").value
        )
        time_limit = float(request.time_limit) or float(
            self.get_parameter("default_time_limit_s").value
        )
        return PlanRequest(
            target_apex_height_m=float(request.target_apex_height),
            terrain=terrain,
            nodes_per_phase=nodes,
            cold_start=bool(request.cold_start),
            time_limit_s=time_limit,
        )

    def _busy_message(self, job: _Job) -> str:
        age = time.monotonic() - job.started
        return (
            f"busy: already planning {job.description} (for {age:.1f} s); the planner "
            f"solves one request at a time, call again when that one has been answered"
        )

    def _on_plan_jump(
        self, request: PlanJump.Request, response: PlanJump.Response
    ) -> PlanJump.Response:
        terrain = request.terrain.strip() or str(self.get_parameter("default_terrain").value)
        description = f"apex {request.target_apex_height:.4g} m on {terrain}"
        with self._state_lock:
            if self._active is not None:
                message = self._busy_message(self._active)
                self.get_logger().warning(f"plan_jump {description}: {message}")
                return conversions.plan_response(False, message, None)
            self._active = _Job(description, time.monotonic())
        try:
            return self._plan(request, description)
        except Exception as exc:  # never let a request take the node down
            self.get_logger().error(
                f"plan_jump {description}: internal error:\n{traceback.format_exc()}"
            )
            return conversions.plan_response(
                False,
                f"internal error in the planner node: {type(exc).__name__}: {exc} "
                f"(traceback in the node's log)",
                None,
            )
        finally:
            with self._state_lock:
                self._active = None

    def _plan(self, request: PlanJump.Request, description: str) -> PlanJump.Response:
        plan_request = self._make_request(request)
        result = self._service.plan(plan_request)  # never raises for a bad request
        if not result.success or result.plan is None:
            self.get_logger().warning(f"plan_jump {description}: refused: {result.message}")
            return conversions.plan_response(False, result.message, None)
        plan = result.plan
        if not plan.stamp_unix_s:
            plan.stamp_unix_s = time.time()
        response = conversions.plan_response(True, result.message, plan)
        self._publisher.publish(response.plan)
        self.get_logger().info(
            f"plan_jump {description}: {result.message} [plan {plan.id}; "
            f"{result.total_time_s:.2f} s in all, latched on {topics.JUMP_PLAN_TOPIC}]"
        )
        return response

    # -- cache prefill -------------------------------------------------------
    def _prefill_progress(self, text: str) -> None:
        self.log_info(f"prefill: {text}")

    def _prefill_loop(self) -> None:
        log = self.get_logger()
        log.info("prefill: filling the solution cache in the background")
        try:
            self._service.prefill_cache(
                progress=self._prefill_progress, should_stop=self._stopping.is_set
            )
        except Exception:
            log.error(f"prefill: failed, stopped:\n{traceback.format_exc()}")
            return
        if not self._stopping.is_set():
            self.log_info("prefill: done")

    def stop(self) -> None:
        """Stop background work (the prefill) before the node is destroyed.

        The prefill stops between two solves; wait for the current one, but
        less than the launcher's SIGINT time-out (10 s).
        """
        self._stopping.set()
        if self._prefill_thread is not None and self._prefill_thread.is_alive():
            self.log_info("stopping: waiting for the prefill's current solve")
            self._prefill_thread.join(timeout=8.0)


def main(args: list[str] | None = None) -> int:
    """Console entry point ``planner_node``; returns the exit code."""
    return run_node(lambda argv: PlannerNode(argv=argv), NODE_NAME, args)


if __name__ == "__main__":
    sys.exit(main())
