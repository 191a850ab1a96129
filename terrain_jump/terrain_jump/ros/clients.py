"""Clients of the running suite's services and actions, each on a Context of its own.

* :class:`PlanJumpClient`: ``/plan_jump`` (``terrain_msgs/srv/PlanJump``), used by
  ``terrain-jump call plan``, ``terrain-jump demo`` and ``bench/bench_service.py``;
* :class:`ExecuteJumpClient`: the ``/execute_jump`` action
  (``terrain_msgs/action/ExecuteJump``), with what the rig's camera published on
  ``/rod_track`` during the jump; used by ``terrain-jump jump`` and the demo.

Each client creates its own rclpy Context without signal handlers, so it can
run in a worker thread while the launcher owns the main thread's signals.
Plans cross the wire through :mod:`terrain_jump.ros.conversions`, the same
conversion the nodes use, so a client and a node cannot disagree.
"""

from __future__ import annotations

import os
import threading
import time
import uuid
import weakref
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Self

import rclpy
from action_msgs.msg import GoalStatus, GoalStatusArray
from rclpy.action import ActionClient
from rclpy.action.client import ClientGoalHandle
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_action_status_default
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String
from terrain_msgs.action import ExecuteJump
from terrain_msgs.msg import ApexObservation, JumpPlan, RodTrackBatch
from terrain_msgs.srv import PlanJump
from unique_identifier_msgs.msg import UUID

from terrain_jump import topics
from terrain_jump.errors import TerrainJumpError
from terrain_jump.plan import Plan
from terrain_jump.planning.request import DEFAULT_TIME_LIMIT_S, SOLVES_PER_REQUEST
from terrain_jump.ros import conversions
from terrain_jump.ros.qos import plan_jump_qos, qos_profile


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


class _OwnContextClient:
    """A client node on an rclpy Context of its own, without signal handlers, spun by its
    own executor; ``close()`` (or ``with``) destroys it and shuts the context down."""

    def __init__(self, node_name: str, domain: int | None) -> None:
        self.domain = domain_id() if domain is None else domain
        self._context = Context()
        rclpy.init(
            context=self._context, domain_id=self.domain,
            signal_handler_options=SignalHandlerOptions.NO,
        )
        self._node = rclpy.create_node(node_name, context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _destroy_entities(self) -> None:
        """What a subclass made on the node that must go before it (an action client)."""

    def close(self) -> None:
        """Destroy the client node and shut its context down."""
        try:
            self._destroy_entities()
            self._executor.shutdown(timeout_sec=1.0)
            self._node.destroy_node()
        finally:
            if self._context.ok():
                rclpy.shutdown(context=self._context)


class PlanJumpClient(_OwnContextClient):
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
        super().__init__(node_name, domain)
        self._client = self._node.create_client(
            PlanJump, topics.PLAN_JUMP_SERVICE, qos_profile=plan_jump_qos()
        )
        self._lock = threading.Lock()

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


# --- /execute_jump -------------------------------------------------------------------

#: GoalStatus code -> word, for messages.
GOAL_STATUS_NAMES = {
    GoalStatus.STATUS_UNKNOWN: "unknown", GoalStatus.STATUS_ACCEPTED: "accepted",
    GoalStatus.STATUS_EXECUTING: "executing", GoalStatus.STATUS_CANCELING: "canceling",
    GoalStatus.STATUS_SUCCEEDED: "succeeded", GoalStatus.STATUS_CANCELED: "canceled",
    GoalStatus.STATUS_ABORTED: "aborted",
}


def no_executor_message(domain: int | None = None) -> str:
    """What to say when nothing serves /execute_jump."""
    domain = domain_id() if domain is None else domain
    return (
        f"no {topics.EXECUTE_JUMP_ACTION} action server on ROS_DOMAIN_ID={domain} "
        f"(is `terrain-jump launch` running, with the executor?)"
    )


@dataclass
class ExecuteOutcome:
    """One finished /execute_jump goal and what the camera saw meanwhile."""

    result: Any  # terrain_msgs.action.ExecuteJump.Result
    goal_status: int  # action_msgs/GoalStatus code
    round_trip_s: float  # goal sent to result here
    rod_time_s: list[float]  # /rod_track samples of this plan [s since the start of motion]
    rod_height_m: list[float]  # [m] above the rest height
    feedback_count: int = 0
    observed_apex: Any = None  # the observer's ApexObservation of this plan (None: none seen)
    bag: str = ""  # the observer's bag of this jump ("": none announced)

    @property
    def success(self) -> bool:
        return bool(self.result.success)

    @property
    def message(self) -> str:
        return str(self.result.message)

    @property
    def hop_height_m(self) -> float | None:
        """Highest rise of the ball the camera reported during the jump (None: no samples)."""
        return max(self.rod_height_m) if self.rod_height_m else None


#: How long a goal's (or a finished goal's result) response may lag its status before
#: the client takes it as lost [s].
RESPONSE_GRACE_S = 3.0
#: How long a goal may go without an answer and unlisted before the client takes the
#: request as lost and sends it again (then twice as long, and so on) [s].
GOAL_RESEND_S = 2.0
#: How long an apex may trail its jump's bag on arrival before the client takes it that
#: the observer found none [s] (the observer publishes the apex first).
APEX_AFTER_BAG_S = 0.5
_TERMINAL_STATUSES = (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_CANCELED,
                      GoalStatus.STATUS_ABORTED)


class ExecuteJumpClient(_OwnContextClient):
    """An /execute_jump action client on its own rclpy Context (no signal handlers),
    listening to /rod_track so it can say how high the rig hopped.

    ``close()`` (or ``with``) shuts its context down.
    """

    ExecuteJump = ExecuteJump
    #: How long the server may be missing from the graph during a goal before the client
    #: gives up on it [s]. Longer than the planner client's: the graph of a loaded
    #: machine has been seen to miss a running server for over 2 s during a jump.
    vanish_grace_s: float = 5.0

    def __init__(
        self, *, node_name: str = "terrain_jump_executor_client", domain: int | None = None
    ) -> None:
        super().__init__(node_name, domain)
        self._client = ActionClient(self._node, ExecuteJump, topics.EXECUTE_JUMP_ACTION)
        # The goals the server lists on its status topic (goal id bytes -> status), to
        # recover from a lost goal or result response (see execute()).
        self._listed: dict[bytes, int] = {}
        self._status_sub = self._node.create_subscription(
            GoalStatusArray, f"{topics.EXECUTE_JUMP_ACTION}/_action/status", self._on_status,
            qos_profile_action_status_default,
        )
        self._tracks: list[Any] = []
        self._track_sub = self._node.create_subscription(
            RodTrackBatch, topics.ROD_TRACK_TOPIC, self._tracks.append,
            qos_profile(topics.ROD_TRACK_QOS),
        )
        # The observer's apex and bag of each jump (when an observer runs).
        self._apexes: list[Any] = []
        self._bags: list[str] = []
        self._apex_sub = self._node.create_subscription(
            ApexObservation, topics.APEX_TOPIC, self._apexes.append,
            qos_profile(topics.APEX_QOS),
        )
        self._bag_sub = self._node.create_subscription(
            String, topics.JUMP_BAG_TOPIC, lambda msg: self._bags.append(str(msg.data)),
            qos_profile(topics.JUMP_BAG_QOS),
        )

    def _on_status(self, msg: Any) -> None:
        for status in msg.status_list:
            self._listed[bytes(status.goal_info.goal_id.uuid)] = int(status.status)

    def wait_for_server(
        self, timeout_s: float, *, should_stop: Callable[[], bool] | None = None,
        camera_wait_s: float = 2.0,
    ) -> None:
        """Wait until /execute_jump is served (NoServiceError after ``timeout_s``), then
        up to ``camera_wait_s`` for the executor's /rod_track publisher, so the camera's
        first samples of the jump are not lost to discovery."""
        deadline = time.monotonic() + timeout_s
        while not self._client.server_is_ready():
            if should_stop is not None and should_stop():
                raise NoServiceError("stopped while waiting for the action server")
            left = deadline - time.monotonic()
            if left <= 0:
                raise NoServiceError(no_executor_message(self.domain))
            self._executor.spin_once(timeout_sec=min(0.1, left))
        camera_deadline = time.monotonic() + camera_wait_s
        while (self._track_sub.get_publisher_count() == 0
               and time.monotonic() < camera_deadline):
            self._executor.spin_once(timeout_sec=0.05)

    def wait_for_observer(self, timeout_s: float, *,
                          should_stop: Callable[[], bool] | None = None) -> None:
        """Wait until an observer publishes /apex and /jump_bag (NoServiceError after
        ``timeout_s``): a goal sent before would find no observer, and get no bag."""
        deadline = time.monotonic() + timeout_s
        while (self._apex_sub.get_publisher_count() == 0
               or self._bag_sub.get_publisher_count() == 0):
            if should_stop is not None and should_stop():
                raise NoServiceError("stopped while waiting for the observer")
            left = deadline - time.monotonic()
            if left <= 0:
                raise NoServiceError(f"no observer publishes {topics.APEX_TOPIC} and "
                                     f"{topics.JUMP_BAG_TOPIC} on ROS_DOMAIN_ID={self.domain}")
            self._executor.spin_once(timeout_sec=min(0.1, left))

    def goal(
        self, plan: JumpPlan | None = None, *, plan_id: str = "", dry_run: bool = False,
        allow_other_rig: bool = False, plugin: str = "",
    ) -> Any:
        """An ExecuteJump goal: a plan message, or the id of the latest on /jump_plan."""
        return ExecuteJump.Goal(
            plan=plan if plan is not None else JumpPlan(), plan_id=str(plan_id),
            dry_run=bool(dry_run), allow_other_rig=bool(allow_other_rig), plugin=str(plugin),
        )

    def _wait_step(self, deadline: float, should_stop: Callable[[], bool] | None,
                   what: str) -> None:
        """One bounded spin while waiting for ``what``; NoServiceError when the server has
        left the graph for ``vanish_grace_s`` (discovery may blink), at the deadline, or
        when ``should_stop()``."""
        now = time.monotonic()
        if self._server_listed():
            self._gone_since = None
        elif self._gone_since is None:
            self._gone_since = now
        elif now - self._gone_since >= self.vanish_grace_s:
            self._gone_since = None
            raise NoServiceError(
                f"{topics.EXECUTE_JUMP_ACTION} on ROS_DOMAIN_ID={self.domain} went away "
                f"before {what} (the executor node stopped or died)")
        if now >= deadline:
            raise NoServiceError(
                f"{topics.EXECUTE_JUMP_ACTION} on ROS_DOMAIN_ID={self.domain}: {what} did not "
                f"come in time")
        if should_stop is not None and should_stop():
            raise NoServiceError(f"stopped while waiting for {what}")
        self._executor.spin_once(timeout_sec=0.05)

    _gone_since: float | None = None

    def _server_listed(self) -> bool:
        """Whether the graph lists the server: all its endpoints, or at least its result
        service (the one a pending goal's answer comes from)."""
        if self._client.server_is_ready():
            return True
        return bool(self._node.count_services(f"{topics.EXECUTE_JUMP_ACTION}/_action/get_result"))

    def execute(
        self,
        goal: Any,
        timeout_s: float,
        *,
        on_feedback: Callable[[Any], None] | None = None,
        should_stop: Callable[[], bool] | None = None,
        cancel_after_s: float | None = None,
        observer_wait_s: float = 5.0,
    ) -> ExecuteOutcome:
        """Send a goal and wait for its result (NoServiceError on time-out or when the
        server vanishes). KeyboardInterrupt or ``cancel_after_s`` (since acceptance)
        cancel the goal and still wait for its (canceled) result."""
        feedbacks = [0]

        def feedback(msg: Any) -> None:
            feedbacks[0] += 1
            if on_feedback is not None:
                on_feedback(msg.feedback)

        start = time.perf_counter()
        deadline = time.monotonic() + timeout_s
        del self._tracks[:]
        del self._apexes[:], self._bags[:]
        goal_id = UUID(uuid=list(uuid.uuid4().bytes))
        key = bytes(goal_id.uuid)
        handle = self._accepted_handle(goal, goal_id, feedback, deadline, should_stop)
        accepted_at = time.monotonic()
        result_future = handle.get_result_async()
        asked_at = accepted_at
        canceled = False
        while not result_future.done():
            try:
                now = time.monotonic()
                since_s = now - accepted_at
                due = cancel_after_s is not None and since_s >= cancel_after_s
                if due and not canceled:
                    canceled = True
                    handle.cancel_goal_async()
                if (self._listed.get(key, 0) in _TERMINAL_STATUSES
                        and now - asked_at > RESPONSE_GRACE_S):
                    # The goal has ended but its result has not come: ask again (a
                    # get_result request is idempotent; its response may have been lost).
                    result_future = handle.get_result_async()
                    asked_at = now
                self._wait_step(deadline, should_stop, "the result")
            except KeyboardInterrupt:
                if canceled:
                    raise
                canceled = True
                handle.cancel_goal_async()  # the rig stops in a safe state
        elapsed = time.perf_counter() - start
        outcome = result_future.result()
        # The camera's last batch may trail the result by a batch period.
        settle = time.monotonic() + 0.3
        while time.monotonic() < settle:
            self._executor.spin_once(timeout_sec=0.05)
        plan_id = str(outcome.result.plan_id)
        apex, bag = self._observed(plan_id, observer_wait_s if outcome.result.samples_sent
                                   else 0.0)
        times: list[float] = []
        heights: list[float] = []
        for batch in self._tracks:
            if not plan_id or batch.plan_id == plan_id:
                times.extend(float(t) for t in batch.time)
                heights.extend(float(h) for h in batch.rod_height)
        return ExecuteOutcome(outcome.result, int(outcome.status), elapsed, times, heights,
                              feedbacks[0], apex, bag)

    def _observed(self, plan_id: str, wait_s: float) -> tuple[Any, str]:
        """The observer's /apex and /jump_bag of ``plan_id``, waiting up to ``wait_s`` when
        an observer publishes them (no observer: (None, "") at once).

        The observer publishes a jump's apex before its bag (ObserverNode._finish), so a
        bag with no apex means the fit found none: after APEX_AFTER_BAG_S more (DDS
        delivers the two topics apart) the wait ends there, not at ``wait_s``."""
        from terrain_jump.bags.naming import bag_name_matches_plan

        deadline = time.monotonic() + wait_s
        bag_alone_since: float | None = None
        while True:
            apex = next((a for a in reversed(self._apexes) if a.plan_id == plan_id), None)
            bag = next((b for b in reversed(self._bags)
                        if bag_name_matches_plan(b, plan_id)), "")
            observer = (self._apex_sub.get_publisher_count() > 0
                        or self._bag_sub.get_publisher_count() > 0)
            now = time.monotonic()
            if bag and apex is None and bag_alone_since is None:
                bag_alone_since = now
            no_apex = bag_alone_since is not None and now - bag_alone_since >= APEX_AFTER_BAG_S
            if (apex is not None and bag) or no_apex or not observer or now >= deadline:
                return apex, bag
            self._executor.spin_once(timeout_sec=0.05)

    def _accepted_handle(self, goal: Any, goal_id: Any, feedback: Callable[[Any], None],
                         deadline: float, should_stop: Callable[[], bool] | None) -> Any:
        """Send the goal; its handle once the server accepted it (NoServiceError if it
        refused it, at the deadline, or when the server vanishes).

        Two losses to DDS discovery are recovered. A lost response: the server lists the
        goal on the status topic, the client goes on with a handle of its own. A lost
        request (rclpy's ``server_is_ready`` reads the graph, and a request written before
        the DDS writer matched the server's reader is never delivered): neither an answer
        nor the goal listed for :data:`GOAL_RESEND_S` (doubling each time), the same goal
        (same id) goes again. A server that has it already refuses the copy; the goal is
        then listed, and the client goes on with a handle of its own.
        """
        key = bytes(goal_id.uuid)
        send = self._client.send_goal_async(goal, feedback_callback=feedback,
                                            goal_uuid=goal_id)
        first_sent_at = sent_at = time.monotonic()
        resends = 0
        self._gone_since = None
        while True:
            if send.done():
                handle = send.result()
                if handle.accepted or resends == 0:
                    break
                # A refused copy: was the first request accepted after all?
                if key in self._listed:
                    return self._recovered_handle(goal_id, None)
                if time.monotonic() - sent_at > RESPONSE_GRACE_S:
                    break
            self._wait_step(deadline, should_stop, "an answer to the goal")
            now = time.monotonic()
            if key in self._listed:
                if now - first_sent_at > RESPONSE_GRACE_S:
                    # Listed (accepted) but the response did not arrive: it was lost.
                    return self._recovered_handle(goal_id, send)
            elif not send.done() and now - sent_at > GOAL_RESEND_S * 2**resends:
                self._client._remove_pending_goal_request(send)  # a late answer is ignored
                send = self._client.send_goal_async(goal, feedback_callback=feedback,
                                                    goal_uuid=goal_id)
                sent_at = now
                resends += 1
        if not handle.accepted:
            raise NoServiceError(f"{topics.EXECUTE_JUMP_ACTION} rejected the goal")
        return handle

    def _recovered_handle(self, goal_id: Any, send: Any | None) -> Any:
        """A client goal handle for an accepted goal whose response (the future ``send``;
        None when a refused copy was answered instead) was lost. rclpy has no public way
        to adopt a goal: the handle is registered as rclpy's own response handler would,
        and the pending request is dropped, so a response that does come after all is
        ignored (rclpy warns) instead of raising "Two goals were accepted with the same
        ID"."""
        response = ExecuteJump.Impl.SendGoalService.Response()
        response.accepted = True
        handle = ClientGoalHandle(self._client, goal_id, response)
        if send is not None:
            self._client._remove_pending_goal_request(send)
        self._client._goal_handles[bytes(goal_id.uuid)] = weakref.ref(handle)
        self._recovered = handle  # the client keeps only a weak reference
        return handle

    def _destroy_entities(self) -> None:
        self._client.destroy()
