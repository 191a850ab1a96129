"""A planning request checks itself once, where it enters: defaults filled in, or an
error naming the field at fault (no solve, no parameter files read)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from terrain_jump.errors import PlanningError
from terrain_jump.planning.outcome import PlanStatus
from terrain_jump.planning.request import (
    DEFAULT_NODES_PER_PHASE,
    DEFAULT_TIME_LIMIT_S,
    NODES_PER_PHASE_RANGE,
    TIME_LIMIT_RANGE_S,
    PlanRequest,
    RequestError,
    ResolvedRequest,
)

KNOWN = ("poppy_seeds", "rigid")


def resolve(request: PlanRequest) -> ResolvedRequest:
    # Defaults unlike the module's, so that a default taken from the wrong place shows.
    return request.resolve(known_terrains=KNOWN, default_terrain="rigid",
                           default_nodes_per_phase=21, default_time_limit_s=3.5)


def test_empty_fields_take_the_defaults():
    assert resolve(PlanRequest(0.05)) == ResolvedRequest(
        target_apex_height_m=0.05, terrain="rigid", nodes_per_phase=21, time_limit_s=3.5,
        cold_start=False,
    )
    # -0.0 is "0" too (a float field of a ROS message may carry it).
    assert resolve(PlanRequest(0.05, time_limit_s=-0.0)).time_limit_s == 3.5


def test_given_fields_are_kept():
    resolved = resolve(PlanRequest(0.07, "poppy_seeds", 41, True, 0.5))
    assert resolved == ResolvedRequest(0.07, "poppy_seeds", 41, 0.5, True)
    # A request's own time limit need not be inside the node parameter's range.
    assert resolve(PlanRequest(0.07, time_limit_s=1e-3)).time_limit_s == 1e-3
    assert resolve(PlanRequest(0.07, time_limit_s=1e308)).time_limit_s == 1e308


def test_an_integer_target_resolves_to_a_float():
    resolved = resolve(PlanRequest(1, "rigid"))
    assert isinstance(resolved.target_apex_height_m, float) and resolved.target_apex_height_m == 1


@pytest.mark.parametrize(
    "request_, field, status, message",
    [
        (PlanRequest(math.nan), "target_apex_height", PlanStatus.BAD_REQUEST,
         "target_apex_height must be finite, got nan"),
        (PlanRequest(-math.inf), "target_apex_height", PlanStatus.BAD_REQUEST,
         "target_apex_height must be finite, got -inf"),
        (PlanRequest(0.0), "target_apex_height", PlanStatus.BAD_REQUEST,
         "target_apex_height must be > 0 m (the rise of the rod at apex), got 0.0"),
        (PlanRequest(10.5), "target_apex_height", PlanStatus.BAD_REQUEST,
         "target_apex_height must be at most 10 m (a hop of this robot is centimetres), "
         "got 10.5"),
        (PlanRequest("0.05"), "target_apex_height", PlanStatus.BAD_REQUEST,
         "target_apex_height must be a number, got '0.05'"),
        (PlanRequest(True), "target_apex_height", PlanStatus.BAD_REQUEST,
         "target_apex_height must be a number, got True"),
        (PlanRequest(0.05, "sand"), "terrain", PlanStatus.UNKNOWN_TERRAIN,
         "unknown terrain 'sand'; known terrains: poppy_seeds, rigid"),
        (PlanRequest(0.05, " rigid"), "terrain", PlanStatus.UNKNOWN_TERRAIN,
         "unknown terrain ' rigid'; known terrains: poppy_seeds, rigid"),
        (PlanRequest(0.05, nodes_per_phase=4), "nodes_per_phase", PlanStatus.BAD_REQUEST,
         "nodes_per_phase must be in [5, 201] (0: default 21), got 4"),
        (PlanRequest(0.05, nodes_per_phase=2**32 - 1), "nodes_per_phase",
         PlanStatus.BAD_REQUEST,
         "nodes_per_phase must be in [5, 201] (0: default 21), got 4294967295"),
        (PlanRequest(0.05, nodes_per_phase=31.5), "nodes_per_phase",
         PlanStatus.BAD_REQUEST, "nodes_per_phase must be an integer, got 31.5"),
        (PlanRequest(0.05, time_limit_s=-1.0), "time_limit", PlanStatus.BAD_REQUEST,
         "time_limit must be > 0 s (0: default), got -1.0"),
        (PlanRequest(0.05, time_limit_s=math.inf), "time_limit", PlanStatus.BAD_REQUEST,
         "time_limit must be > 0 s and finite (0: default), got inf"),
        (PlanRequest(0.05, time_limit_s=math.nan), "time_limit", PlanStatus.BAD_REQUEST,
         "time_limit must be > 0 s and finite (0: default), got nan"),
    ],
)
def test_a_bad_field_is_named_with_its_status(request_, field, status, message):
    with pytest.raises(RequestError) as info:
        resolve(request_)
    assert info.value.field == field and info.value.status is status
    assert str(info.value) == message
    assert isinstance(info.value, PlanningError)


def test_fields_are_checked_in_order_target_terrain_nodes_time_limit():
    request = PlanRequest(math.nan, "sand", 3, time_limit_s=-1.0)  # every field wrong
    order = []
    for fixed in ({"target_apex_height_m": 0.05}, {"terrain": "rigid"},
                  {"nodes_per_phase": 0}, {"time_limit_s": 0.0}):
        with pytest.raises(RequestError) as info:
            resolve(request)
        order.append(info.value.field)
        request = dataclasses.replace(request, **fixed)
    assert order == ["target_apex_height", "terrain", "nodes_per_phase", "time_limit"]
    assert resolve(request).terrain == "rigid"


def test_the_module_defaults_are_inside_their_ranges():
    low, high = NODES_PER_PHASE_RANGE
    assert low <= DEFAULT_NODES_PER_PHASE <= high
    low_s, high_s = TIME_LIMIT_RANGE_S
    assert low_s <= DEFAULT_TIME_LIMIT_S <= high_s
    resolved = PlanRequest(0.05).resolve(known_terrains=KNOWN, default_terrain="rigid")
    assert resolved.nodes_per_phase == DEFAULT_NODES_PER_PHASE
    assert resolved.time_limit_s == DEFAULT_TIME_LIMIT_S


def test_refusals_are_the_statuses_given_before_any_solve():
    refused = {s for s in PlanStatus if s.refused}
    assert refused == {PlanStatus.BAD_REQUEST, PlanStatus.UNKNOWN_TERRAIN,
                       PlanStatus.OUT_OF_RANGE, PlanStatus.BUSY}
    assert PlanStatus.TIME_LIMIT == "time_limit" and f"{PlanStatus.PLANNED}" == "planned"
