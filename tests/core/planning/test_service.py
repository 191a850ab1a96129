"""The planning service (what /plan_jump wraps) and its solution cache."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from terrain_jump.errors import ParameterError
from terrain_jump.params import load_model_params
from terrain_jump.planning.request import PlanRequest
from terrain_jump.planning.service import PlanningService
from terrain_jump.planning.solution_cache import SolutionCache
from terrain_jump.resources import default_params_dir

PARAMS_DIR = default_params_dir()


@pytest.fixture
def service(tmp_path: Path) -> PlanningService:
    return PlanningService(params_dir=PARAMS_DIR, default_terrain="rigid",
                           cache_dir=tmp_path / "cache")


@pytest.mark.parametrize(
    "request_, match",
    [
        (PlanRequest(float("nan")), "finite"),
        (PlanRequest(float("inf")), "finite"),
        (PlanRequest(0.0), "> 0"),
        (PlanRequest(-0.06), "> 0"),
        (PlanRequest(1e308), "at most 10 m"),
        (PlanRequest(0.06, terrain="sand"), "unknown terrain 'sand'; known terrains: "
                                            "poppy_seeds, rigid"),
        (PlanRequest(0.06, nodes_per_phase=3), r"nodes_per_phase must be in \[5, 201\]"),
        (PlanRequest(0.06, nodes_per_phase=500), r"nodes_per_phase must be in \[5, 201\]"),
        (PlanRequest(0.06, time_limit_s=-1.0), "time_limit must be > 0"),
        (PlanRequest(0.06, time_limit_s=float("nan")), "time_limit must be > 0"),
    ],
)
def test_bad_requests_get_a_specific_message(service, request_, match):
    response = service.plan(request_)
    assert not response.success and response.plan is None
    assert re.search(match, response.message), response.message


def test_defaults_fill_empty_fields_and_the_cache_warm_starts(service):
    first = service.plan(PlanRequest(0.05))  # terrain "" -> rigid, nodes 0 -> 31
    assert first.success, first.message
    assert first.plan.terrain == "rigid" and first.plan.warm_start_from == ""
    assert len(first.plan.time) == 61
    second = service.plan(PlanRequest(0.055))
    assert second.success
    assert second.plan.warm_start_from == "cache:rigid:50.0mm"
    assert second.plan.iterations < first.plan.iterations
    cold = service.plan(PlanRequest(0.055, cold_start=True))
    assert cold.success and cold.plan.warm_start_from == ""


def test_cache_persists_across_service_instances(tmp_path):
    cache_dir = tmp_path / "cache"
    a = PlanningService(params_dir=PARAMS_DIR, default_terrain="rigid", cache_dir=cache_dir)
    assert a.plan(PlanRequest(0.05)).success
    b = PlanningService(params_dir=PARAMS_DIR, default_terrain="rigid", cache_dir=cache_dir)
    response = b.plan(PlanRequest(0.052))
    assert response.success and response.plan.warm_start_from.startswith("cache:rigid")


def test_unreachable_target_is_refused_fast_with_the_range(service):
    service.cache_for("rigid", 31).store_reachable(0.005, 0.2)
    response = service.plan(PlanRequest(0.3))
    assert not response.success
    assert "outside the reachable range on rigid: 5.0 to 200.0 mm" in response.message
    # No solve ran: nothing was planned, so nothing was cached.
    assert response.plan is None
    assert service.cache_for("rigid", 31).targets() == []


def test_changed_parameters_use_another_cache(tmp_path):
    params_dir = tmp_path / "params"
    shutil.copytree(PARAMS_DIR, params_dir)
    cache_dir = tmp_path / "cache"
    a = PlanningService(params_dir=params_dir, default_terrain="rigid", cache_dir=cache_dir)
    assert a.plan(PlanRequest(0.05)).success
    robot = params_dir / "robot.yaml"
    robot.write_text(robot.read_text().replace("spring_damping_n_s_per_m: 3.0",
                                               "spring_damping_n_s_per_m: 4.0"))
    b = PlanningService(params_dir=params_dir, default_terrain="rigid", cache_dir=cache_dir)
    response = b.plan(PlanRequest(0.05))
    assert response.success and response.plan.warm_start_from == ""
    assert len(list(cache_dir.iterdir())) == 2


def test_a_stored_solution_of_another_formulation_is_never_used(tmp_path):
    """A cache written by an older planner (other NLP shapes) must not crash a warm
    start: it lives in another directory, and a mis-shaped guess starts cold."""
    service = PlanningService(params_dir=PARAMS_DIR, default_terrain="rigid",
                              cache_dir=tmp_path)
    params = load_model_params("rigid", PARAMS_DIR)
    old = SolutionCache(tmp_path, params, 31, structure="an older formulation")
    old.store(0.05, (np.zeros(10), np.zeros(10), np.zeros(7)), objective=1.0)
    assert old.directory != service.cache_for("rigid", 31).directory
    # The same mis-shaped guess put where the service looks is ignored, not fatal.
    service.cache_for("rigid", 31).store(0.05, (np.zeros(10), np.zeros(10), np.zeros(7)),
                                         objective=1.0)
    response = service.plan(PlanRequest(0.05))
    assert response.success, response.message
    assert response.plan.iterations > 5  # solved from zeros


def test_bad_service_configuration_is_refused(tmp_path):
    with pytest.raises(ParameterError, match="default terrain 'mud'"):
        PlanningService(params_dir=PARAMS_DIR, default_terrain="mud", cache_dir=tmp_path)
    with pytest.raises(ParameterError, match="nodes per phase"):
        PlanningService(params_dir=PARAMS_DIR, default_terrain="rigid",
                        default_nodes_per_phase=2, cache_dir=tmp_path)


def test_solution_cache_round_trip_nearest_and_corruption(tmp_path):
    params = load_model_params("rigid", PARAMS_DIR)
    cache = SolutionCache(tmp_path, params, 31)
    assert cache.nearest(0.05) is None
    guess = (np.arange(3.0), np.zeros(3), np.ones(2))
    cache.store(0.05, guess, objective=1.0, target_offset_m=-0.001)
    cache.store(0.08, (np.arange(3.0) * 2, np.zeros(3), np.ones(2)), objective=2.0)
    hit = cache.nearest(0.06)
    assert hit.target_m == 0.05 and hit.target_offset_m == -0.001
    np.testing.assert_array_equal(hit.guess[0], guess[0])
    assert cache.nearest(0.075).target_m == 0.08
    # A worse solution for the same target does not replace a better one.
    cache.store(0.05, (np.full(3, 9.0), np.zeros(3), np.ones(2)), objective=5.0)
    np.testing.assert_array_equal(cache.nearest(0.05).guess[0], guess[0])
    # A corrupted file is skipped and forgotten.
    (cache.directory / "target_0.08000.npz").write_bytes(b"not a numpy file")
    fresh = SolutionCache(tmp_path, params, 31)
    assert fresh.nearest(0.079).target_m == 0.05
    assert not (cache.directory / "target_0.08000.npz").exists()
    # no temporary files left behind
    assert not [p for p in cache.directory.iterdir() if p.name.startswith(".")]
    cache.store_reachable(0.005, 0.2)
    assert SolutionCache(tmp_path, params, 31).load_reachable() == (0.005, 0.2)
