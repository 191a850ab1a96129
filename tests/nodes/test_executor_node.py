"""The executor node in this process, over real DDS: /execute_jump on the sim rig.

The node (executor_node.ExecutorNode) runs on an isolated rclpy Context spun
by a SuiteMultiThreadedExecutor in a thread; goals go through
terrain_jump.ros.clients.ExecuteJumpClient (its own Context, as the CLI's).
The plans are real: the core planner's 60 mm on poppy seeds (the rig's
terrain) and on rigid ground. Faults come from real plugins: the sim rig with
a write that raises, and one whose write blocks (a stalled link), given to
the node by name (its ``plugin_classes``), exactly as an installed entry point.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytest.importorskip("terrain_msgs.action")

from rclpy.parameter import Parameter  # noqa: E402
from terrain_msgs.msg import ActuatorStateBatch  # noqa: E402

from suite_support import IN_PROCESS_WATCHDOG_S  # noqa: E402
from terrain_jump import topics  # noqa: E402
from terrain_jump.hardware.interface import WriteResult  # noqa: E402
from terrain_jump.hardware.sim import SimRig  # noqa: E402
from terrain_jump.params import load_model_params  # noqa: E402
from terrain_jump.plan import Plan  # noqa: E402
from terrain_jump.planning.planner import plan_jump  # noqa: E402
from terrain_jump.ros import conversions  # noqa: E402
from terrain_jump.ros.clients import ExecuteJumpClient  # noqa: E402
from terrain_jump.ros.executors import SuiteMultiThreadedExecutor  # noqa: E402
from terrain_jump.ros.node import StartupError  # noqa: E402
from terrain_jump.ros.qos import qos_profile  # noqa: E402

executor_node = pytest.importorskip("executor_node.executor_node")

#: timing: jumps on the sim rig under the executor's 0.5 s watchdog;
#: tools/run_pytest.sh runs these alone.
pytestmark = [pytest.mark.ros, pytest.mark.timing]

#: Generous: DDS discovery and a real-time jump on a loaded 2-core machine.
WAIT_S = 60.0


class RaisingSim(SimRig):
    """The sim rig whose write raises once motion has started (a driver bug)."""

    def write(self, segments: Any) -> WriteResult:
        if self._started:
            raise RuntimeError("serial port vanished (test fault)")
        return super().write(segments)


class StalledSim(SimRig):
    """The sim rig whose write blocks once motion has started (a link that hangs)
    until the emergency stop releases it, as a real driver's time-out would."""

    def on_configure(self, config: Any) -> Any:
        self.release_stall = threading.Event()
        return super().on_configure(config)

    def write(self, segments: Any) -> WriteResult:
        if self._started:
            self.release_stall.wait(timeout=20.0)
        return super().write(segments)

    def emergency_stop(self, reason: str) -> Any:
        self.release_stall.set()
        return super().emergency_stop(reason)


PLUGINS = {"raising_sim": RaisingSim, "stalled_sim": StalledSim}


@pytest.fixture(scope="module")
def plans() -> dict[str, Plan]:
    """Real plans: 60 mm on poppy seeds (the rig's terrain) and on rigid ground."""
    out = {}
    for terrain in ("poppy_seeds", "rigid"):
        outcome = plan_jump(load_model_params(terrain), 0.06, time_limit_s=30.0)
        assert outcome.plan is not None, outcome.message
        out[terrain] = outcome.plan
    return out


class Rig:
    """An executor node on its own Context, spun in a thread, and a client."""

    def __init__(self, ctx: Any, spin: Any, plugin: str, **params: Any) -> None:
        params.setdefault("watchdog_timeout_s", IN_PROCESS_WATCHDOG_S)
        overrides = [Parameter("plugin", value=plugin)]
        overrides += [Parameter(k.replace("__", "."), value=v) for k, v in params.items()]
        self.node = executor_node.ExecutorNode(
            context=ctx, argv=[], plugin_classes=PLUGINS, parameter_overrides=overrides,
        )
        self.batches: list[Any] = []
        self.listener = self.node.create_subscription(
            ActuatorStateBatch, topics.ACTUATOR_STATE_TOPIC, self.batches.append,
            qos_profile(topics.ACTUATOR_STATE_QOS),
        )
        self.executor = SuiteMultiThreadedExecutor(num_threads=4, context=ctx)
        self.executor.add_node(self.node)
        spin(self.executor)
        self.client = ExecuteJumpClient(node_name="executor_test_client")
        self.client.wait_for_server(WAIT_S)

    def run(self, plan: Plan | None = None, **goal: Any) -> Any:
        msg = conversions.plan_to_msg(plan) if plan is not None else None
        return self.client.execute(self.client.goal(msg, **goal), WAIT_S)

    def close(self) -> None:
        self.client.close()
        self.node.stop()
        self.node.destroy_node()


@pytest.fixture
def rig(ros_context: Any, spin_in_thread: Any) -> Iterator[Any]:
    """``rig(plugin, **params)``: an executor node (sim parameters as ``sim__name``)."""
    made: list[Rig] = []

    def make(plugin: str = "sim", **params: Any) -> Rig:
        made.append(Rig(ros_context, spin_in_thread, plugin, **params))
        return made[-1]

    yield make
    for r in made:
        r.close()


def test_a_jump_on_the_sim_rig_is_streamed_to_rest_and_recorded(
    rig: Any, plans: dict[str, Plan]
) -> None:
    r = rig("sim", sim__realtime=False)
    plan = plans["poppy_seeds"]
    out = r.run(plan)
    res = out.result
    assert out.success and res.status == "succeeded", res.message
    assert res.plan_id == plan.id
    # The whole command through landing to rest, in segments of the sim's 2 ms.
    assert res.samples_sent >= plan.rest_time_s / 0.002
    assert res.buffer_depth == 32 and res.missed_samples == 0
    # The camera saw the hop: within 15 % of the plan's prediction on a matched rig.
    assert out.hop_height_m is not None
    assert out.hop_height_m == pytest.approx(plan.predicted_apex_height_m, rel=0.15)
    # Actuator states were published in batches, for this plan.
    deadline = time.monotonic() + 5.0
    while not r.batches and time.monotonic() < deadline:
        time.sleep(0.05)
    mine = [b for b in r.batches if b.plan_id == plan.id]
    assert mine and sum(len(b.time) for b in mine) > 100
    assert all(len(b.time) == len(b.actuator_position) == len(b.z_d) for b in mine)
    # Each recorded command is the plan's at its time (not the sampled peak: with the sim
    # running as fast as it can, the loop's reads can step over the peak of z_d).
    t = np.concatenate([np.asarray(b.time, dtype=float) for b in mine])
    z_d = np.concatenate([np.asarray(b.z_d, dtype=float) for b in mine])
    expected, _, _ = plan.command().evaluate(t)
    assert np.max(np.abs(z_d - expected)) < 5e-5, np.max(np.abs(z_d - expected))  # 3 um seen
    assert np.ptp(t) > 0.5 * plan.command().end_time_s  # over most of the command


def test_dry_run_checks_and_moves_nothing(rig: Any, plans: dict[str, Plan]) -> None:
    r = rig("sim", sim__realtime=False)
    out = r.run(plans["poppy_seeds"], dry_run=True)
    assert out.success and out.result.status == "dry_run", out.result.message
    assert out.result.samples_sent == 0
    assert out.hop_height_m is None or out.hop_height_m < 1e-3


def test_bad_plans_are_refused_before_motion_and_the_node_keeps_serving(
    rig: Any, plans: dict[str, Plan]
) -> None:
    r = rig("sim", sim__realtime=False)
    good = plans["poppy_seeds"]
    nan = Plan(**{**good.__dict__, "z_d": [*good.z_d[:5], math.nan, *good.z_d[6:]]})
    out = r.run(nan)
    assert not out.success and out.result.status == "rejected"
    assert "nan" in out.result.message.lower(), out.result.message
    assert out.result.samples_sent == 0
    # Out of the stroke limit (27.5 mm): the command scaled up twofold.
    far = Plan(**{**good.__dict__, "z_d": [2.0 * z for z in good.z_d],
                  "zdot_d": [2.0 * v for v in good.zdot_d]})
    out = r.run(far)
    assert out.result.status == "rejected" and "stroke limit" in out.result.message
    # Made with another parameter set (a weaker drive) on the rig's terrain.
    weaker = load_model_params("poppy_seeds").scaled({"drive.peak_current_a": 0.8})
    other_set = Plan(**{**good.__dict__, "parameters_yaml": weaker.to_yaml()})
    out = r.run(other_set)
    assert out.result.status == "rejected", out.result.message
    assert "another parameter set" in out.result.message and "peak_current" in (
        out.result.message)
    # A plan for another terrain than the rig's.
    other = r.run(plans["rigid"])
    assert not other.success and other.result.status == "rejected"
    assert "rigid" in other.result.message, other.result.message
    # ... which the goal may override (checked only: a dry run).
    forced = r.run(plans["rigid"], dry_run=True, allow_other_rig=True)
    assert forced.success, forced.result.message
    # No plan at all, an id nobody published, another plugin.
    empty = r.run(None)
    assert not empty.success and "give a plan or a plan_id" in empty.result.message
    unknown = r.run(None, plan_id="no-such-plan")
    assert not unknown.success and "no-such-plan" in unknown.result.message
    wrong = r.run(good, plugin="copley")
    assert not wrong.success and "'copley'" in wrong.result.message
    assert r.run(good).success  # still serving


def test_a_goal_while_a_jump_runs_is_refused_and_cancel_stops_it_safely(
    rig: Any, plans: dict[str, Plan]
) -> None:
    r = rig("sim")  # real time: the whole jump lasts its ~5 s
    plan = plans["poppy_seeds"]
    feedback: list[Any] = []
    first: dict[str, Any] = {}
    with ExecuteJumpClient(node_name="second_client") as second:
        second.wait_for_server(WAIT_S)

        def run_first() -> None:  # canceled by its client 2.5 s after acceptance
            first["out"] = r.client.execute(
                r.client.goal(conversions.plan_to_msg(plan)), WAIT_S,
                on_feedback=feedback.append, cancel_after_s=2.5,
            )

        thread = threading.Thread(target=run_first, daemon=True)
        thread.start()
        deadline = time.monotonic() + WAIT_S
        while not any(fb.progress > 0.0 for fb in feedback) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert feedback, "no feedback from the running jump"
        busy = second.execute(second.goal(conversions.plan_to_msg(plan)), WAIT_S)
        assert not busy.success and busy.result.status == "busy"
        assert busy.result.message.startswith("busy: executing plan")
        thread.join(timeout=WAIT_S)
    out = first["out"]
    assert out.result.status == "canceled", out.result.message
    assert 0 < out.result.samples_sent < plan.rest_time_s / 0.002  # stopped early
    assert all(0.0 <= fb.progress <= 1.0 for fb in feedback)
    assert any(fb.commanded_position != 0.0 for fb in feedback)
    assert r.node.hardware_state() == "active"
    assert r.run(plan, dry_run=True).success  # serving again


@pytest.mark.parametrize(
    ("plugin", "watchdog_s", "status", "words"),
    [  # watchdogs well above any call of a loaded machine, but for the stalled one
        ("raising_sim", 5.0, "plugin_error", "serial port vanished"),
        ("stalled_sim", 1.0, "watchdog", "has not returned"),
    ],
)
def test_a_plugin_fault_stops_the_motion_and_the_node_keeps_serving(
    rig: Any, plans: dict[str, Plan], plugin: str, watchdog_s: float, status: str, words: str
) -> None:
    r = rig(plugin, watchdog_timeout_s=watchdog_s)
    out = r.run(plans["poppy_seeds"])
    assert not out.success and out.result.status == status, out.result.message
    assert words in out.result.message
    assert r.node.hardware_state() == "active"  # deactivated and activated again
    assert r.run(plans["poppy_seeds"], dry_run=True).success


def test_an_unknown_plugin_stops_the_start_naming_the_installed_ones(ros_context: Any) -> None:
    with pytest.raises(StartupError) as info:
        executor_node.ExecutorNode(
            context=ros_context, argv=[], parameter_overrides=[Parameter("plugin", value="nope")]
        )
    assert "'nope'" in str(info.value) and "sim" in str(info.value)


def test_without_auto_activate_goals_say_how_to_activate(
    rig: Any, plans: dict[str, Plan]
) -> None:
    r = rig("sim", auto_activate=False)
    out = r.run(plans["poppy_seeds"])
    assert not out.success and "ros2 lifecycle set" in out.result.message
    assert r.node.trigger_configure().name == "SUCCESS"
    assert r.node.trigger_activate().name == "SUCCESS"
    assert r.run(plans["poppy_seeds"], dry_run=True).success


def test_the_node_declares_every_installed_plugins_parameters(rig: Any) -> None:
    r = rig("sim", sim__realtime=False)
    names = set(r.node._parameters)
    assert {"plugin", "terrain", "watchdog_timeout_s", "sim.servo_rate_hz",
            "sim.camera_rate_hz", "raising_sim.seed"} <= names
    assert r.node.get_parameter("sim.realtime").value is False
    assert r.node.describe_parameter("sim.servo_rate_hz").read_only



def test_a_lost_goal_response_and_a_lost_result_response_are_recovered(
        rig: Any, plans: dict[str, Plan], monkeypatch: pytest.MonkeyPatch) -> None:
    """DDS can lose a service response right after discovery. Here the client's first goal
    response and first result response are lost on arrival (each lands in a future nobody
    waits on): the client sees the goal listed on the action's status topic, goes on with
    a handle of its own, sees the goal end without a result, asks again, and gets the
    jump's result. A late response to the recovered goal is ignored, not an error."""
    from rclpy.task import Future

    r = rig("sim", sim__realtime=False)
    action_client = r.client._client
    lost: dict[str, int] = {"goal": 0, "result": 0}
    real_send, real_result = action_client.send_goal_async, action_client._get_result_async

    def lose(pending: dict[int, Any], future: Any, what: str) -> None:
        if lost[what] == 0:
            seq = next(s for s, f in pending.items() if f is future)
            pending[seq] = Future()  # the response is taken, and lost to the caller
            lost[what] += 1

    def send_goal_async(*args: Any, **kwargs: Any) -> Any:
        future = real_send(*args, **kwargs)
        lose(action_client._pending_goal_requests, future, "goal")
        return future

    def get_result_async(goal_handle: Any) -> Any:
        future = real_result(goal_handle)
        lose(action_client._pending_result_requests, future, "result")
        return future

    monkeypatch.setattr(action_client, "send_goal_async", send_goal_async)
    monkeypatch.setattr(action_client, "_get_result_async", get_result_async)
    plan = plans["poppy_seeds"]
    out = r.run(plan)
    assert lost == {"goal": 1, "result": 1}
    assert out.success and out.result.status == "succeeded", out.result.message
    assert out.result.plan_id == plan.id and out.result.samples_sent > 0
    # the next goal goes the ordinary way
    again = r.run(plan, dry_run=True)
    assert again.success and again.result.status == "dry_run"


def test_a_lost_goal_request_is_sent_again_with_the_same_goal_id(
        rig: Any, plans: dict[str, Plan], monkeypatch: pytest.MonkeyPatch) -> None:
    """A goal request written before the DDS writer matched the server's reader is never
    delivered (rclpy's server_is_ready reads the graph). Here the first request is never
    sent: with no answer and the goal not listed, the client sends it again, same id."""
    from rclpy.task import Future

    from terrain_jump.ros import clients

    monkeypatch.setattr(clients, "GOAL_RESEND_S", 0.5)
    r = rig("sim", sim__realtime=False)
    action_client = r.client._client
    real_send = action_client.send_goal_async
    goal_ids: list[bytes] = []

    def send_goal_async(goal: Any, feedback_callback: Any = None, goal_uuid: Any = None) -> Any:
        goal_ids.append(bytes(goal_uuid.uuid))
        if len(goal_ids) == 1:  # lost on the way: nothing reaches the server
            future = Future()
            action_client._pending_goal_requests[-1] = future  # as rclpy registers one
            action_client.add_future(future)
            return future
        return real_send(goal, feedback_callback=feedback_callback, goal_uuid=goal_uuid)

    monkeypatch.setattr(action_client, "send_goal_async", send_goal_async)
    out = r.run(plans["poppy_seeds"], dry_run=True)
    assert out.success and out.result.status == "dry_run", out.result.message
    assert len(goal_ids) == 2 and goal_ids[0] == goal_ids[1]
    assert -1 not in action_client._pending_goal_requests  # the lost one was dropped


def test_a_copy_of_a_goal_the_server_has_already_is_refused_and_the_goal_goes_on(
        rig: Any, plans: dict[str, Plan], monkeypatch: pytest.MonkeyPatch) -> None:
    """The first request arrives but its answer is lost, and the client, seeing no
    answer, sends the goal again at once: the server refuses the copy (it has that
    goal id), and the client goes on with the goal it lists on the status topic."""
    from rclpy.task import Future

    from terrain_jump.ros import clients

    monkeypatch.setattr(clients, "GOAL_RESEND_S", 0.0)
    r = rig("sim", sim__realtime=False)
    action_client = r.client._client
    real_send = action_client.send_goal_async
    answers: list[Any] = []

    def send_goal_async(*args: Any, **kwargs: Any) -> Any:
        future = real_send(*args, **kwargs)
        if not answers:  # the first answer is taken, and lost to the caller
            seq = next(s for s, f in action_client._pending_goal_requests.items()
                       if f is future)
            action_client._pending_goal_requests[seq] = Future()
        answers.append(future)
        return future

    monkeypatch.setattr(action_client, "send_goal_async", send_goal_async)
    out = r.run(plans["poppy_seeds"], dry_run=True)
    assert out.success and out.result.status == "dry_run", out.result.message
    refused = [f for f in answers[1:] if f.done() and not f.result().accepted]
    assert len(answers) >= 2 and refused, [f.done() for f in answers]
