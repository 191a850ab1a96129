"""`terrain-jump call plan` and `terrain-jump demo`, run as a person runs them:
`.venv/bin/terrain-jump` with nothing sourced, against a suite started with
`terrain-jump launch` in a separate process (localhost DDS, this run's
domain), and a real `terrain-jump demo` (its own suite, on another domain).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("terrain_msgs.srv")

from suite_support import TEST_DISCOVERY_WAIT_S, bare_env, spare_domain  # noqa: E402
from terrain_jump.plan import load_plan  # noqa: E402

TERRAIN_JUMP = Path(sys.executable).parent / "terrain-jump"
DOMAIN = int(os.environ["ROS_DOMAIN_ID"])  # this run's (tests/conftest.py)

pytestmark = [pytest.mark.ros]


def other_domain(k: int) -> int:
    """Another domain of this run (k = 1, 2), for a suite (or none) apart from the
    fixture's."""
    return spare_domain(4 + k)


def cli(*args: str, domain: int = DOMAIN, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([str(TERRAIN_JUMP), *args], capture_output=True, text=True,
                          env=bare_env(domain), timeout=timeout)


# --- bad input, no service ----------------------------------------------------------


def test_help_lists_call_and_demo() -> None:
    out = cli("--help").stdout
    assert "call" in out and "demo" in out
    help_text = cli("call", "plan", "--help").stdout
    assert "ros2 service call /plan_jump" in help_text and "--timeout" in help_text
    assert "out/demo" in cli("demo", "--help").stdout


def test_no_service_exits_2_and_says_so_within_the_timeout() -> None:
    domain = other_domain(1)
    t0 = time.monotonic()
    r = cli("call", "plan", "--height", "0.06", "--timeout", "2", domain=domain)
    took = time.monotonic() - t0
    assert r.returncode == 2, r.stdout + r.stderr
    assert r.stderr.strip().endswith(
        f"no /plan_jump service on ROS_DOMAIN_ID={domain} (is `terrain-jump launch` running?)"
    ), r.stderr
    assert r.stdout == ""
    assert took < 15.0


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--height", "abc"], "argument --height: expected a number, got 'abc'"),
        (["--height", "-0.01"], "argument --height: expected a finite number > 0"),
        (["--height", "0"], "argument --height: expected a finite number > 0"),
        (["--height", "nan"], "argument --height: expected a finite number > 0"),
        (["--height", "inf"], "argument --height: expected a finite number > 0"),
        ([], "the following arguments are required: --height"),
        (["--height", "0.06", "--nodes", "1000"], "argument --nodes: must be in [5, 201]"),
        (["--height", "0.06", "--time-limit", "-1"], "argument --time-limit"),
        (["--height", "0.06", "--out", "/nonexistent/dir/p.json"],
         "the directory /nonexistent/dir does not exist"),
        (["--height", "0.06", "--out", "/tmp"], "--out: /tmp: is a directory, not a file"),
        (["--height", "0.06", "--out", ""], "argument --out: the path is empty"),
        (["--height", "0.06", "--out", "/dev/null"], "is not a regular file"),
    ],
)
def test_bad_input_exits_2_before_any_call(args: list[str], expected: str) -> None:
    r = cli("call", "plan", *args, domain=other_domain(1))
    assert r.returncode == 2, r.stdout + r.stderr
    assert expected in r.stderr, r.stderr
    assert "no /plan_jump service" not in r.stderr  # refused before talking to DDS


def test_demo_refuses_a_bad_height() -> None:
    r = cli("demo", "--height", "-1", domain=other_domain(1))
    assert r.returncode == 2 and "argument --height" in r.stderr, r.stderr


# --- against a launched suite -----------------------------------------------------------


@pytest.fixture(scope="module")
def suite(tmp_path_factory: pytest.TempPathFactory) -> Iterator[subprocess.Popen[str]]:
    tmp = tmp_path_factory.mktemp("client_suite")
    override = tmp / "override.yaml"
    override.write_text(
        "planner_node:\n  ros__parameters:\n"
        f"    cache_dir: {str(tmp / 'cache')!r}\n    prefill_cache: false\n"
        f"    discovery_wait_s: {TEST_DISCOVERY_WAIT_S}\n",
        encoding="utf-8",
    )
    out = (tmp / "launch.out").open("w")
    proc = subprocess.Popen(
        [str(TERRAIN_JUMP), "launch", "sim", "--params", str(override),
         "--log-dir", str(tmp / "logs")],
        stdout=out, stderr=subprocess.STDOUT, env=bare_env(), text=True,
    )
    log = tmp / "logs" / "latest" / "planner_node.log"
    deadline = time.monotonic() + 60
    while not (log.exists() and "ready:" in log.read_text(errors="replace")):
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise AssertionError((tmp / "launch.out").read_text())
        time.sleep(0.2)
    yield proc
    proc.send_signal(2)
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    out.close()


def test_call_plan_gets_a_plan_and_writes_a_plan_file(
    suite: subprocess.Popen[str], tmp_path: Path
) -> None:
    plan_path = tmp_path / "plan.json"
    r = cli("call", "plan", "--height", "0.06", "--terrain", "rigid", "--time-limit", "10",
            "--out", str(plan_path), "--json")
    assert r.returncode == 0, r.stdout + r.stderr
    s = json.loads(r.stdout)  # one object, nothing else on stdout
    assert s["success"] is True and s["message"].startswith("planned 60.0 mm on rigid")
    assert s["terrain"] == "rigid" and s["target_apex_height_m"] == 0.06
    assert abs(s["predicted_apex_height_m"] - 0.06) < 0.0006
    assert s["iterations"] > 0 and 0 < s["solve_time_s"] < s["round_trip_s"]
    assert s["solver_status"] == "Solve_Succeeded" and s["out"] == str(plan_path)
    assert s["ros_domain_id"] == DOMAIN
    plan = load_plan(plan_path)
    assert plan.id == s["plan_id"] and len(plan.time) == s["samples"]
    assert math.isclose(plan.predicted_apex_height_m, s["predicted_apex_height_m"])

    # The file is what `terrain-jump simulate` executes: it reaches the target.
    sim = subprocess.run([str(TERRAIN_JUMP), "simulate", str(plan_path), "--json"],
                         capture_output=True, text=True, env=bare_env(), timeout=120)
    assert sim.returncode == 0, sim.stderr
    hop = json.loads(sim.stdout)["hop_height_m"]
    assert abs(hop - 0.06) <= 0.01 * 0.06


def test_call_plan_text_report_and_a_refusal_exits_1(suite: subprocess.Popen[str]) -> None:
    ok = cli("call", "plan", "--height", "0.06", "--terrain", "rigid")
    assert ok.returncode == 0, ok.stdout + ok.stderr
    lines = ok.stdout.splitlines()
    assert lines[0] == "success: true" and lines[1].startswith("message: planned 60.0 mm")
    assert any(ln.strip().startswith("predicted apex") for ln in lines)
    assert any(ln.strip().startswith("round trip") and "ms" in ln for ln in lines)

    bad = cli("call", "plan", "--height", "0.06", "--terrain", "moon_dust")
    assert bad.returncode == 1, bad.stdout + bad.stderr
    assert bad.stdout.startswith("success: false\nmessage: unknown terrain 'moon_dust'")
    assert "poppy_seeds" in bad.stdout  # the known terrains are listed
    high = cli("call", "plan", "--height", "5", "--terrain", "rigid", "--time-limit", "1",
               "--json")
    assert high.returncode == 1
    assert json.loads(high.stdout)["success"] is False


# --- the demo -------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.timing  # a real-time jump on the sim rig: run alone
def test_demo_runs_end_to_end(tmp_path: Path) -> None:
    out_dir, logs = tmp_path / "out", tmp_path / "logs"
    domain = other_domain(2)
    r = cli("demo", "--out-dir", str(out_dir), "--log-dir", str(logs), "--domain-id",
            str(domain), "--json", domain=domain, timeout=280)
    assert r.returncode == 0, r.stdout + r.stderr
    out = r.stdout
    for text in ("[demo] asking /plan_jump for 60.0 mm on poppy_seeds",
                 "[demo] asking /plan_jump for 60.0 mm on rigid",
                 "[launch] started planner_node (pid", "[demo] suite stopped cleanly",
                 "[launch] all nodes stopped"):
        assert text in out, out
    rows = [ln.split() for ln in out.splitlines()
            if ln.startswith(("poppy_seeds ", "rigid "))]
    assert [(row[0], row[1]) for row in rows] == [
        ("poppy_seeds", "poppy_seeds"), ("rigid", "rigid"), ("rigid", "poppy_seeds")]
    summary = json.loads(out[out.index("\n{") + 1:])
    assert summary["suite_stopped_cleanly"] and summary["domain_id"] == domain
    assert all(q["success"] for q in summary["requests"])
    own = [run for run in summary["runs"] if run["plan_terrain"] == run["executed_on"]]
    for run in own:  # each plan reaches its target on its own terrain (1 %)
        assert abs(run["error_pct"]) <= 1.0, run
    control = next(run for run in summary["runs"] if run["plan_terrain"] != run["executed_on"])
    # the paper's control group: a rigid plan on poppy seeds falls far short
    assert control["error_pct"] < -25.0, control
    for name in ("poppy_seeds_60mm.png", "rigid_60mm.png", "rigid_60mm_on_poppy_seeds.png",
                 "comparison.png", "plan_poppy_seeds_60mm.json", "plan_rigid_60mm.json"):
        assert (out_dir / name).stat().st_size > 0, name
    assert load_plan(out_dir / "plan_rigid_60mm.json").terrain == "rigid"
    # It ends with the observer's bag of the rig's jump, its info and its report.
    bag = summary["rig_jump"]["bag"]
    assert bag and Path(bag).parent == out_dir / "bags" and (Path(bag) / "metadata.yaml").is_file()
    assert f"$ terrain-jump bag info {bag}" in out and "Observed apex:" in out
    report = summary["bag_report"]
    assert report["plan_id"] == summary["rig_jump"]["plan_id"]  # the executed plan's bag
    assert abs(report["apex_height_m"] - report["predicted_apex_height_m"]) < 0.003, report
    assert (out_dir / "jump_report.png").stat().st_size > 0
    log = (logs / "latest" / "planner_node.log").read_text()
    assert "plan_jump apex 0.06 m on poppy_seeds: planned" in log and "stopped" in log
    # nothing left running: the planner's pid is gone
    pid = int(out.split("[launch] started planner_node (pid ")[1].split(")")[0])
    assert not Path(f"/proc/{pid}").exists()
