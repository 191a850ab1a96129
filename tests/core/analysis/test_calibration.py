"""Calibration from bags (terrain_jump.analysis.calibration), ROS-free.

The bags are recorded honestly: the sim rig (fast mode, its drag mismatch factor
at 1.3, the camera on) executes planned jumps through the Executor, and the
camera's samples, the plan and the apex detected from them are written with
JumpBagWriter as the observer records them. The fit must find the factor the rig
was given, which it never sees.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from terrain_jump import topics
from terrain_jump.analysis.calibration import (
    CalibrationError,
    CalibrationJump,
    calibrate,
    find_bags,
    load_calibration_jump,
    resolve_parameter,
)
from terrain_jump.bags.messages import apex_cdr, plan_cdr, rod_track_cdr
from terrain_jump.bags.writer import JumpBagWriter, suite_topics
from terrain_jump.cli.main import main
from terrain_jump.execution import ExecutionStatus, Executor
from terrain_jump.hardware.component import HardwareComponent
from terrain_jump.observation.apex import detect_apex
from terrain_jump.params import ModelParams, load_model_params, load_terrain_file
from terrain_jump.plan import Plan
from terrain_jump.planning.planner import plan_jump
from terrain_jump.resources import default_params_dir

TRUE_DRAG_FACTOR = 1.3
HEIGHTS_M = (0.05, 0.07, 0.09)
# The observer's apex fit, as its shipped parameters set it.
OBSERVER = {key: yaml.safe_load((default_params_dir() / "observer_node.yaml").read_text())[
    "observer_node"]["ros__parameters"][key] for key in ("apex_top_fraction",
                                                         "apex_fit_gravity")}
BATCH = 50  # camera samples per /rod_track message, as the executor batches them


@pytest.fixture(scope="module")
def poppy() -> ModelParams:
    return load_model_params("poppy_seeds")


def record_jump(component: HardwareComponent, plan: Plan, bag: Path, *, with_plan: bool = True,
                with_apex: bool = True, with_track: bool = True) -> float:
    """Execute ``plan`` on the rig and write its bag; returns the apex the camera saw."""
    camera = component.camera()
    assert camera is not None
    camera.take_camera_samples()  # what it saw before (the last jump's settling): not this one
    result = Executor(component).execute(plan)
    assert result.status is ExecutionStatus.SUCCEEDED, result.message
    samples = camera.take_camera_samples()
    t = np.asarray(samples.time_s, dtype=float)
    h = np.asarray(samples.rod_height_m, dtype=float)
    # The observer's cut: the frames of this jump start where the time axis restarts.
    restarts = np.flatnonzero(np.diff(t) <= 0.0)
    if restarts.size:
        t, h = t[restarts[-1] + 1:], h[restarts[-1] + 1:]
    apex = detect_apex(t, h, plan_id=plan.id, top_fraction=OBSERVER["apex_top_fraction"],
                       fit_gravity=OBSERVER["apex_fit_gravity"])
    t0 = 1_700_000_000_000_000_000
    custom = {"observer_parameters": json.dumps(OBSERVER)}
    with JumpBagWriter(bag, suite_topics(), custom_data=custom) as writer:
        if with_plan:
            writer.write(topics.JUMP_PLAN_TOPIC, plan_cdr(plan), t0)
        if with_track:
            for k in range(0, len(t), BATCH):
                writer.write(topics.ROD_TRACK_TOPIC,
                             rod_track_cdr(plan.id, t0 + k, t[k:k + BATCH], h[k:k + BATCH]),
                             t0 + 1000 + k)
        if with_apex:
            writer.write(topics.APEX_TOPIC, apex_cdr(apex, stamp_ns=t0 + 10**9,
                                                     target_apex_height_m=plan.target_apex_height_m),
                         t0 + 10**9)
    return apex.apex_height_m


@pytest.fixture(scope="module")
def recorded(poppy: ModelParams, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Three jumps at b x 1.3 in one directory, and bags missing their plan / apex."""
    root = tmp_path_factory.mktemp("calibration")
    jumps = root / "jumps"
    jumps.mkdir()
    bad = root / "bad"
    bad.mkdir()
    component = HardwareComponent("sim", watchdog_timeout_s=5.0)
    try:
        # A fine camera (0.01 mm per pixel, no noise): the fit is to recover the
        # factor, not to fight the tracker's quantisation.
        assert component.configure(poppy, "poppy_seeds", {
            "realtime": False, "terrain_drag_scale": TRUE_DRAG_FACTOR,
            "metres_per_pixel": 1e-5, "camera_pretrigger_s": 0.05}).ok
        assert component.activate().ok
        plans = []
        for height in HEIGHTS_M:
            outcome = plan_jump(poppy, height)
            assert outcome.plan is not None, outcome.message
            plans.append(outcome.plan)
            seen = record_jump(component, outcome.plan, jumps / f"jump_{height * 1e3:.0f}mm")
            # The mismatch is there to find: the rig falls short of the plan.
            assert seen < height - 1e-4
        record_jump(component, plans[0], bad / "no_plan", with_plan=False)
        record_jump(component, plans[0], bad / "no_apex", with_apex=False, with_track=False)
        record_jump(component, plans[0], bad / "track_only", with_apex=False)
    finally:
        component.shutdown()
    return {"jumps": jumps, "bad": bad, "root": root}


@pytest.mark.slow
def test_calibration_recovers_the_drag_factor_the_rig_was_given(
        recorded: dict[str, Path], poppy: ModelParams) -> None:
    jumps = [load_calibration_jump(b) for b in find_bags([recorded["jumps"]])]
    assert len(jumps) == len(HEIGHTS_M)
    assert all(j.apex_source == "apex" for j in jumps)
    result = calibrate(jumps, poppy, ["b"])
    (fitted,) = result.parameters
    assert fitted.name == "terrain.drag_factor"
    assert fitted.factor == pytest.approx(TRUE_DRAG_FACTOR, rel=0.03)
    assert fitted.value == pytest.approx(17.2 * fitted.factor)
    # 3 jumps, 1 parameter: the residuals give an uncertainty, and it covers the truth.
    assert result.sigma_source == "residuals" and fitted.factor_std is not None
    assert abs(fitted.factor - TRUE_DRAG_FACTOR) < max(5 * fitted.factor_std, 0.01)
    assert len(result.residuals_m) == len(HEIGHTS_M)
    assert result.rms_residual_m < 3e-4  # the fitted model explains the apexes


@pytest.mark.slow
def test_the_cli_writes_a_profile_that_loads(recorded: dict[str, Path], tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "poppy_fitted.yaml"
    code = main(["calibrate", "--terrain", "poppy_seeds", "--param", "b", "--json",
                 "--out", str(out), str(recorded["jumps"])])
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    factor = report["parameters"][0]["factor"]
    assert factor == pytest.approx(TRUE_DRAG_FACTOR, rel=0.03)
    assert len(report["jumps"]) == len(HEIGHTS_M)
    terrain = load_terrain_file(out)
    assert terrain.name == "poppy_fitted"
    assert terrain.added_mass is not None
    assert terrain.added_mass.drag_factor == pytest.approx(17.2 * factor)
    # Everything else is the profile's.
    assert terrain.added_mass.penetration_stiffness_n_per_m == 1600.0


@pytest.mark.slow
def test_a_bag_without_a_plan_or_an_apex_is_refused(recorded: dict[str, Path]) -> None:
    with pytest.raises(CalibrationError, match="has no plan"):
        load_calibration_jump(recorded["bad"] / "no_plan")
    with pytest.raises(CalibrationError, match="has no apex"):
        load_calibration_jump(recorded["bad"] / "no_apex")
    # Without /apex, the raw tracking gives it, as the observer would have.
    jump = load_calibration_jump(recorded["bad"] / "track_only")
    assert jump.apex_source == "rod_track" and 0.04 < jump.observed_apex_height_m < 0.05


@pytest.mark.slow
def test_the_cli_says_what_is_wrong_and_writes_nothing(
        recorded: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "never.yaml"
    code = main(["calibrate", "--terrain", "poppy_seeds", "--param", "b", "--out", str(out),
                 str(recorded["bad"] / "no_plan")])
    assert code == 2 and "has no plan" in capsys.readouterr().err
    assert not out.exists()


def test_an_unknown_parameter_is_refused(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(CalibrationError, match="unknown parameter 'drag'"):
        resolve_parameter("drag")
    assert resolve_parameter("b") == "terrain.drag_factor"
    assert resolve_parameter("k_sh") == "terrain.penetration_stiffness_n_per_m"
    assert resolve_parameter("sigma") == "terrain.resistive_stress_n_per_m3"
    assert resolve_parameter("P_P") == "drive.position_gain_per_s"
    assert resolve_parameter("drive.V_P") == "drive.velocity_gain_a_s_per_m"
    empty = tmp_path / "empty"
    empty.mkdir()
    code = main(["calibrate", "--terrain", "poppy_seeds", "--param", "drag", str(empty)])
    assert code == 2 and "unknown parameter 'drag'" in capsys.readouterr().err


def test_a_directory_without_bags_is_refused(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    empty = tmp_path / "nothing_here"
    empty.mkdir()
    (empty / "notes.txt").write_text("no bag\n")
    with pytest.raises(CalibrationError, match="holds no bags"):
        find_bags([empty])
    with pytest.raises(CalibrationError, match="no such bag"):
        find_bags([tmp_path / "missing"])
    code = main(["calibrate", "--terrain", "poppy_seeds", "--param", "b", str(empty)])
    assert code == 2 and "holds no bags" in capsys.readouterr().err


def test_rigid_ground_has_no_terrain_parameter_to_fit(tmp_path: Path) -> None:
    rigid = load_model_params("rigid")
    with pytest.raises(CalibrationError, match="rigid"):
        calibrate([_dummy_jump(tmp_path)], rigid, ["b"])


def _dummy_jump(tmp_path: Path) -> CalibrationJump:
    plan = Plan("p", "rigid", 0.05, 0.05, [0.0, 0.1], [0.0, 0.0], [0.0, 0.0], ["stance", "flight"],
                [0, 1], 0.05, 0.1)
    return CalibrationJump(tmp_path, plan, 0.05, "apex")


def test_a_plan_read_back_from_its_message_is_the_plan(tmp_path: Path) -> None:
    """plan_from_message inverts plan_cdr: every field, units and all."""
    from dataclasses import asdict, replace

    from terrain_jump.bags.messages import deserialize, plan_from_message

    plan = replace(_dummy_jump(tmp_path).plan, z_m=[0.0, 0.01], motor_force=[1.5, -2.0],
                   landing_time=[0.2], landing_z_d=[0.003], landing_zdot_d=[0.0],
                   rest_time_s=0.9, iterations=7, solver_status="Solve_Succeeded",
                   stamp_unix_s=1_700_000_000.25, parameters_yaml="robot: {}\n")
    back = plan_from_message(deserialize(topics.JUMP_PLAN_TYPE, plan_cdr(plan)))
    # The stamp goes through integer seconds and nanoseconds: equal to a microsecond.
    assert back.stamp_unix_s == pytest.approx(plan.stamp_unix_s, abs=1e-6)
    assert asdict(replace(back, stamp_unix_s=plan.stamp_unix_s)) == asdict(plan)
