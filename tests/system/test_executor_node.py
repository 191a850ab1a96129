"""The executor as real processes: `terrain-jump launch sim` + `terrain-jump jump`, and
an executor node killed mid-jump, then started again.

Everything runs as a user would run it: `.venv/bin/terrain-jump` from a fresh
shell's environment (nothing sourced), on this run's ROS_DOMAIN_ID and
localhost discovery. The plans are the planner node's (or, for the killed
executor, the core planner's in this process).
"""

from __future__ import annotations

import json
import signal
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("terrain_msgs.action")

from suite_support import (  # noqa: E402
    SHORT_LEASE_ENV,
    TERRAIN_JUMP,
    ExecutorProcess,
    Suite,
    bare_env,
    spare_domain,
    start_suite,
    stop_suite,
)

#: Generous: DDS discovery, a cold solve and a real-time jump on a loaded machine.
WAIT_S = 120.0


def jump_cli(*args: str, timeout_s: float = WAIT_S) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(TERRAIN_JUMP), "jump", *args], capture_output=True, text=True,
                          env=bare_env(), timeout=timeout_s)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ([], "the following arguments are required: --height"),
        (["--height", "-0.06"], "--height"),
        (["--height", "abc"], "--height"),
        (["--height", "0.06", "--plugin", "a b"], "expected a plugin name"),
        (["--height", "0.06", "--timeout", "0"], "--timeout"),
        (["--height", "0.06", "--frobnicate"], "unrecognized arguments: --frobnicate"),
    ],
)
def test_jump_refuses_bad_flags_with_one_line(args: list[str], message: str) -> None:
    result = jump_cli(*args, timeout_s=60.0)
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    # (an unknown flag is refused by the top-level parser, as for every subcommand)
    assert len(lines) == 1 and lines[0].startswith("terrain-jump"), result.stderr
    assert ": error: " in lines[0]
    assert message in lines[0]


def other_domain() -> int:
    """A domain next to this run's, where the module's suite does not run."""
    return spare_domain(1)


def test_jump_without_a_suite_says_so(tmp_path: Path) -> None:
    env = bare_env(domain=other_domain())
    result = subprocess.run([str(TERRAIN_JUMP), "jump", "--height", "0.06", "--timeout", "2"],
                            capture_output=True, text=True, env=env, timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "no /plan_jump service" in result.stderr


@pytest.fixture(scope="module")
def suite(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Suite]:
    tmp = tmp_path_factory.mktemp("suite")
    s = start_suite(tmp, {"cache_dir": str(tmp / "cache"), "prefill_cache": False})
    s.wait_ready("executor_node")
    yield s
    stop_suite(s)


@pytest.mark.timing  # a real-time jump on the sim rig: run alone
def test_jump_plans_and_executes_on_the_sim_rig(suite: Suite) -> None:
    result = jump_cli("--height", "0.06", "--terrain", "poppy_seeds", "--plugin", "sim",
                      "--json")
    assert result.returncode == 0, result.stdout + result.stderr
    s = json.loads(result.stdout)
    assert s["success"] is True and s["status"] == "succeeded", s
    assert s["plan_id"].startswith("poppy_seeds-60.0mm")
    assert s["target_apex_height_m"] == 0.06
    assert s["predicted_apex_height_m"] == pytest.approx(0.06, abs=2e-3)
    # The sim camera saw the ball rise by about the planned height (matched rig).
    assert s["hop_height_m"] == pytest.approx(s["predicted_apex_height_m"], rel=0.15)
    assert s["camera_samples"] > 100
    # The observer (in the sim profile) fitted the apex and recorded the jump's bag.
    assert s["observed_apex_height_m"] == pytest.approx(s["predicted_apex_height_m"],
                                                        abs=0.003), s
    assert s["bag"] and Path(s["bag"]).parent == suite.logs.parent / "bags"
    assert (Path(s["bag"]) / "metadata.yaml").is_file()
    assert s["missed_segments"] == 0 and s["buffer_depth"] == 32
    assert "[jump]" in result.stderr  # progress, on stderr beside --json
    assert f"{s['plan_id']}: succeeded: jump done" in suite.node_log("executor_node")


@pytest.mark.timing  # the module's suite (its sim rig) serves it: with the jump, alone
def test_jump_dry_run_a_latched_plan_id_and_a_plan_for_another_terrain(suite: Suite) -> None:
    from terrain_jump.ros.clients import ExecuteJumpClient

    dry = jump_cli("--height", "0.06", "--terrain", "poppy_seeds", "--dry-run", "--json")
    assert dry.returncode == 0, dry.stdout + dry.stderr
    s = json.loads(dry.stdout)
    assert s["status"] == "dry_run" and s["segments_sent"] == 0, s
    # The plan is latched on /jump_plan: a goal may name it by its id alone.
    with ExecuteJumpClient(node_name="plan_id_test") as client:
        client.wait_for_server(WAIT_S)
        deadline = time.monotonic() + WAIT_S
        while True:  # the executor's subscription may still be matching
            out = client.execute(client.goal(plan_id=s["plan_id"], dry_run=True), WAIT_S)
            if out.success or time.monotonic() > deadline:
                break
            time.sleep(0.5)
    assert out.success and out.result.plan_id == s["plan_id"], out.result.message
    other = jump_cli("--height", "0.06", "--terrain", "rigid", "--json")
    assert other.returncode == 1, other.stdout + other.stderr
    s = json.loads(other.stdout)
    assert s["success"] is False and s["status"] == "rejected"
    assert "rigid" in s["message"]
    wrong = jump_cli("--height", "0.06", "--plugin", "copley", "--json")
    assert wrong.returncode == 1 and "'copley'" in json.loads(wrong.stdout)["message"]


@pytest.mark.timing  # real-time jumps under the watchdog: run alone
def test_the_executor_killed_mid_jump_starts_clean_again(tmp_path: Path) -> None:
    from terrain_jump.params import load_model_params
    from terrain_jump.planning.planner import plan_jump
    from terrain_jump.ros import conversions
    from terrain_jump.ros.clients import ExecuteJumpClient, NoServiceError

    plan = plan_jump(load_model_params("poppy_seeds"), 0.06, time_limit_s=30.0).plan
    assert plan is not None
    # A domain of its own: the module's suite (its own executor) may still be running.
    domain = other_domain()
    env = {"ROS_DOMAIN_ID": str(domain)}
    # A short DDS lease: the killed executor leaves the graph 2 s after the kill, not 20.
    first = ExecutorProcess(tmp_path, env=env | SHORT_LEASE_ENV, name="first")
    try:
        first.wait_ready(WAIT_S)
        feedback: list[Any] = []
        box: dict[str, Any] = {}
        with ExecuteJumpClient(node_name="kill_test", domain=domain) as client:
            client.wait_for_server(WAIT_S)

            def run() -> None:
                try:
                    box["out"] = client.execute(client.goal(conversions.plan_to_msg(plan)),
                                                WAIT_S, on_feedback=feedback.append)
                except NoServiceError as exc:
                    box["error"] = exc
                except BaseException as exc:  # reported by the assertion below
                    box["other"] = exc

            thread = threading.Thread(target=run, daemon=True)
            thread.start()
            deadline = time.monotonic() + WAIT_S
            while not any(fb.progress > 0.05 for fb in feedback):
                assert time.monotonic() < deadline, first.output()
                time.sleep(0.02)
            first.proc.send_signal(signal.SIGKILL)  # no clean-up at all
            first.proc.wait(timeout=30)
            thread.join(timeout=WAIT_S)
        # The client noticed the executor went away mid-jump, instead of hanging.
        assert "went away" in str(box.get("error", "")), box
        assert max(fb.progress for fb in feedback) < 1.0
    finally:
        first.close()
    second = ExecutorProcess(tmp_path, {"sim": {"realtime": False}}, env=env, name="second")
    try:
        second.wait_ready(WAIT_S)
        with ExecuteJumpClient(node_name="restart_test", domain=domain) as client:
            client.wait_for_server(WAIT_S)
            out = client.execute(client.goal(conversions.plan_to_msg(plan)), WAIT_S)
        assert out.success and out.result.status == "succeeded", out.result.message
        assert out.hop_height_m == pytest.approx(plan.predicted_apex_height_m, rel=0.15)
    finally:
        second.close()
    assert second.proc.returncode == 0, second.output()
    assert "stopped" in second.output()
