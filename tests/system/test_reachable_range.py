"""The reachable range holds over /plan_jump: every target inside it plans, as the
node receives it, from a cache that holds the range alone (no solutions, no prefill),
within the default time limit; a target just above it is refused.

The range is found first with `terrain-jump reach` in a scratch cache; only its
reachable.json files are copied into the suite's (otherwise empty) cache directory.
"""

from __future__ import annotations

import json
import random
import re
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("terrain_msgs.msg")

from suite_support import TERRAIN_JUMP, Suite, bare_env, start_suite, stop_suite  # noqa: E402
from terrain_jump.planning import continuation  # noqa: E402
from terrain_jump.planning.service import DIRECT_MAX_ITER  # noqa: E402
from terrain_jump.ros import conversions  # noqa: E402
from terrain_jump.ros.clients import PlanJumpClient  # noqa: E402

pytestmark = [pytest.mark.slow]

TERRAINS = ("rigid", "poppy_seeds")
TARGETS_PER_TERRAIN = 30
# What one request may cost (see tests/core/planning/test_service.py).
REQUEST_ITERATION_BOUND = 8 * DIRECT_MAX_ITER + continuation.REQUEST_ITERATION_BUDGET


def find_ranges(terrains: tuple[str, ...], scratch: Path) -> dict[str, tuple[float, float, str]]:
    """Per terrain, (low, high, cache subdirectory name) from `terrain-jump reach --json`,
    the terrains' runs side by side (the search is bounded by iterations, not time, so
    it finds the same range however loaded the machine is)."""
    runs = {terrain: subprocess.Popen(
        [str(TERRAIN_JUMP), "reach", "--terrain", terrain, "--json", "--cache-dir",
         str(scratch)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=bare_env()) for terrain in terrains}
    found = {}
    for terrain, run in runs.items():
        try:
            stdout, stderr = run.communicate(timeout=600)
        finally:
            run.kill()
        assert run.returncode == 0, stderr
        out = json.loads(stdout)
        found[terrain] = (out["lowest_apex_height_m"], out["highest_apex_height_m"],
                          Path(out["cache_directory"]).name)
    return found


@pytest.fixture(scope="module")
def ranges() -> dict[str, tuple[float, float]]:
    return {}  # filled by the suite fixture, which finds the ranges


@pytest.fixture(scope="module")
def suite(tmp_path_factory: pytest.TempPathFactory,
          ranges: dict[str, tuple[float, float]]) -> Iterator[Suite]:
    tmp = tmp_path_factory.mktemp("reach_suite")
    scratch, cache = tmp / "scratch", tmp / "cache"
    for terrain, (low, high, name) in find_ranges(TERRAINS, scratch).items():
        ranges[terrain] = (low, high)
        (cache / name).mkdir(parents=True)
        shutil.copy(scratch / name / "reachable.json", cache / name / "reachable.json")
    assert not list(cache.glob("*/*.npz"))  # the range alone: no solution to start from
    s = start_suite(tmp, {"cache_dir": str(cache), "prefill_cache": False})
    yield s
    stop_suite(s)


@pytest.fixture(scope="module")
def client(suite: Suite) -> Iterator[PlanJumpClient]:
    c = PlanJumpClient(node_name="reach_test_client")
    c.wait_for_service(20.0)
    yield c
    c.close()


def iterations_of(message: str, plan_iterations: int) -> int:
    """All iterations of a request: the message's total when continuation ran."""
    total = re.search(r"(\d+) iterations in all", message)
    return int(total.group(1)) if total else plan_iterations


@pytest.mark.parametrize("terrain", TERRAINS)
def test_every_target_of_the_range_plans_and_one_above_is_refused(
    client: PlanJumpClient, ranges: dict[str, tuple[float, float]], terrain: str
) -> None:
    low, high = ranges[terrain]
    rng = random.Random(f"reach-{terrain}")
    targets = [low, high] + [rng.uniform(low, high) for _ in range(TARGETS_PER_TERRAIN - 2)]
    failures = []
    for target in targets:
        # time_limit 0: the node's default (2 s), as a client that sets nothing gets.
        response = client.call(client.request(target, terrain), 60.0).response
        if not response.success:
            failures.append((round(target, 5), response.message))
            continue
        plan = conversions.msg_to_plan(response.plan)
        assert abs(plan.predicted_apex_height_m - target) <= 0.002 * target + 1e-9
        assert iterations_of(response.message, plan.iterations) <= REQUEST_ITERATION_BOUND
    assert not failures, failures
    above = client.call(client.request(high + 0.002, terrain), 60.0).response
    assert not above.success
    assert "outside the reachable range" in above.message
    assert f"{low * 1e3:.1f} to {high * 1e3:.1f} mm" in above.message
