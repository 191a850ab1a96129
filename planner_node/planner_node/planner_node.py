"""The planner node: serves /plan_jump and latches the latest plan on /jump_plan.

Thin rclpy glue around ``terrain_jump.planning.service.PlanningService`` (the
core planner; no physics or optimisation here).

Threading: the /plan_jump callback runs in a ReentrantCallbackGroup on a
multi-threaded executor (``terrain_jump.ros.executors``), so a solve (up to its
time limit, seconds) never blocks the node's parameter services or anything
else it serves. Every request is
answered: the service's queue is deep (ros/qos.py: plan_jump_qos), a request is
validated first (a malformed one gets its own error, also during a solve), and
the core planner solving one problem at a time, a valid request that arrives
while another is being solved is answered at once with ``success: false`` and a
message starting with ``busy:`` (call again when the first one has been
answered). The cache prefill (parameter ``prefill_cache``) runs in a background
thread; the core takes its solve lock per solve, so a request waits at most for
the prefill's current solve and is served between two of them.

Start-up refuses (exit 1, naming file, key and reason) a robot.yaml or terrain
file that does not load (not UTF-8, a value out of range...), a cache_dir that
cannot be written, and a second planner on the same ROS domain.

Signals: SIGINT and SIGTERM (once or repeatedly) stop the solve in progress at
IPOPT's next iteration (its answer says "stopped") and the node, exit code 0
(terrain_jump.ros.node.run_node).

Time limits: a request's ``time_limit`` is bounded by ``max_time_limit_s``; it
bounds IPOPT's solves, and an answer that took longer in all says what the rest
was (building the NLP of a node count the first time, verification, the cache).

Test-only: the environment variable TERRAIN_JUMP_TEST_HOLD_FILE (TEST_HOLD_ENV)
makes a request that got past the busy check wait while the file it names
exists, so tests can hold a request open deterministically. Never set it in use.

Parameters (all declared with ranges; see params/planner_node.yaml and the
ROS-free table terrain_jump.ros.parameters.PLANNER_PARAMETERS):
``params_dir``, ``default_terrain``, ``default_nodes_per_phase``,
``default_time_limit_s``, ``max_time_limit_s``, ``cache_dir``, ``prefill_cache``,
``discovery_wait_s``.
The ``default_*`` and ``max_time_limit_s`` may be changed at run time (``ros2
param set``; refusals quote the current values); the others are read-only.

The scaffolding every node shares (declaring the parameter table, refusing
unknown keys of the params file, StartupError, ``main()``'s executor and exit
codes) is :mod:`terrain_jump.ros.node`; this file is the planner's own glue.
"""

from __future__ import annotations

import os
import sys
import tempfile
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
from terrain_jump.parameter_spec import ParameterSpec
from terrain_jump.planning.outcome import PlanStatus
from terrain_jump.planning.request import PlanRequest, RequestError, ResolvedRequest
from terrain_jump.ros import conversions
from terrain_jump.ros.node import StartupError, SuiteNode, run_node
from terrain_jump.ros.parameters import PLANNER_PARAMETERS
from terrain_jump.ros.qos import plan_jump_qos, qos_profile

NODE_NAME = "planner_node"


@dataclass
class _Job:
    description: str
    started: float  # time.monotonic()


#: The table lives in the core (ROS-free), so `terrain-jump launch --params` checks
#: overrides against it exactly as rclpy does here.
PARAMETERS: tuple[ParameterSpec, ...] = PLANNER_PARAMETERS
#: Tries, and how long each waits [s], of asking a listed /plan_jump server to answer.
PROBE_ATTEMPTS = 3
PROBE_WAIT_S = 0.7
#: How long stop() waits for the request being served to end [s] (its solve is
#: stopped at IPOPT's next iteration; building a new NLP cannot be interrupted).
STOP_WAIT_S = 0.8
#: How long stop() lets the answer of a request it stopped reach its client [s].
STOP_LINGER_S = 0.2
#: Test-only: while the file this names exists, a request that got past the busy
#: check waits before solving (tests hold a solve open with it, no sleep races).
TEST_HOLD_ENV = "TERRAIN_JUMP_TEST_HOLD_FILE"


class PlannerNode(SuiteNode):
    """ROS face of the core PlanningService. Raises StartupError if it cannot run."""

    PARAMETERS = PARAMETERS  # the table above

    def __init__(self, *, node_name: str = NODE_NAME, argv: list[str] | None = None) -> None:
        super().__init__(node_name, argv=argv)  # declares PARAMETERS, refuses unknown keys

        self._state_lock = threading.Lock()  # guards _active
        self._active: _Job | None = None
        self._idle = threading.Event()  # set while no request is being served
        self._idle.set()
        self._stopping = threading.Event()
        self._prefill_thread: threading.Thread | None = None

        # Discovery of another planner runs in the background while the files load.
        self._probe = self.create_client(PlanJump, topics.PLAN_JUMP_SERVICE,
                                         qos_profile=plan_jump_qos())
        self._probe_since = time.monotonic()
        self._service = self._make_planning_service()
        self._check_default_terrain()
        self._check_parameter_files()
        self._check_cache_dir()
        self._check_no_other_planner()
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._publisher = self.create_publisher(
            JumpPlan, topics.JUMP_PLAN_TOPIC, qos_profile(topics.JUMP_PLAN_QOS)
        )
        self._srv = self.create_service(
            PlanJump,
            topics.PLAN_JUMP_SERVICE,
            self._on_plan_jump,
            qos_profile=plan_jump_qos(),  # a deep queue: no request lost to a burst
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
            f"{', '.join(self._service.known_terrains())}; cache {self._service.cache_dir}"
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

    def _check_parameter_files(self) -> None:
        """Load robot.yaml and every terrain file now, so a broken one stops the start
        (naming file, key and reason) instead of failing every request later."""
        from terrain_jump.errors import TerrainJumpError

        files = [self._params_dir / "robot.yaml"]
        files += sorted((self._params_dir / "terrains").glob("*.yaml"))
        for path in files:
            try:
                data = path.read_bytes()
            except OSError as exc:
                raise StartupError(f"{path}: cannot read parameter file: {exc.strerror}") from exc
            try:
                data.decode("utf-8")
            except UnicodeDecodeError as exc:
                line = data[: exc.start].count(b"\n") + 1
                raise StartupError(
                    f"{path}: not UTF-8 text (byte 0x{data[exc.start]:02x} on line {line}); "
                    f"save the file as UTF-8"
                ) from exc
        for terrain in self._service.known_terrains():
            try:
                self._service.params_for(terrain)
            except TerrainJumpError as exc:  # the message names the file and the key
                raise StartupError(f"bad parameter file for terrain {terrain!r}: {exc}") from exc

    def _check_cache_dir(self) -> None:
        """Refuse a cache directory that cannot be created or written."""
        cache_dir = Path(self._service.cache_dir)
        where = f"parameter cache_dir: the solution cache {str(cache_dir)!r}"
        if cache_dir.exists() and not cache_dir.is_dir():
            raise StartupError(f"{where} is not a directory")
        try:
            cache_dir.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=cache_dir, prefix=".write_check_"):
                pass
        except OSError as exc:
            raise StartupError(
                f"{where} cannot be written: {exc.strerror or exc} (give a writable "
                f"directory, e.g. cache_dir:=/tmp/terrain_jump_cache)"
            ) from exc

    def _check_no_other_planner(self) -> None:
        """Refuse to start beside another /plan_jump server: two would share the requests."""
        probe = self._probe
        try:
            # Counted from the node's creation (the parameter files load meanwhile).
            wait_s = float(self.get_parameter("discovery_wait_s").value)
            left_s = wait_s - (time.monotonic() - self._probe_since)
            found = probe.wait_for_service(timeout_sec=max(left_s, 0.1))
            # The graph can still list a planner that was killed a moment ago: only one
            # that answers (an invalid request, refused at once) counts.
            answered = found and self._probe_answers(probe)
        finally:
            self.destroy_client(probe)
        if found and not answered:
            self.get_logger().warning(
                f"a {topics.PLAN_JUMP_SERVICE} server is listed on this domain but does not "
                f"answer (a node that just died?); starting anyway"
            )
        if answered:
            domain = os.environ.get("ROS_DOMAIN_ID", "") or "0"
            raise StartupError(
                f"another node already serves {topics.PLAN_JUMP_SERVICE} on "
                f"ROS_DOMAIN_ID={domain} (`ros2 service info {topics.PLAN_JUMP_SERVICE}`); "
                f"stop it, or start this one on another ROS_DOMAIN_ID"
            )

    def _probe_answers(self, probe: Any) -> bool:
        """Whether the server ``probe`` found answers a request (a few short tries)."""
        import rclpy

        for _ in range(PROBE_ATTEMPTS):
            future = probe.call_async(PlanJump.Request(target_apex_height=-1.0))
            rclpy.spin_until_future_complete(self, future, timeout_sec=PROBE_WAIT_S)
            if future.done():
                return True
            probe.remove_pending_request(future)
        return False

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
    def _resolve(self, request: PlanJump.Request) -> ResolvedRequest:
        """The request checked against the current parameters (defaults filled in, the
        messages quoting them); RequestError naming the field at fault."""
        max_s = float(self.get_parameter("max_time_limit_s").value)
        return PlanRequest(
            target_apex_height_m=float(request.target_apex_height),
            terrain=request.terrain.strip(),
            nodes_per_phase=int(request.nodes_per_phase),
            cold_start=bool(request.cold_start),
            time_limit_s=float(request.time_limit),
        ).resolve(
            known_terrains=self._service.known_terrains(),
            default_terrain=str(self.get_parameter("default_terrain").value),
            default_nodes_per_phase=int(self.get_parameter("default_nodes_per_phase").value),
            default_time_limit_s=float(self.get_parameter("default_time_limit_s").value),
            max_time_limit_s=max_s,
            max_time_limit_hint=f" (the node's parameter max_time_limit_s is {max_s:g} s)",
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
        # Validation first: a malformed request gets its own error, also during a solve.
        try:
            job = self._resolve(request)
        except RequestError as exc:
            self.get_logger().warning(f"plan_jump {description}: refused: {exc}")
            return conversions.plan_response(False, str(exc), None)
        if self._stopping.is_set():
            return conversions.plan_response(
                False, f"{PlanStatus.BUSY.value}: the planner node is shutting down", None
            )
        with self._state_lock:
            if self._active is not None:
                message = self._busy_message(self._active)
                self.get_logger().warning(f"plan_jump {description}: {message}")
                return conversions.plan_response(False, message, None)
            self._active = _Job(description, time.monotonic())
            self._idle.clear()
        try:
            self.get_logger().info(f"plan_jump {description}: planning")
            self._hold_for_tests()
            return self._plan(job, description)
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
                self._idle.set()

    def _hold_for_tests(self) -> None:
        """Test-only (TEST_HOLD_ENV): wait while the named file exists, so a test can
        keep a request in progress for as long as it needs, deterministically."""
        hold = os.environ.get(TEST_HOLD_ENV, "")
        if not hold:
            return
        while Path(hold).exists() and not self._stopping.is_set():
            time.sleep(0.02)

    def _plan(self, job: ResolvedRequest, description: str) -> PlanJump.Response:
        result = self._service.plan(
            PlanRequest(
                target_apex_height_m=job.target_apex_height_m, terrain=job.terrain,
                nodes_per_phase=job.nodes_per_phase, cold_start=job.cold_start,
                time_limit_s=job.time_limit_s,
            ),
            should_stop=self._stopping.is_set,
        )  # never raises for a bad request
        message = result.message
        # The limit bounds IPOPT's solves; say so when the rest (building the NLP of a
        # new node count, verification, the cache) made the answer take longer.
        if result.total_time_s > job.time_limit_s:
            message += (
                f" [{result.total_time_s:.1f} s in all: the time limit of "
                f"{job.time_limit_s:g} s bounds IPOPT's solves, not building the NLP for "
                f"a node count the first time, the verification or the cache]"
            )
        if not result.success or result.plan is None:
            self.get_logger().warning(f"plan_jump {description}: refused: {message}")
            return conversions.plan_response(False, message, None)
        plan = result.plan
        if not plan.stamp_unix_s:
            plan.stamp_unix_s = time.time()
        response = conversions.plan_response(True, message, plan)
        self._publisher.publish(response.plan)
        self.get_logger().info(
            f"plan_jump {description}: {message} [plan {plan.id}; "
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
        """Stop background work and the request being served before the node is destroyed.

        The solve in progress (a request's, or the prefill's) ends at IPOPT's next
        iteration; its answer ("stopped") is still sent, the context being up.
        """
        self._stopping.set()
        was_serving = not self._idle.is_set()
        if not self._idle.wait(timeout=STOP_WAIT_S):
            self.log_info("stopping: the request in progress did not end in time")
        elif was_serving:
            # Its answer is sent after the callback returns; give DDS a moment to
            # deliver it before the node (and its writer) is destroyed.
            time.sleep(STOP_LINGER_S)
        if self._prefill_thread is not None and self._prefill_thread.is_alive():
            self._prefill_thread.join(timeout=STOP_WAIT_S)

    @property
    def stuck(self) -> bool:
        """True when work that cannot be interrupted (building an NLP) still runs."""
        busy = not self._idle.is_set()
        return busy or (self._prefill_thread is not None and self._prefill_thread.is_alive())


def main(args: list[str] | None = None) -> int:
    """Console entry point ``planner_node``; returns the exit code."""
    built: list[PlannerNode] = []

    def factory(argv: list[str]) -> PlannerNode:
        built.append(PlannerNode(argv=argv))
        return built[-1]

    code = run_node(factory, NODE_NAME, args)
    if built and built[0].stuck:
        # A thread in work that cannot be stopped (CasADi building an NLP) would keep
        # the interpreter alive for up to a minute after "stopped": leave now.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


if __name__ == "__main__":
    sys.exit(main())
