"""terrain_jump.plan: plan JSON files (round trip, atomic writes, validation errors)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from terrain_jump.errors import PlanFileError
from terrain_jump.plan import NODE_ARRAYS, PLAN_FILE_FORMAT, Plan, load_plan, save_plan


def make_plan(n: int = 31, **overrides: Any) -> Plan:
    t = np.linspace(0.0, 0.1, n)
    w = 2 * np.pi * 10.0
    fields: dict[str, Any] = dict(
        id="plan-0001",
        terrain="rigid",
        target_apex_height_m=0.05,
        predicted_apex_height_m=0.0498,
        time=list(t),
        z_d=list(0.02 * np.sin(w * t)),
        zdot_d=list(0.02 * w * np.cos(w * t)),
        phase_names=["stance", "flight"],
        phase_start_index=[0, 20],
        liftoff_time_s=0.066,
        apex_time_s=0.1,
        motor_force=list(np.linspace(9.3, 40.0, n)),
        solver_status="Solve_Succeeded",
        iterations=42,
        parameters_yaml="robot: {}\n",
    )
    fields.update(overrides)
    return Plan(**fields)


def write_json(path: Path, data: Any) -> Path:
    path.write_text(json.dumps(data))
    return path


def test_round_trip(tmp_path: Path) -> None:
    plan = make_plan()
    path = save_plan(plan, tmp_path / "jump.json")
    assert path == tmp_path / "jump.json"
    loaded = load_plan(path)
    assert loaded == plan
    data = json.loads(path.read_text())
    assert data["format"] == PLAN_FILE_FORMAT
    assert loaded.duration_s == pytest.approx(0.1)


def test_save_leaves_no_temporary_files(tmp_path: Path) -> None:
    save_plan(make_plan(), tmp_path / "a.json")
    save_plan(make_plan(id="second"), tmp_path / "a.json")  # overwrite in place
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]
    assert load_plan(tmp_path / "a.json").id == "second"


def test_invalid_plan_is_not_written(tmp_path: Path) -> None:
    bad = make_plan(time=[0.0, 0.05, 0.05] + [0.1 + 0.01 * i for i in range(28)])
    with pytest.raises(PlanFileError, match="strictly increasing"):
        save_plan(bad, tmp_path / "bad.json")
    assert list(tmp_path.iterdir()) == []


def test_non_increasing_times(tmp_path: Path) -> None:
    data = make_plan().to_dict()
    data["time"][5] = data["time"][4]
    path = write_json(tmp_path / "p.json", data)
    with pytest.raises(PlanFileError) as info:
        load_plan(path)
    msg = str(info.value)
    assert str(path) in msg and "times must be strictly increasing" in msg
    assert "time[5]" in msg and "time[4]" in msg


def test_decreasing_times(tmp_path: Path) -> None:
    data = make_plan().to_dict()
    data["time"][10] = 0.0
    with pytest.raises(PlanFileError, match=r"time\[10\]"):
        load_plan(write_json(tmp_path / "p.json", data))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.update(format="terrain_jump.plan/0"), "'format' is 'terrain_jump.plan/0'"),
        (lambda d: d.pop("format"), "'format' is None"),
        (lambda d: d.update(colour="red"), r"unknown keys \['colour'\]"),
        (lambda d: d.pop("z_d"), "missing 1 required positional argument: 'z_d'"),
        (lambda d: d.update(z_d=d["z_d"][:-1]), "'z_d' has 30 samples, 'time' has 31"),
        (lambda d: d.update(motor_force=[1.0, 2.0]), "'motor_force' has 2 samples"),
        (lambda d: d["zdot_d"].__setitem__(3, "fast"), "'zdot_d' must be a list of numbers"),
        (lambda d: d["z_d"].__setitem__(3, True), "'z_d' must be a list of numbers"),
        (lambda d: d.update(time="0, 0.1"), "'time' must be a list of numbers"),
        (lambda d: d.update(phase_start_index=[0]), "2 phase names but 1 phase start indices"),
        (lambda d: d.update(time=[0.0], z_d=[0.0], zdot_d=[0.0], motor_force=[]),
         "needs at least 2 samples, has 1"),
    ],
)
def test_inconsistent_plans_are_refused(tmp_path: Path, change: Any, message: str) -> None:
    data = make_plan().to_dict()
    change(data)
    path = write_json(tmp_path / "p.json", data)
    with pytest.raises(PlanFileError, match=message) as info:
        load_plan(path)
    assert str(info.value).startswith(str(path))


def test_nan_in_plan(tmp_path: Path) -> None:
    text = json.dumps(make_plan().to_dict()).replace('"z_d": [0.0', '"z_d": [NaN', 1)
    (tmp_path / "p.json").write_text(text)
    with pytest.raises(PlanFileError, match="'z_d' has a NaN or infinite value"):
        load_plan(tmp_path / "p.json")


def test_not_json_and_not_an_object(tmp_path: Path) -> None:
    (tmp_path / "p.json").write_text('{"format": ')
    with pytest.raises(PlanFileError, match=r"not valid JSON \(.* at line 1\)"):
        load_plan(tmp_path / "p.json")
    (tmp_path / "q.json").write_text("[1, 2]")
    with pytest.raises(PlanFileError, match="a plan must be a JSON object"):
        load_plan(tmp_path / "q.json")


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(PlanFileError, match="cannot read plan file: No such file or directory"):
        load_plan(tmp_path / "nope.json")


def test_optional_arrays_may_be_empty() -> None:
    plan = make_plan(motor_force=[])
    plan.validate()
    assert set(NODE_ARRAYS) >= {"time", "z_d", "zdot_d"}


# --- every field checked for what it must be ------------------------------------------


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.update(id=7), "'id' must be a string, got int"),
        (lambda d: d.update(terrain=None), "'terrain' must be a string, got NoneType"),
        (lambda d: d.update(terrain=""), "'terrain' must name a terrain profile"),
        (lambda d: d.update(target_apex_height_m="0.05"),
         "'target_apex_height_m' must be a number, got str"),
        (lambda d: d.update(liftoff_time_s=True), "'liftoff_time_s' must be a number"),
        (lambda d: d.update(apex_time_s=float("nan")), "'apex_time_s' must be finite, got nan"),
        (lambda d: d.update(objective=float("inf")), "'objective' must be finite"),
        (lambda d: d.update(iterations=-3), "'iterations' must be an integer >= 0"),
        (lambda d: d.update(iterations=2.5), "'iterations' must be an integer >= 0"),
        (lambda d: d.update(landing_touchdowns=-1), "'landing_touchdowns' must be an integer"),
        (lambda d: d.update(rest_time_s="soon"), "'rest_time_s' must be a number, got str"),
        (lambda d: d.update(settled_stroke_m=float("nan")), "'settled_stroke_m' must be finite"),
        (lambda d: d.update(landing_z_d=[0.0, "x"]), "'landing_z_d' must be a list of numbers"),
        (lambda d: d.update(phase_names=["stance", 3]), "'phase_names' must be a list of str"),
        (lambda d: d.update(phase_names="stance"), "'phase_names' must be a list of str"),
        (lambda d: d.update(phase_start_index=[0, 31]),
         r"'phase_start_index' must be sample indices in \[0, 30\]"),
        (lambda d: d.update(phase_start_index=[0, 1.5]), "'phase_start_index' must be sample"),
        (lambda d: d.update(phase_start_index={"a": 1}), "'phase_start_index' must be a list"),
        (lambda d: d.update(solver_status=["ok"]), "'solver_status' must be a string"),
        (lambda d: d.update(z_d=[1e6] * 31), r"'z_d' reaches beyond 1 m"),
        (lambda d: d.update(time=[k * 1.0 for k in range(31)]), r"lasts 30 s, at most 10 s"),
    ],
)
def test_hostile_fields_are_refused_with_their_name(tmp_path: Path, change: Any,
                                                    message: str) -> None:
    data = make_plan().to_dict()
    change(data)
    with pytest.raises(PlanFileError, match=message):
        load_plan(write_json(tmp_path / "p.json", data))


def test_a_plan_of_too_many_samples_is_refused() -> None:
    n = 100_001
    plan = make_plan(n=n, motor_force=[])
    plan.time = list(np.linspace(0.0, 1.0, n))
    with pytest.raises(PlanFileError, match="100001 samples is too many"):
        plan.validate()


def test_a_plan_file_that_is_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "p.json"
    path.write_bytes(b'{"id": "\xe9t\xe9"}')
    with pytest.raises(PlanFileError) as info:
        load_plan(path)
    assert str(info.value) == (f"{path}: not a UTF-8 text file (byte 0xe9 at offset 8); "
                               f"plan files are JSON")


def test_a_plan_file_nested_too_deeply(tmp_path: Path) -> None:
    path = tmp_path / "p.json"
    path.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(PlanFileError, match="not valid JSON"):
        load_plan(path)


# --- format 2: the command after the apex ---------------------------------------------


def whole_jump_plan() -> Plan:
    return make_plan(
        landing_time=[0.12, 0.3, 1.5], landing_z_d=[0.015, -0.01, 0.0],
        landing_zdot_d=[0.0, 0.0, 0.0], landing_touchdown_time_s=0.25, landing_touchdowns=1,
        landing_peak_motor_force_n=31.0, landing_peak_ground_force_n=35.0, rest_time_s=1.5,
        settled_stroke_m=1e-7, settled_rod_height_m=-2e-6, settled_foot_height_m=0.0,
    )


def test_whole_jump_fields_round_trip_and_extend_the_command(tmp_path: Path) -> None:
    plan = whole_jump_plan()
    loaded = load_plan(save_plan(plan, tmp_path / "whole.json"))
    assert loaded == plan and loaded.whole_jump
    command = loaded.command()
    assert command.end_time_s == 1.5  # the command goes on past the last node
    z, zdot, _ = command.evaluate(np.array([0.12, 0.3, 1.5]))
    np.testing.assert_allclose(z, [0.015, -0.01, 0.0], atol=1e-15)
    np.testing.assert_allclose(zdot, [0.0, 0.0, 0.0], atol=1e-15)


def test_a_format_1_file_is_read_with_a_command_ending_at_the_apex(tmp_path: Path) -> None:
    data = make_plan().to_dict()
    for key in [k for k in data if k.startswith(("landing_", "settled_")) or k == "rest_time_s"]:
        del data[key]
    data["format"] = "terrain_jump.plan/1"
    plan = load_plan(write_json(tmp_path / "old.json", data))
    assert plan.landing_time == [] and plan.rest_time_s == 0.0 and not plan.whole_jump
    assert plan.command().end_time_s == pytest.approx(0.1)
    # a format-1 file cannot carry the fields format 2 added
    data["rest_time_s"] = 1.0
    with pytest.raises(PlanFileError, match=r"unknown keys \['rest_time_s'\]"):
        load_plan(write_json(tmp_path / "mixed.json", data))


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (dict(landing_z_d=[0.0]), "'landing_z_d' has 1 samples, 'landing_time' has 3"),
        (dict(landing_time=[0.05, 0.3, 1.5]), "landing times must be strictly increasing "
         "and after the last node"),
        (dict(landing_time=[0.12, 0.1, 1.5]), "landing times must be strictly increasing"),
        (dict(landing_zdot_d=[0.0, float("nan"), 0.0]), "'landing_zdot_d' has a NaN"),
    ],
)
def test_bad_landing_samples_are_refused(change: dict[str, Any], match: str) -> None:
    plan = whole_jump_plan()
    for key, value in change.items():
        setattr(plan, key, value)
    with pytest.raises(PlanFileError, match=match):
        plan.validate()
