"""``terrain-jump reach``: found once, then read from the cache; refusals."""

from __future__ import annotations

import json

import pytest

from terrain_jump.cli.main import main
from terrain_jump.planning.request import PlanRequest
from terrain_jump.planning.service import PlanningService
from terrain_jump.resources import default_params_dir

pytestmark = pytest.mark.usefixtures("private_cache")


@pytest.mark.slow
def test_reach_is_found_cached_and_then_refuses_plans_outside_it(cli, tmp_path):
    # 11 nodes per phase keep the search to a few seconds.
    code, out, err = cli("reach", "--terrain", "rigid", "--nodes", "11", "--json")
    assert code == 0, err
    found = json.loads(out)
    assert found["success"] is True and found["from_cache"] is False
    low, high = found["lowest_apex_height_m"], found["highest_apex_height_m"]
    assert 0.0 < low < 0.03 and 0.1 < high < 0.3  # covers the paper's range
    assert "reachability rigid" not in out  # progress goes to stderr, JSON alone to stdout

    code, out, _ = cli("reach", "--terrain", "rigid", "--nodes", "11")
    assert code == 0 and "from the cache" in out
    assert f"{low * 1e3:.1f} to {high * 1e3:.1f} mm" in out

    # The planner now refuses a target above the range without solving: the refusal
    # (made before any solve, planner.plan_jump) quotes the range found above.
    service = PlanningService(params_dir=default_params_dir(), default_terrain="rigid",
                              cache_dir=tmp_path / "cache")
    response = service.plan(PlanRequest(high + 0.01, "rigid", 11))
    assert not response.success and "outside the reachable range" in response.message
    assert response.plan is None and f"{low * 1e3:.1f} to {high * 1e3:.1f} mm" in response.message


def test_unknown_range_is_named_in_the_message_of_a_failed_plan(tmp_path):
    service = PlanningService(params_dir=default_params_dir(), default_terrain="rigid",
                              cache_dir=tmp_path / "cache")
    response = service.plan(PlanRequest(0.5, "rigid", 5, time_limit_s=2.0))
    assert not response.success
    assert "terrain-jump reach --terrain rigid" in response.message


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--terrain", "sand"], "unknown terrain 'sand'; known terrains: poppy_seeds, rigid"),
        (["--terrain", "rigid", "--nodes", "2"], "--nodes"),
        (["--terrain", "rigid", "--params-dir", "/nonexistent"], "no terrains/ directory"),
        (["--nodes", "11"], "--terrain"),
    ],
)
def test_bad_input_is_refused(capsys, argv, message):
    with pytest.raises(SystemExit) as info:
        code = main(["reach", *argv])
        raise SystemExit(code)
    assert info.value.code == 2
    assert message in capsys.readouterr().err
