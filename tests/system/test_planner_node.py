"""The planner node as a process: start-up checks, and the real /plan_jump service
and latched /jump_plan topic over localhost DDS (conversions and QoS:
tests/nodes/test_conversions.py).

The service tests start the whole sim suite with `.venv/bin/terrain-jump
launch` (nothing sourced) and talk to it from this process with rclpy on an
isolated Context and this run's ROS_DOMAIN_ID.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from terrain_jump import topics

rclpy = pytest.importorskip("rclpy")
terrain_msgs = pytest.importorskip("terrain_msgs.msg")

from rclpy.context import Context  # noqa: E402
from terrain_msgs.msg import JumpPlan  # noqa: E402
from terrain_msgs.srv import PlanJump  # noqa: E402

from suite_support import HOLD_ENV, Suite, bare_env, start_suite, stop_suite  # noqa: E402
from terrain_jump.ros import conversions  # noqa: E402
from terrain_jump.ros.executors import SuiteMultiThreadedExecutor  # noqa: E402
from terrain_jump.ros.qos import qos_profile  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def domain_id() -> int:
    return int(os.environ.get("ROS_DOMAIN_ID") or 100 + os.getpid() % 100)


# --- start-up checks (real node process) -----------------------------------------


def planner_executable() -> Path:
    from terrain_jump.suite import launcher, workspace

    return launcher.find_executable("planner_node", "planner_node", workspace.ros_environment())


def run_planner(tmp_path: Path, yaml_text: str) -> subprocess.CompletedProcess[str]:
    from terrain_jump.suite import workspace

    params = tmp_path / "p.yaml"
    params.write_text(yaml_text, encoding="utf-8")
    env = workspace.ros_environment(base=bare_env())
    return subprocess.run(
        [str(planner_executable()), "--ros-args", "--params-file", str(params)],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )


@pytest.mark.parametrize(
    ("params", "expected"),
    [
        ("default_nodes_per_phase: 1000", "default_nodes_per_phase"),
        ("default_time_limit_s: 0.0", "default_time_limit_s"),
        ("default_nodes_per_phase: 31.5", "default_nodes_per_phase"),
        ("default_terain: rigid", "unknown parameter(s) default_terain in"),
        ("default_terrain: moon_dust", "'moon_dust' is not in"),
        ("params_dir: /nonexistent/params", "params_dir '/nonexistent/params' is not a directory"),
    ],
)
def test_planner_refuses_bad_parameters_at_start_up(
    tmp_path: Path, params: str, expected: str
) -> None:
    result = run_planner(tmp_path, f"planner_node:\n  ros__parameters:\n    {params}\n")
    out = result.stdout + result.stderr
    assert result.returncode == 1, out
    assert "cannot start" in out and expected in out, out


# --- the running suite --------------------------------------------------------------


@pytest.fixture(scope="module")
def hold_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """While this file exists, the node holds a request that got past the busy check
    (its test-only HOLD_ENV); absent by default."""
    return tmp_path_factory.mktemp("hold") / "hold"


@pytest.fixture(scope="module")
def suite(tmp_path_factory: pytest.TempPathFactory, hold_file: Path) -> Iterator[Suite]:
    tmp = tmp_path_factory.mktemp("suite")
    s = start_suite(tmp, {"cache_dir": str(tmp / "cache")}, env={HOLD_ENV: str(hold_file)})
    yield s
    stop_suite(s, graceful=False)


class Client:
    """A client node on an isolated Context, spun in a background thread."""

    def __init__(self) -> None:
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id())
        self.node = rclpy.create_node("planner_test_client", context=self.ctx)
        self.executor = SuiteMultiThreadedExecutor(num_threads=2, context=self.ctx)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        self.plan_jump = self.node.create_client(PlanJump, topics.PLAN_JUMP_SERVICE)
        assert self.plan_jump.wait_for_service(timeout_sec=20.0), "no /plan_jump"

    def call(self, client, request, timeout_s: float = 120.0):
        future = client.call_async(request)
        deadline = time.monotonic() + timeout_s
        while not future.done():
            assert time.monotonic() < deadline, "no answer"
            time.sleep(0.01)
        return future.result()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


@pytest.fixture(scope="module")
def client(suite: Suite) -> Iterator[Client]:
    c = Client()
    yield c
    c.close()


def request(target: float, terrain: str = "", **fields) -> PlanJump.Request:
    r = PlanJump.Request(target_apex_height=target, terrain=terrain)
    for k, v in fields.items():
        setattr(r, k, v)
    return r


def test_plan_jump_returns_a_valid_plan_and_latches_it(client: Client) -> None:
    response = client.call(client.plan_jump, request(0.06, "poppy_seeds", time_limit=30.0))
    assert response.success, response.message
    plan = conversions.msg_to_plan(response.plan)
    assert plan.terrain == "poppy_seeds"
    assert math.isclose(plan.target_apex_height_m, 0.06)
    assert abs(plan.predicted_apex_height_m - 0.06) < 0.005

    # A subscriber that arrives afterwards still gets it (transient local).
    got: list[JumpPlan] = []
    sub = client.node.create_subscription(
        JumpPlan, topics.JUMP_PLAN_TOPIC, got.append, qos_profile(topics.JUMP_PLAN_QOS)
    )
    deadline = time.monotonic() + 10
    while not got and time.monotonic() < deadline:
        time.sleep(0.05)
    client.node.destroy_subscription(sub)
    assert got and got[-1].id == response.plan.id


@pytest.mark.parametrize(
    ("req", "expected"),
    [
        (request(-0.01, "rigid"), ""),
        (request(0.06, "moon_dust"), "moon_dust"),
    ],
)
def test_bad_requests_get_a_reason_not_a_crash(client: Client, req, expected: str) -> None:
    response = client.call(client.plan_jump, req)
    assert not response.success
    assert response.message and expected in response.message
    assert len(response.plan.time) == 0


def test_a_concurrent_request_is_busy_and_parameters_stay_responsive(
    client: Client, suite: Suite, hold_file: Path
) -> None:
    """Deterministic: the first request is held open (the node's test-only hold file)
    until the checks are done, so they always run during its "solve" (a sleep race
    decided that before, and the checks could be skipped)."""
    from rcl_interfaces.srv import GetParameters

    # Earlier tests of this module may have planned the same request: wait for one more
    # "planning" line than the log holds now, i.e. for this request to be the active one.
    started = "apex 0.06 m on poppy_seeds: planning"
    before = suite.planner_log().count(started)
    hold_file.touch()
    try:
        first = client.plan_jump.call_async(request(0.06, "poppy_seeds", time_limit=30.0))
        deadline = time.monotonic() + 30
        while suite.planner_log().count(started) <= before:
            assert time.monotonic() < deadline, suite.planner_log()
            time.sleep(0.02)
        second = client.call(client.plan_jump, request(0.05, "rigid"), timeout_s=5.0)
        invalid = client.call(client.plan_jump, request(-0.01, "rigid"), timeout_s=5.0)
        get_params = client.node.create_client(GetParameters, "/planner_node/get_parameters")
        assert get_params.wait_for_service(timeout_sec=5.0)
        values = client.call(
            get_params, GetParameters.Request(names=["default_terrain"]), timeout_s=5.0
        )
        assert not first.done()  # all of the above was answered during the first request
    finally:
        hold_file.unlink(missing_ok=True)
    assert not second.success and second.message.startswith("busy:"), second.message
    # Validation comes before busy: an invalid request gets its own error.
    assert not invalid.success and "target_apex_height must be > 0" in invalid.message
    assert values.values[0].string_value
    deadline = time.monotonic() + 120
    while not first.done() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert first.done() and first.result().success, first.result().message


def test_an_answer_that_took_longer_than_its_limit_says_what_the_limit_covers(
    client: Client,
) -> None:
    """time_limit bounds IPOPT's solves; the rest (verification, a first NLP build) is
    named when the answer took longer (30 s limit, 44 s until the answer before)."""
    response = client.call(client.plan_jump, request(0.05, "rigid", cold_start=True,
                                                     time_limit=0.01))
    assert "the time limit of 0.01 s bounds IPOPT's solves" in response.message, response.message


def test_parameters_are_checked_at_run_time(client: Client) -> None:
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    set_params = client.node.create_client(SetParameters, "/planner_node/set_parameters")
    assert set_params.wait_for_service(timeout_sec=5.0)

    def set_one(name: str, value: ParameterValue):
        req = SetParameters.Request(parameters=[Parameter(name=name, value=value)])
        r = client.call(set_params, req)
        return r.results[0]

    bad = set_one(
        "default_terrain",
        ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="moon_dust"),
    )
    assert not bad.successful and "moon_dust" in bad.reason and "poppy_seeds" in bad.reason
    out_of_range = set_one(
        "default_nodes_per_phase",
        ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=1000),
    )
    assert not out_of_range.successful
    read_only = set_one(
        "cache_dir", ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="/tmp/x")
    )
    assert not read_only.successful
    ok = set_one(
        "default_terrain",
        ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="rigid"),
    )
    assert ok.successful


def test_the_suite_stops_cleanly_on_sigint(suite: Suite, client: Client) -> None:
    # Runs last in this module (pytest keeps file order).
    suite.proc.send_signal(signal.SIGINT)
    assert suite.proc.wait(timeout=30) == 0, suite.out.read_text()
    out = suite.out.read_text()
    assert "  planner_node: stopped" in out
    assert "stopped" in suite.planner_log()
