"""The planning service (what /plan_jump wraps) and its solution cache."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from terrain_jump.errors import ParameterError
from terrain_jump.params import load_model_params
from terrain_jump.planning import continuation
from terrain_jump.planning.outcome import PlanStatus, WarmHints
from terrain_jump.planning.request import PlanRequest
from terrain_jump.planning.service import DIRECT_MAX_ITER, PlanningService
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
    cache.store(0.05, guess, objective=1.0, hints=WarmHints(target_offset_m=-0.001))
    cache.store(0.08, (np.arange(3.0) * 2, np.zeros(3), np.ones(2)), objective=2.0)
    hit = cache.nearest(0.06)
    assert hit.target_m == 0.05 and hit.hints.target_offset_m == -0.001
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


# --- the reachable range holds, for any node count ----------------------------------------

# What one request may cost: a direct attempt (up to 4 solves of DIRECT_MAX_ITER, each
# possibly with the scaling fallback) and the continuation's budget.
REQUEST_ITERATION_BOUND = 8 * DIRECT_MAX_ITER + continuation.REQUEST_ITERATION_BUDGET


@pytest.fixture(scope="module")
def ranges(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[float, float]]:
    """Each terrain's reachable range, found once (in a cache of its own)."""
    cache_dir = tmp_path_factory.mktemp("range_cache")
    finder = PlanningService(params_dir=PARAMS_DIR, default_terrain="rigid",
                             cache_dir=cache_dir)
    found = {t: finder.find_reachable_range(t) for t in ("rigid", "poppy_seeds")}
    assert all(r is not None for r in found.values()), found
    return found  # type: ignore[return-value]


@pytest.mark.slow
@pytest.mark.parametrize("terrain", ["rigid", "poppy_seeds"])
def test_every_target_of_the_range_plans_from_an_empty_cache(tmp_path, ranges, terrain):
    """30 seeded random targets across the range, as the service receives them, from a
    cache that holds the range alone: all planned within the iteration bound; a target
    just above is refused before any solve."""
    low, high = ranges[terrain]
    assert low <= 0.03 and high >= 0.09  # the paper's range at least
    service = PlanningService(params_dir=PARAMS_DIR, default_terrain=terrain,
                              cache_dir=tmp_path / "cache")
    service.cache_for(terrain, 31).store_reachable(low, high)
    rng = np.random.default_rng(20261216)
    targets = [low, high, *rng.uniform(low, high, 28)]
    for target in targets:
        response = service.plan(PlanRequest(float(target), terrain))
        assert response.success, (target, response.message)
        assert 0 < response.iterations <= REQUEST_ITERATION_BOUND, response.message
        hop = response.plan.predicted_apex_height_m
        assert abs(hop - target) <= 0.002 * target + 1e-9  # verified in simulation
    outside = service.plan(PlanRequest(high + 0.002, terrain))
    assert outside.status is PlanStatus.OUT_OF_RANGE and outside.iterations == 0
    assert f"{low * 1e3:.1f} to {high * 1e3:.1f} mm" in outside.message


@pytest.mark.parametrize("terrain, target", [("rigid", 0.14), ("poppy_seeds", 0.0985)])
def test_a_high_target_plans_from_an_empty_cache_by_continuation(tmp_path, terrain, target):
    """What the service falls back on when a direct attempt fails: the range search's
    grid walked from the cold-start anchor (stepping stones left in the cache), within
    the per-request budget, the target itself verified."""
    service = PlanningService(params_dir=PARAMS_DIR, default_terrain=terrain,
                              cache_dir=tmp_path / "cache")
    cache = service.cache_for(terrain, 31)
    chain = continuation.plan_by_continuation(
        service.params_for(terrain), target, nodes_per_phase=31, cache=cache,
        top_m=target + 0.001, time_limit_s=2.0)
    assert chain.outcome is not None and chain.outcome.success, chain.message
    assert chain.iterations <= continuation.REQUEST_ITERATION_BUDGET
    assert chain.outcome.iterations <= chain.iterations
    hop = chain.outcome.plan.predicted_apex_height_m
    assert abs(hop - target) <= 0.002 * target
    top = 0.1 if terrain == "poppy_seeds" else 0.2
    grid = {round(continuation.grid_point(k), 5) for k in range(0, 30)
            if continuation.grid_point(k) <= min(top, target + 0.001) + 1e-9}
    assert grid <= set(cache.targets())
    assert chain.steps == len(grid)


@pytest.mark.parametrize("nodes", [11, 61])
def test_above_the_range_is_refused_before_any_solve_at_any_node_count(service, nodes):
    service.cache_for("rigid", 31).store_reachable(0.005, 0.2)
    response = service.plan(PlanRequest(3.0, "rigid", nodes))
    assert response.status is PlanStatus.OUT_OF_RANGE, response.message
    assert response.iterations == 0 and response.plan is None
    assert service.cache_for("rigid", nodes).targets() == []  # no solve ran
    assert "5.0 to 200.0 mm" in response.message
    assert f"that is the range at 31 nodes per phase, the one at {nodes} is not known" in (
        response.message)
    assert f"`terrain-jump reach --terrain rigid --nodes {nodes}`" in response.message


def test_a_node_counts_own_range_applies_once_known(service):
    service.cache_for("rigid", 31).store_reachable(0.005, 0.2)
    service.cache_for("rigid", 11).store_reachable(0.005, 0.1)
    response = service.plan(PlanRequest(0.15, "rigid", 11))
    assert response.status is PlanStatus.OUT_OF_RANGE and response.iterations == 0
    assert "5.0 to 100.0 mm" in response.message and "31 nodes" not in response.message


def test_an_identical_request_is_served_from_the_cache(service):
    first = service.plan(PlanRequest(0.06))
    assert first.success and first.iterations > 0
    again = service.plan(PlanRequest(0.06))
    assert again.success and again.iterations == 0
    assert again.message.startswith("planned 60.0 mm on rigid: served from the cache")
    assert "0 iterations" not in again.message
    assert again.plan.z_d == first.plan.z_d and again.plan.id != first.plan.id
    assert again.plan.iterations == 0
    assert again.plan.warm_start_from == f"cache:plan:{first.plan.id}"
    # A cold start asked for is solved, not served.
    cold = service.plan(PlanRequest(0.06, cold_start=True))
    assert cold.success and cold.iterations > 0


def test_a_refusal_at_another_node_count_builds_no_nlp(service):
    """Without a range of its own on disk, a node count's cache (and its NLP, seconds
    to build at 201 nodes) is not opened just to refuse."""
    service.cache_for("rigid", 31).store_reachable(0.005, 0.2)
    response = service.plan(PlanRequest(0.5, "rigid", 201))
    assert response.status is PlanStatus.OUT_OF_RANGE and response.iterations == 0
    assert ("rigid", 201) not in service._caches
    assert "`terrain-jump reach --terrain rigid --nodes 201`" in response.message
