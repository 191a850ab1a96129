"""Clients of the running suite's services and actions, each on a Context of its own.

* :class:`PlanJumpClient`: ``/plan_jump`` (``terrain_msgs/srv/PlanJump``), used by
  ``terrain-jump call plan``, ``terrain-jump demo`` and ``bench/bench_service.py``;
* the ``/execute_jump`` action client (``terrain_msgs/action/ExecuteJump``) goes
  here too, with the executor node.

Each client creates its own rclpy Context without signal handlers, so it can
run in a worker thread while the launcher owns the main thread's signals.
Plans cross the wire through :mod:`terrain_jump.ros.conversions`, the same
conversion the nodes use, so a client and a node cannot disagree.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from terrain_msgs.msg import JumpPlan
from terrain_msgs.srv import PlanJump

from terrain_jump import topics
from terrain_jump.errors import TerrainJumpError
from terrain_jump.plan import Plan
from terrain_jump.planning.request import DEFAULT_TIME_LIMIT_S, SOLVES_PER_REQUEST
from terrain_jump.ros import conversions
from terrain_jump.ros.qos import plan_jump_qos


class NoServiceError(TerrainJumpError, RuntimeError):
    """No /plan_jump service appeared, or it did not answer in time."""


def domain_id(env: Mapping[str, str] = os.environ) -> int:
    """The ROS_DOMAIN_ID this process talks on (0 when unset or not a number, as ROS does)."""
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


def answer_timeout_s(timeout_s: float, time_limit_s: float) -> float:
    """How long to wait for an answer once the service is there [s].

    ``timeout_s`` plus SOLVES_PER_REQUEST time limits; a time limit of 0 (the
    node's default) counts as the planner's DEFAULT_TIME_LIMIT_S.
    """
    limit = time_limit_s if time_limit_s > 0 else DEFAULT_TIME_LIMIT_S
    return timeout_s + SOLVES_PER_REQUEST * limit


def jump_plan_to_plan(msg: JumpPlan, *, validate: bool = True) -> Plan:
    """A ``terrain_msgs/msg/JumpPlan`` as a core Plan (the nodes' own conversion)."""
    return conversions.msg_to_plan(msg, validate=validate)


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

    def plan(self) -> Plan | None:
        """The returned plan as a core :class:`terrain_jump.plan.Plan` (None on failure)."""
        if not self.response.success:
            return None
        return jump_plan_to_plan(self.response.plan)


class PlanJumpClient:
    """A /plan_jump client node on its own rclpy Context (no signal handlers).

    Safe to use from a worker thread (``terrain-jump demo`` runs the launcher
    in the main thread). ``close()`` (or ``with``) shuts its context down.
    """

    #: The service type, for building requests without importing terrain_msgs.
    PlanJump = PlanJump
    #: How long the server may be missing from the graph during a call before the call
    #: gives up on it [s].
    vanish_grace_s: float = 2.0

    def __init__(
        self, *, node_name: str = "terrain_jump_client", domain: int | None = None
    ) -> None:
        self.domain = domain_id() if domain is None else domain
        self._context = Context()
        rclpy.init(
            context=self._context, domain_id=self.domain,
            signal_handler_options=SignalHandlerOptions.NO,
        )
        self._node = rclpy.create_node(node_name, context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._client = self._node.create_client(
            PlanJump, topics.PLAN_JUMP_SERVICE, qos_profile=plan_jump_qos()
        )
        self._lock = threading.Lock()

    def __enter__(self) -> PlanJumpClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def wait_for_service(
        self,
        timeout_s: float,
        *,
        should_stop: Callable[[], bool] | None = None,
        poll_s: float = 0.1,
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
        return PlanJump.Request(
            target_apex_height=float(target_apex_height),
            terrain=str(terrain),
            nodes_per_phase=int(nodes_per_phase),
            cold_start=bool(cold_start),
            time_limit=float(time_limit),
        )

    def call(
        self, request: Any, timeout_s: float, *, should_stop: Callable[[], bool] | None = None
    ) -> CallResult:
        """Send one request and wait for its answer; NoServiceError on time-out, or
        when the server leaves the graph (for ``vanish_grace_s``) before answering.

        The round trip is measured from just before ``call_async`` to the
        moment the executor has the response here.
        """
        with self._lock:
            start = time.perf_counter()
            future = self._client.call_async(request)
            deadline = time.monotonic() + timeout_s
            gone_since: float | None = None  # when the server was last seen leaving
            while not future.done():
                now = time.monotonic()
                left = deadline - now
                # A server that died cannot answer: notice it in seconds, not at the
                # end of the whole limit (discovery may blink, so allow a grace).
                if self._client.service_is_ready():
                    gone_since = None
                elif gone_since is None:
                    gone_since = now
                vanished = gone_since is not None and now - gone_since >= self.vanish_grace_s
                if left <= 0 or vanished or (should_stop is not None and should_stop()):
                    self._client.remove_pending_request(future)
                    if vanished:
                        raise NoServiceError(
                            f"{topics.PLAN_JUMP_SERVICE} on ROS_DOMAIN_ID={self.domain} went "
                            f"away before answering (the planner node stopped or died)"
                        )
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
        """Destroy the client node and shut its context down."""
        try:
            self._executor.shutdown(timeout_sec=1.0)
            self._node.destroy_node()
        finally:
            if self._context.ok():
                rclpy.shutdown(context=self._context)
