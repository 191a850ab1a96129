"""Sampling a plan into segments, and the checks that refuse a plan before motion."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hardware_support import model, short_plan
from terrain_jump.execution.checks import check_plan
from terrain_jump.execution.outcome import PlanRejectedError
from terrain_jump.execution.schedule import build_segments
from terrain_jump.hardware.interface import LinkCheck, SegmentTiming

TIMING = SegmentTiming(default_s=0.002, min_s=0.001, max_s=0.255, quantum_s=0.001)


def test_segments_sample_the_whole_command_by_time() -> None:
    params = model()
    plan = short_plan(params, duration_s=0.1, amplitude_m=0.01, samples=81, landing_s=0.05)
    schedule, segments = build_segments(plan, TIMING)
    assert segments[0].time_s == 0.0 and segments[0].duration_s == 0.0
    assert all(s.index == k for k, s in enumerate(segments))
    assert all(s.duration_s == pytest.approx(0.002) for s in segments[1:])
    # through the landing samples: 0.15 s at 2 ms is 75 steps, 76 points
    assert schedule.segment_count == len(segments) == 76
    assert schedule.duration_s == pytest.approx(0.15)
    # the raised cosine z = A/2 (1 - cos(2 pi t / T)) itself, not the code's own curve
    w = 2 * math.pi / 0.1
    stroke = [s for s in segments if s.time_s <= 0.1]
    expected = [0.005 * (1 - math.cos(w * s.time_s)) for s in stroke]
    assert np.allclose([s.position_m for s in stroke], expected, atol=1e-7)
    assert np.allclose([s.velocity_m_per_s for s in stroke],
                       [0.005 * w * math.sin(w * s.time_s) for s in stroke], atol=1e-4)
    assert segments[-1].position_m == 0.0 and segments[-1].velocity_m_per_s == 0.0


def test_a_duration_the_drive_does_not_take_is_refused() -> None:
    plan = short_plan(model())
    with pytest.raises(PlanRejectedError, match="2.5 ms"):
        build_segments(plan, TIMING, segment_duration_s=0.0025)
    _, segments = build_segments(plan, TIMING, segment_duration_s=0.005)
    assert segments[1].duration_s == 0.005


def rejected(plan, params=None, **kwargs) -> str:  # type: ignore[no-untyped-def]
    params = params or model()
    _, segments = build_segments(plan, TIMING) if not kwargs.pop("unsampled", False) else (
        None, [])
    with pytest.raises(PlanRejectedError) as info:
        check_plan(plan, model=params, terrain=kwargs.pop("terrain", params.terrain.name),
                   segments=segments, **kwargs)
    return str(info.value)


def test_a_good_plan_passes() -> None:
    params = model()
    plan = short_plan(params)
    schedule, segments = build_segments(plan, TIMING)
    link = check_plan(plan, model=params, terrain="poppy_seeds", segments=segments,
                      schedule=schedule, link=lambda s: LinkCheck(ok=True))
    assert link is not None and link.ok


def test_nan_and_disordered_times_are_named() -> None:
    plan = short_plan(model())
    plan.z_d[5] = float("nan")
    assert "z_d[5]" in rejected(plan, unsampled=True)
    plan = short_plan(model())
    plan.time[7] = plan.time[6]
    message = rejected(plan, unsampled=True)
    assert "increase" in message and "sample 7" in message


def test_another_terrain_or_parameter_set_is_refused_unless_overridden() -> None:
    params = model()
    plan = short_plan(params)
    assert "rigid" in rejected(plan, model("rigid"), terrain="rigid")
    stiffer = params.scaled({"robot.spring_stiffness_n_per_m": 1.1})
    message = rejected(plan, stiffer)
    assert "robot.spring_stiffness_n_per_m" in message and "another parameter set" in message
    _, segments = build_segments(plan, TIMING)
    check_plan(plan, model=stiffer, terrain="poppy_seeds", segments=segments,
               parameters_override=True)
    # the terrain override compares robot, drive and limits only
    check_plan(plan, model=model("rigid"), terrain="rigid", segments=segments,
               terrain_override=True)
    assert "robot.spring" in rejected(plan, model("rigid").scaled(
        {"robot.spring_stiffness_n_per_m": 1.1}), terrain="rigid", terrain_override=True)
    blank = dataclasses.replace(plan, parameters_yaml="")
    assert "no parameter set" in rejected(blank)


def test_stroke_speed_and_force_limits() -> None:
    params = model()
    stroke_mm = params.limits.max_actuator_stroke_m * 1e3
    too_far = short_plan(params, amplitude_m=params.limits.max_actuator_stroke_m * 1.2)
    message = rejected(too_far)
    assert "stroke limit" in message and f"{stroke_mm:.2f}" in message
    # 20 mm in 10 ms: peak speed 0.01 * 2 pi / 0.01 = 6.3 m/s, beyond the 3 m/s bound
    too_fast = short_plan(params, amplitude_m=0.02, duration_s=0.01)
    assert "speed limit" in rejected(too_fast)
    forceful = short_plan(params)
    forceful.motor_force = [0.0] * len(forceful.time)
    forceful.motor_force[3] = params.limits.max_motor_force_n + 1.0
    assert "motor force" in rejected(forceful)


def test_a_failing_link_budget_is_refused_with_its_reason() -> None:
    params = model()
    plan = short_plan(params)
    schedule, segments = build_segments(plan, TIMING)
    with pytest.raises(PlanRejectedError, match="340 segments/s"):
        check_plan(plan, model=params, terrain="poppy_seeds", segments=segments,
                   schedule=schedule,
                   link=lambda s: LinkCheck(ok=False, message="115200 baud carries 340 "
                                            "segments/s, the plan needs 500"))
