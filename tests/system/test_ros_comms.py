"""Real ROS 2 communication with terrain_msgs types over localhost DDS.

A server process (this file run as a script: ``python test_ros_comms.py
--serve SUFFIX``) offers ``terrain_msgs/srv/PlanJump`` with a trivial handler
and ``terrain_msgs/action/ExecuteJump`` (ActionServer with a
ReentrantCallbackGroup on the suite's multi-threaded executor) that streams feedback and
honours a cancel. The tests are the clients, in their own rclpy Context
(conftest.py: this run's ROS_DOMAIN_ID, discovery limited to localhost). A
second pair of tests runs server and client nodes in one process, each node
in its own context and executor.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

STEP_S = 0.02  # [s] the test action server's feedback period
READY = "SERVER READY"


# --- the server (shared by the subprocess and the in-process tests) ----------


def plan_jump_handler(request: Any, response: Any) -> Any:
    """A trivial PlanJump: echoes the request into a made-up plan."""
    if request.target_apex_height <= 0.0:
        response.success = False
        response.message = f"target_apex_height must be > 0 m, got {request.target_apex_height}"
        return response
    n = request.nodes_per_phase or 31
    terrain = request.terrain or "rigid"
    plan = response.plan
    plan.id = f"test-{terrain}-{request.target_apex_height:.3f}-{n}"
    plan.terrain = terrain
    plan.target_apex_height = request.target_apex_height
    plan.predicted_apex_height = request.target_apex_height
    plan.time = [0.1 * k / (n - 1) for k in range(n)]
    plan.z_d = [0.001 * k for k in range(n)]
    plan.zdot_d = [0.01] * n
    plan.phase_names = ["stance", "flight"]
    plan.phase_start_index = [0, n // 2]
    plan.solver_status = "Solve_Succeeded"
    response.success = True
    response.message = f"planned {n} nodes on {terrain}"
    return response


def make_server_node(context: Any, suffix: str) -> Any:
    """A node serving /plan_jump_<suffix> and /execute_jump_<suffix>."""
    from rclpy.action import ActionServer, CancelResponse, GoalResponse
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.node import Node
    from terrain_msgs.action import ExecuteJump
    from terrain_msgs.srv import PlanJump

    node = Node(f"comms_test_server_{suffix}", context=context)
    group = ReentrantCallbackGroup()
    node.create_service(PlanJump, f"plan_jump_{suffix}", plan_jump_handler, callback_group=group)

    def on_goal(goal: Any) -> Any:
        if not goal.plan.time and not goal.plan_id:
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def on_cancel(_goal_handle: Any) -> Any:
        return CancelResponse.ACCEPT

    def execute(goal_handle: Any) -> Any:
        goal = goal_handle.request
        n = len(goal.plan.time) or 10
        result = ExecuteJump.Result()
        start = time.monotonic()
        if goal.dry_run:
            n = 0
        for k in range(1, n + 1):
            if goal_handle.is_cancel_requested:
                goal_handle.canceled()
                result.success = False
                result.message = f"canceled after {k - 1} of {n} samples"
                result.samples_sent = k - 1
                result.duration = time.monotonic() - start
                return result
            time.sleep(STEP_S)
            feedback = ExecuteJump.Feedback(
                progress=k / n, elapsed=time.monotonic() - start, samples_sent=k
            )
            goal_handle.publish_feedback(feedback)
        goal_handle.succeed()
        result.success = True
        result.message = "dry run: nothing moved" if goal.dry_run else f"streamed {n} samples"
        result.samples_sent = n
        result.duration = time.monotonic() - start
        return result

    node._test_action_server = ActionServer(  # keep a reference
        node,
        ExecuteJump,
        f"execute_jump_{suffix}",
        execute_callback=execute,
        goal_callback=on_goal,
        cancel_callback=on_cancel,
        callback_group=group,
    )
    return node


def serve(suffix: str) -> int:
    """Run the server until SIGINT/SIGTERM (the subprocess of the tests)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    from terrain_jump.ros.executors import SuiteMultiThreadedExecutor

    # As the suite's nodes do (terrain_jump.ros.node.run_node): a Python handler and
    # spin_once with a time-out, so the handler runs (executor.spin() waits in rcl for
    # ever, and neither SIGINT nor SIGTERM ended it: the fixture waited 10 s, then killed).
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]),
               signal_handler_options=SignalHandlerOptions.NO)
    node = make_server_node(ctx, suffix)
    executor = SuiteMultiThreadedExecutor(num_threads=4, context=ctx)
    executor.add_node(node)
    print(READY, flush=True)
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown(timeout_sec=2.0)
        ctx.try_shutdown()
    return 0


# --- client-side helpers -------------------------------------------------------


def wait_for(future: Any, timeout: float, what: str) -> Any:
    """Wait for an rclpy future completed by an executor spinning in another thread."""
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    if not done.wait(timeout):
        raise AssertionError(f"timed out after {timeout} s waiting for {what}")
    return future.result()


def wait_until(predicate: Callable[[], bool], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.01)


@pytest.fixture(scope="module")
def server_process() -> Iterator[str]:
    """The server in a process of its own; yields the suffix of its names."""
    suffix = uuid.uuid4().hex[:8]
    proc = subprocess.Popen(
        [sys.executable, str(Path(__file__).resolve()), "--serve", suffix],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=dict(os.environ),
    )
    assert proc.stdout is not None
    lines: list[str] = []
    reader_done = threading.Event()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line.rstrip())
        reader_done.set()

    threading.Thread(target=read, daemon=True).start()
    try:
        wait_until(lambda: READY in lines or proc.poll() is not None, 30, "the server to start")
        if READY not in lines:
            raise AssertionError("the server process died:\n" + "\n".join(lines))
        yield suffix
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


@pytest.fixture
def client_node(ros_context: Any, spin_in_thread: Callable[[Any], Any]) -> Iterator[Any]:
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    node = Node(f"comms_test_client_{uuid.uuid4().hex[:6]}", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    spin_in_thread(executor)
    yield node
    executor.remove_node(node)
    node.destroy_node()


def call_plan_jump(node: Any, suffix: str, **fields: Any) -> Any:
    from terrain_msgs.srv import PlanJump

    client = node.create_client(PlanJump, f"plan_jump_{suffix}")
    try:
        assert client.wait_for_service(timeout_sec=20.0), "PlanJump service not discovered"
        return wait_for(client.call_async(PlanJump.Request(**fields)), 20.0, "the PlanJump reply")
    finally:
        node.destroy_client(client)


def goal_with_samples(n: int) -> Any:
    from terrain_msgs.action import ExecuteJump
    from terrain_msgs.msg import JumpPlan

    plan = JumpPlan(id="comms-test", time=[0.01 * k for k in range(n)], z_d=[0.0] * n)
    return ExecuteJump.Goal(plan=plan)


def run_goal_to_completion(node: Any, suffix: str) -> None:
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient
    from terrain_msgs.action import ExecuteJump

    client = ActionClient(node, ExecuteJump, f"execute_jump_{suffix}")
    try:
        assert client.wait_for_server(timeout_sec=20.0), "ExecuteJump server not discovered"
        feedback: list[Any] = []
        n = 25
        handle = wait_for(
            client.send_goal_async(goal_with_samples(n), feedback_callback=feedback.append),
            20.0,
            "the goal to be accepted",
        )
        assert handle.accepted
        outcome = wait_for(handle.get_result_async(), 30.0, "the result")
        assert outcome.status == GoalStatus.STATUS_SUCCEEDED
        assert outcome.result.success and outcome.result.samples_sent == n
        assert outcome.result.message == f"streamed {n} samples"
        # Feedback arrives in order while the goal runs; the first ones may go out
        # before DDS has matched the feedback topic, the last may follow the result.
        wait_until(
            lambda: bool(feedback) and feedback[-1].feedback.samples_sent == n,
            5.0,
            "the last feedback message",
        )
        counts = [f.feedback.samples_sent for f in feedback]
        assert counts == sorted(set(counts)) and len(counts) >= n // 2, counts
        assert feedback[-1].feedback.progress == pytest.approx(1.0)
        assert all(0.0 < f.feedback.progress <= 1.0 for f in feedback)
    finally:
        client.destroy()


def cancel_a_running_goal(node: Any, suffix: str) -> None:
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient
    from terrain_msgs.action import ExecuteJump

    client = ActionClient(node, ExecuteJump, f"execute_jump_{suffix}")
    try:
        assert client.wait_for_server(timeout_sec=20.0), "ExecuteJump server not discovered"
        feedback: list[Any] = []
        n = 500  # 10 s at STEP_S: far longer than the test waits
        handle = wait_for(
            client.send_goal_async(goal_with_samples(n), feedback_callback=feedback.append),
            20.0,
            "the goal to be accepted",
        )
        assert handle.accepted
        wait_until(lambda: len(feedback) >= 3, 10.0, "feedback of the running goal")
        cancel = wait_for(handle.cancel_goal_async(), 10.0, "the cancel response")
        assert len(cancel.goals_canceling) == 1
        outcome = wait_for(handle.get_result_async(), 10.0, "the result of the canceled goal")
        assert outcome.status == GoalStatus.STATUS_CANCELED
        assert not outcome.result.success
        assert 3 <= outcome.result.samples_sent < n
        assert outcome.result.message.startswith("canceled after")
        assert outcome.result.duration < 5.0
        seen = len(feedback)
        time.sleep(5 * STEP_S)
        assert len(feedback) <= seen + 1, "feedback went on after the cancel"
    finally:
        client.destroy()


def reject_an_empty_goal(node: Any, suffix: str) -> None:
    from rclpy.action import ActionClient
    from terrain_msgs.action import ExecuteJump

    client = ActionClient(node, ExecuteJump, f"execute_jump_{suffix}")
    try:
        assert client.wait_for_server(timeout_sec=20.0)
        handle = wait_for(client.send_goal_async(ExecuteJump.Goal()), 20.0, "the goal response")
        assert not handle.accepted
    finally:
        client.destroy()


# --- across processes ----------------------------------------------------------


def test_plan_jump_service_call_across_processes(client_node: Any, server_process: str) -> None:
    resp = call_plan_jump(client_node, server_process, target_apex_height=0.06,
                          terrain="poppy_seeds")
    assert resp.success, resp.message
    assert resp.message == "planned 31 nodes on poppy_seeds"
    assert resp.plan.id == "test-poppy_seeds-0.060-31"
    assert resp.plan.terrain == "poppy_seeds"
    assert len(resp.plan.time) == len(resp.plan.z_d) == 31
    assert resp.plan.time[-1] == pytest.approx(0.1)
    assert list(resp.plan.phase_start_index) == [0, 15]


def test_plan_jump_failure_carries_the_reason(client_node: Any, server_process: str) -> None:
    resp = call_plan_jump(client_node, server_process, target_apex_height=-0.01,
                          nodes_per_phase=5)
    assert not resp.success
    assert "must be > 0" in resp.message
    assert len(resp.plan.z_d) == 0


# --- across processes, against the real planner node -------------------------------


@pytest.fixture
def real_planner(tmp_path: Path) -> Iterator[Any]:
    """The real planner node as a process of its own, on this run's domain."""
    from suite_support import PlannerProcess

    planner = PlannerProcess(tmp_path)
    try:
        planner.wait_ready()
        yield planner
    finally:
        planner.close()


def call_real_plan_jump(node: Any, **fields: Any) -> Any:
    from terrain_msgs.srv import PlanJump

    from terrain_jump import topics

    client = node.create_client(PlanJump, topics.PLAN_JUMP_SERVICE)
    try:
        assert client.wait_for_service(timeout_sec=20.0), "/plan_jump not discovered"
        return wait_for(client.call_async(PlanJump.Request(**fields)), 120.0,
                        "the planner's PlanJump reply")
    finally:
        node.destroy_client(client)


def test_plan_jump_across_processes_against_the_real_planner(
    client_node: Any, real_planner: Any
) -> None:
    """The same call as above, served by the planner node: a verified plan crosses
    the process boundary and converts back to a valid core Plan."""
    from terrain_jump.ros import conversions

    resp = call_real_plan_jump(client_node, target_apex_height=0.06, terrain="poppy_seeds",
                               time_limit=30.0)
    assert resp.success, resp.message
    plan = conversions.msg_to_plan(resp.plan)  # validates the plan
    assert plan.terrain == "poppy_seeds"
    assert plan.target_apex_height_m == pytest.approx(0.06)
    assert abs(plan.predicted_apex_height_m - 0.06) < 0.005
    assert len(resp.plan.time) == len(resp.plan.z_d) > 31
    assert list(resp.plan.phase_start_index)[0] == 0


def test_plan_jump_failure_across_processes_carries_the_planners_reason(
    client_node: Any, real_planner: Any
) -> None:
    resp = call_real_plan_jump(client_node, target_apex_height=-0.01, nodes_per_phase=5)
    assert not resp.success
    assert "target_apex_height must be > 0 m" in resp.message
    assert len(resp.plan.z_d) == 0


def test_execute_jump_goal_runs_with_feedback(client_node: Any, server_process: str) -> None:
    run_goal_to_completion(client_node, server_process)


def test_execute_jump_cancel_is_honoured(client_node: Any, server_process: str) -> None:
    cancel_a_running_goal(client_node, server_process)


def test_execute_jump_rejects_an_empty_goal(client_node: Any, server_process: str) -> None:
    reject_an_empty_goal(client_node, server_process)


# --- in one process: each node with its own context and executor ------------------


@pytest.fixture
def in_process_server(
    ros_domain_id: int, spin_in_thread: Callable[[Any], Any]
) -> Iterator[str]:
    import rclpy
    from rclpy.context import Context

    from terrain_jump.ros.executors import SuiteMultiThreadedExecutor

    suffix = uuid.uuid4().hex[:8]
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain_id)
    node = make_server_node(ctx, suffix)
    executor = SuiteMultiThreadedExecutor(num_threads=4, context=ctx)
    executor.add_node(node)
    spin_in_thread(executor)
    try:
        yield suffix
    finally:
        executor.shutdown(timeout_sec=5.0)
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def test_service_and_action_between_two_contexts_in_one_process(
    client_node: Any, in_process_server: str
) -> None:
    resp = call_plan_jump(client_node, in_process_server, target_apex_height=0.05)
    assert resp.success and resp.plan.terrain == "rigid"
    run_goal_to_completion(client_node, in_process_server)
    cancel_a_running_goal(client_node, in_process_server)


def main() -> int:
    parser = argparse.ArgumentParser(description="server of the ROS communication tests")
    parser.add_argument("--serve", metavar="SUFFIX", required=True)
    return serve(parser.parse_args().serve)


if __name__ == "__main__":
    sys.exit(main())
