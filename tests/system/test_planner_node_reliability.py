"""The planner node under hostile conditions, each as a real process: unusable files at
start-up, a second planner, request bursts, signals during a solve, a server that dies.

Solves are held open deterministically with the node's test-only hold file
(suite_support.HOLD_ENV), not with sleeps. Durations are never asserted: timeouts
here only guard against a hang.
"""

from __future__ import annotations

import signal
import threading
import time
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("terrain_msgs.srv")

from suite_support import HOLD_ENV, SHORT_LEASE_ENV, PlannerProcess  # noqa: E402
from terrain_jump import topics  # noqa: E402
from terrain_jump.ros.clients import NoServiceError, PlanJumpClient  # noqa: E402
from terrain_jump.ros.parameters import PLANNER_PARAMETERS  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
#: The shipped discovery_wait_s: the second planner of a test looks for the first as
#: long as a planner started by a user does (the others here are alone on the domain).
SHIPPED_DISCOVERY = {"discovery_wait_s": next(
    p.default for p in PLANNER_PARAMETERS if p.name == "discovery_wait_s")}
#: Markers of an unclean exit that must never reach a user.
UNCLEAN = ("Traceback", "KeyboardInterrupt", "never retrieved", "Destroyable")


@pytest.fixture
def planners(tmp_path: Path) -> Any:
    """``start(**kw)``: a PlannerProcess in tmp_path; all are stopped at teardown."""
    started: list[PlannerProcess] = []

    def start(params: dict[str, object] | None = None, **kw: Any) -> PlannerProcess:
        p = PlannerProcess(tmp_path, params, name=f"planner{len(started)}", **kw)
        started.append(p)
        return p

    yield start
    for p in started:
        p.close()


def params_copy(tmp_path: Path) -> Path:
    """A copy of the repository's params/ (robot.yaml, terrains/) to break."""
    target = tmp_path / "params"
    (target / "terrains").mkdir(parents=True)
    terrains = [f"terrains/{t.name}" for t in (REPO / "params/terrains").glob("*.yaml")]
    for f in ["robot.yaml", *terrains]:
        (target / f).write_bytes((REPO / "params" / f).read_bytes())
    return target


def replace_in(path: Path, old: bytes, new: bytes) -> None:
    data = path.read_bytes()
    assert old in data, f"{old!r} not in {path}"
    path.write_bytes(data.replace(old, new, 1))


# --- start-up that tells the truth ---------------------------------------------------


@pytest.mark.parametrize(
    ("breakage", "expected"),
    [
        ("negative_mass", ["robot.yaml", "'motor_mass_kg' = -0.948 is out of range"]),
        ("robot_not_utf8", ["robot.yaml: not UTF-8 text (byte 0xe9 on line"]),
        ("terrain_not_utf8", ["rigid.yaml: not UTF-8 text (byte 0xe9 on line"]),
        ("cache_is_a_file", ["parameter cache_dir", "is not a directory"]),
        ("cache_under_a_file", ["parameter cache_dir", "cannot be written"]),
    ],
)
def test_the_node_refuses_to_start_on_an_unusable_file_or_cache(
    tmp_path: Path, planners: Any, breakage: str, expected: list[str]
) -> None:
    """It logged "ready" and then failed every request; now it does not start, and says
    which file (and key) is at fault and why."""
    params = params_copy(tmp_path)
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory\n", encoding="utf-8")
    overrides: dict[str, object] = {"params_dir": str(params)}
    if breakage == "negative_mass":
        replace_in(params / "robot.yaml", b"motor_mass_kg: 0.948", b"motor_mass_kg: -0.948")
    elif breakage == "robot_not_utf8":
        replace_in(params / "robot.yaml", b"# ", b"# caf\xe9 ")
    elif breakage == "terrain_not_utf8":
        (params / "terrains/rigid.yaml").write_bytes(
            b"# caf\xe9\n" + (params / "terrains/rigid.yaml").read_bytes()
        )
    elif breakage == "cache_is_a_file":
        overrides["cache_dir"] = str(blocker)
    else:
        overrides["cache_dir"] = str(blocker / "cache")
    p = planners(overrides)
    assert p.proc.wait(timeout=60) == 1, p.output()
    out = p.output()
    assert "cannot start" in out and "ready:" not in out, out
    for text in expected:
        assert text in out, out


def test_a_second_planner_on_the_domain_is_refused(planners: Any) -> None:
    first = planners()
    first.wait_ready()
    with PlanJumpClient(node_name="second_planner_probe") as client:
        client.wait_for_service(20.0)  # the first one is on the graph
    second = planners(SHIPPED_DISCOVERY)
    assert second.proc.wait(timeout=60) == 1, second.output()
    assert f"another node already serves {topics.PLAN_JUMP_SERVICE}" in second.output()
    assert first.proc.poll() is None  # the first one keeps serving


def test_a_planner_killed_a_moment_ago_does_not_block_a_restart(planners: Any) -> None:
    """The graph may still list a SIGKILLed planner; only one that answers counts."""
    first = planners()
    first.wait_ready()
    first.proc.kill()
    first.proc.wait(timeout=10)
    second = planners(SHIPPED_DISCOVERY)
    second.wait_ready()
    assert "another node already serves" not in second.output()


# --- signals end work ----------------------------------------------------------------


def test_a_repeated_sigint_exits_cleanly(planners: Any) -> None:
    """Under `ros2 launch` the node gets Ctrl-C twice (process group, then the launcher);
    the second one must not become a KeyboardInterrupt traceback in the clean-up."""
    for _ in range(3):
        p = planners()
        p.wait_ready()
        p.proc.send_signal(signal.SIGINT)
        p.proc.send_signal(signal.SIGINT)
        assert p.proc.wait(timeout=30) == 0, p.output()
        out = p.output()
        assert "stopped" in out and not any(u in out for u in UNCLEAN), out


def call_in_thread(client: PlanJumpClient, request: Any, timeout_s: float) -> dict[str, Any]:
    """Start ``client.call`` in a thread; the dict gets "result" or "error", "thread"."""
    box: dict[str, Any] = {}

    def run() -> None:
        try:
            box["result"] = client.call(request, timeout_s)
        except NoServiceError as exc:
            box["error"] = exc
            box["error_at"] = time.monotonic()

    box["thread"] = threading.Thread(target=run, daemon=True)
    box["thread"].start()
    return box


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_a_solve_stops_the_solve_and_the_node(
    planners: Any, sig: signal.Signals
) -> None:
    """It logged "stopped" and ran on until IPOPT ended (53 s), then printed an
    unretrieved exception. Now the solve ends at IPOPT's next iteration, the request
    gets an answer saying so, and the node exits 0."""
    p = planners({"max_time_limit_s": 600.0})
    p.wait_ready()
    with PlanJumpClient(node_name="stop_test_client") as client:
        client.wait_for_service(20.0)
        # Build the NLP first (that part cannot be interrupted), then a long cold solve.
        warm_up = client.call(client.request(0.06, "poppy_seeds", time_limit=60.0), 120.0)
        assert warm_up.success, warm_up.message
        slow = client.request(0.15, "poppy_seeds", cold_start=True, time_limit=600.0)
        box = call_in_thread(client, slow, 700.0)
        p.wait_for("plan_jump apex 0.15 m on poppy_seeds: planning")
        time.sleep(0.3)  # into IPOPT's iterations (hundreds of them from zeros)
        p.proc.send_signal(sig)
        assert p.proc.wait(timeout=30) == 0, p.output()  # guard only; the solve may take 600 s
        box["thread"].join(timeout=30)
    out = p.output()
    assert not any(u in out for u in UNCLEAN), out
    assert "result" in box, box.get("error")
    answer = box["result"]
    assert not answer.success
    assert "stopped" in answer.message and "User_Requested_Stop" in answer.message


def test_a_client_notices_a_vanished_server(tmp_path: Path, planners: Any) -> None:
    """A call whose server died kept waiting for its whole limit (140 s)."""
    hold = tmp_path / "hold"
    hold.touch()
    # A short DDS lease: the killed planner leaves the graph 2 s after the kill, not 20.
    p = planners(env={HOLD_ENV: str(hold), **SHORT_LEASE_ENV})
    p.wait_ready()
    with PlanJumpClient(node_name="vanish_test_client") as client:
        client.wait_for_service(20.0)
        box = call_in_thread(client, client.request(0.05, "rigid"), 140.0)
        p.wait_for("plan_jump apex 0.05 m on rigid: planning")
        p.proc.kill()
        p.proc.wait(timeout=10)
        killed_at = time.monotonic()
        box["thread"].join(timeout=60)  # guard: far below the call's 140 s
        assert not box["thread"].is_alive(), "the call still waits for a dead server"
    assert "went away before answering" in str(box["error"])
    # It gave up on the server, not on its own 140 s limit.
    assert box["error_at"] - killed_at < 140.0 / 2


# --- every request answered -------------------------------------------------------------


BURST = 50


def test_a_burst_of_requests_from_separate_clients_gets_an_answer_each(
    tmp_path: Path, planners: Any, ros_context: Any, spin_in_thread: Any
) -> None:
    """Of 30 requests sent at once only the last 10 were answered (a service queue of
    10), and invalid ones got `busy:`. Now each of 50 separate clients gets its own
    answer during a solve: valid requests `busy:`, invalid ones their own error (the
    ranges quoted), and the held request its plan afterwards."""
    from terrain_msgs.srv import PlanJump

    from terrain_jump.ros.executors import SuiteMultiThreadedExecutor

    hold = tmp_path / "hold"
    hold.touch()
    p = planners(env={HOLD_ENV: str(hold)})
    p.wait_ready()
    node = rclpy.create_node("burst_test", context=ros_context)
    executor = SuiteMultiThreadedExecutor(num_threads=4, context=ros_context)
    executor.add_node(node)
    spin_in_thread(executor)
    from terrain_jump.ros.qos import plan_jump_qos

    # Separate clients, with the suite's client QoS (PlanJumpClient's; a default
    # keep-last-10 reader can lose its own answer among the others', see ros/qos.py).
    clients = [node.create_client(PlanJump, topics.PLAN_JUMP_SERVICE, qos_profile=plan_jump_qos())
               for _ in range(BURST + 1)]
    for c in clients:
        assert c.wait_for_service(timeout_sec=20.0)
    # wait_for_service sees the server's request reader; the server may not have
    # matched a brand-new client's response reader yet (DDS then drops the answer).
    # One answered call per client first, as for clients that have been up a while.
    for c in clients:
        for _attempt in range(10):
            f = c.call_async(PlanJump.Request(target_apex_height=-1.0))
            deadline = time.monotonic() + 2.0
            while not f.done() and time.monotonic() < deadline:
                time.sleep(0.01)
            if f.done():
                break
            c.remove_pending_request(f)
        assert f.done(), "a client never got an answer to its first call"

    held = clients[0].call_async(PlanJump.Request(target_apex_height=0.05, terrain="rigid"))
    p.wait_for("plan_jump apex 0.05 m on rigid: planning")

    kinds = ["valid", "negative", "too_long", "too_many_nodes", "unknown_terrain"]
    expected = {
        "valid": "busy: already planning apex 0.05 m on rigid",
        "negative": "target_apex_height must be > 0 m",
        "too_long": ("time_limit must be at most 60 s (the node's parameter "
                     "max_time_limit_s is 60 s), got 100000.0"),
        "too_many_nodes": "nodes_per_phase must be in [5, 201] (0: default 31), got 1000",
        "unknown_terrain": "unknown terrain 'moon_dust'",
    }
    requests = {
        "valid": dict(target_apex_height=0.05, terrain="rigid"),
        "negative": dict(target_apex_height=-0.01, terrain="rigid"),
        "too_long": dict(target_apex_height=0.05, terrain="rigid", time_limit=100000.0),
        "too_many_nodes": dict(target_apex_height=0.05, terrain="rigid", nodes_per_phase=1000),
        "unknown_terrain": dict(target_apex_height=0.05, terrain="moon_dust"),
    }
    sent = []
    for i, c in enumerate(clients[1:]):
        kind = kinds[i % len(kinds)]
        sent.append((kind, c.call_async(PlanJump.Request(**requests[kind]))))
    deadline = time.monotonic() + 60  # guard only
    while not all(f.done() for _, f in sent) and time.monotonic() < deadline:
        time.sleep(0.02)
    answered = sum(f.done() for _, f in sent)
    missing = [i for i, (_, f) in enumerate(sent) if not f.done()]
    assert answered == BURST, f"{BURST - answered} of {BURST} requests got no answer: {missing}"
    assert not held.done()  # still held: every answer above came during the "solve"
    for kind, f in sent:
        response = f.result()
        assert not response.success
        assert expected[kind] in response.message, (kind, response.message)

    hold.unlink()
    deadline = time.monotonic() + 120
    while not held.done() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert held.done() and held.result().success, p.output()
    executor.shutdown(timeout_sec=5.0)
    node.destroy_node()


def test_refusals_quote_the_current_defaults(
    planners: Any, ros_context: Any, spin_in_thread: Any
) -> None:
    """After `ros2 param set ... default_nodes_per_phase 11` refusals said "(0: default 31)"."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from rclpy.executors import SingleThreadedExecutor

    p = planners()
    p.wait_ready()
    node = rclpy.create_node("defaults_test", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    spin_in_thread(executor)
    set_params = node.create_client(SetParameters, "/planner_node/set_parameters")
    assert set_params.wait_for_service(timeout_sec=20.0)
    value = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=11)
    future = set_params.call_async(SetParameters.Request(
        parameters=[Parameter(name="default_nodes_per_phase", value=value)]))
    deadline = time.monotonic() + 20
    while not future.done() and time.monotonic() < deadline:
        time.sleep(0.02)
    assert future.result().results[0].successful
    executor.shutdown(timeout_sec=5.0)
    node.destroy_node()
    with PlanJumpClient(node_name="defaults_test_client") as client:
        client.wait_for_service(20.0)
        answer = client.call(client.request(0.05, "rigid", nodes_per_phase=1000), 30.0)
    assert not answer.success
    assert "nodes_per_phase must be in [5, 201] (0: default 11), got 1000" in answer.message


def test_terrain_jump_launch_stops_with_exit_0_on_ctrl_c_during_a_solve(tmp_path: Path) -> None:
    """Ctrl-C on `terrain-jump launch` during a solve ended in SIGKILL and exit 1."""
    from suite_support import start_suite

    suite = start_suite(tmp_path, {"cache_dir": str(tmp_path / "cache"),
                                   "prefill_cache": False, "max_time_limit_s": 600.0})
    try:
        with PlanJumpClient(node_name="launch_stop_client") as client:
            client.wait_for_service(20.0)
            warm_up = client.call(client.request(0.06, "poppy_seeds", time_limit=60.0), 120.0)
            assert warm_up.success, warm_up.message
            box = call_in_thread(
                client, client.request(0.15, "poppy_seeds", cold_start=True, time_limit=600.0),
                700.0,
            )
            deadline = time.monotonic() + 30
            while "apex 0.15 m on poppy_seeds: planning" not in suite.planner_log():
                assert time.monotonic() < deadline, suite.planner_log()
                time.sleep(0.05)
            time.sleep(0.3)
            suite.proc.send_signal(signal.SIGINT)
            assert suite.proc.wait(timeout=60) == 0, suite.out.read_text()
            box["thread"].join(timeout=30)
    finally:
        if suite.proc.poll() is None:
            suite.proc.kill()
    out = suite.out.read_text() + suite.planner_log()
    assert "  planner_node: stopped" in suite.out.read_text(), out
    assert "SIGKILL" not in out and not any(u in out for u in UNCLEAN), out
    assert "result" in box and "stopped" in box["result"].message

