"""terrain_jump.params: the shipped files, unit handling, validation errors, scaling.

Bad files are written into tmp_path (a copy of the repository's params/,
then one edit), so every error is checked against exactly one mistake.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
from pathlib import Path
from typing import Any

import pytest
import yaml

from terrain_jump.errors import ParameterError, UnknownTerrainError
from terrain_jump.params import (
    ModelParams,
    load_model_params,
    load_robot_file,
    load_terrain,
    load_terrain_file,
    terrain_names,
)
from terrain_jump.resources import default_params_dir

REPO_PARAMS = Path(__file__).resolve().parents[2] / "params"


@pytest.fixture()
def params_dir(tmp_path: Path) -> Path:
    """A private copy of the shipped params/ to break."""
    target = tmp_path / "params"
    shutil.copytree(REPO_PARAMS, target)
    return target


def edit_yaml(path: Path, change: Any) -> None:
    """Load a YAML file, let ``change`` mutate the dict, write it back."""
    data = yaml.safe_load(path.read_text())
    change(data)
    path.write_text(yaml.safe_dump(data, sort_keys=False))


def replace_line(path: Path, key: str, new_value: str) -> None:
    """Replace one ``key: value`` line's value textually (to test how YAML reads text)."""
    lines = path.read_text().splitlines()
    hits = [i for i, line in enumerate(lines) if line.strip().startswith(f"{key}:")]
    assert len(hits) == 1, f"{key} appears {len(hits)} times"
    indent = lines[hits[0]][: len(lines[hits[0]]) - len(lines[hits[0]].lstrip())]
    lines[hits[0]] = f"{indent}{key}: {new_value}"
    path.write_text("\n".join(lines) + "\n")


# --- the shipped parameter set ---------------------------------------------------


def test_shipped_terrains_are_listed() -> None:
    assert {"rigid", "poppy_seeds"} <= set(terrain_names(REPO_PARAMS))


@pytest.mark.parametrize("terrain", ["rigid", "poppy_seeds"])
def test_shipped_files_load_with_paper_values(terrain: str) -> None:
    p = load_model_params(terrain, REPO_PARAMS)
    assert p.robot.motor_mass_kg == 0.948 and p.robot.rod_mass_kg == 0.165
    assert p.robot.foot_mass_kg == 0.044 and p.robot.spring_stiffness_n_per_m == 2730.0
    assert p.robot.foot_radius_m == pytest.approx(0.076 / 2)
    assert p.robot.total_mass_kg == pytest.approx(0.948 + 0.165 + 0.044)
    assert p.drive.force_constant_n_per_a == 3.81
    assert p.drive.peak_force_n == pytest.approx(46.0, abs=0.05)  # 46 N / 3.81 N/A = 12.07 A
    assert p.drive.acceleration_feedforward_a_s2_per_m == 0.0  # Aff defaults to 0
    assert p.drive.gain_multiplier == 1.0  # and the multiplier to 1
    assert p.limits.max_motor_force_n == 46.0
    assert p.limits.max_actuator_stroke_m == pytest.approx(0.0275)
    assert p.limits.min_rod_foot_distance_m == pytest.approx(0.0325)
    assert p.terrain.name == terrain
    assert p.terrain.phase_schedule[-1] == "flight"


def test_poppy_seed_profile_has_paper_values() -> None:
    t = load_terrain("poppy_seeds", REPO_PARAMS)
    assert t.model == "added_mass" and t.is_granular
    am = t.added_mass
    assert am is not None
    assert (am.recruitment_rate, am.shear_band_angle_deg, am.volume_fraction) == (2.0, 60.0, 0.57)
    assert (am.grain_density_kg_per_m3, am.surrounding_mass_factor) == (1000.0, 2.7)
    assert (am.penetration_stiffness_n_per_m, am.drag_factor) == (1600.0, 17.2)
    assert am.resistive_stress_n_per_m3 == 0.12e6


def test_rigid_profile_has_no_granular_model() -> None:
    t = load_terrain("rigid", REPO_PARAMS)
    assert t.model == "rigid" and not t.is_granular and t.added_mass is None


def test_environment_variable_selects_params_dir(params_dir: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    edit_yaml(params_dir / "robot.yaml", lambda d: d["robot"].update(motor_mass_kg=1.5))
    monkeypatch.setenv("TERRAIN_JUMP_PARAMS", str(params_dir))
    assert default_params_dir() == params_dir
    assert load_model_params("rigid").robot.motor_mass_kg == 1.5


def test_new_substrate_is_a_new_file(params_dir: Path) -> None:
    """A lab adds "dry sand" as data: a copy of the grains profile with its own values."""
    sand = params_dir / "terrains" / "dry_sand.yaml"
    shutil.copy(params_dir / "terrains" / "poppy_seeds.yaml", sand)
    edit_yaml(sand, lambda d: d["terrain"].update(name="dry_sand"))
    edit_yaml(sand, lambda d: d["terrain"]["added_mass"].update(grain_density_kg_per_m3=2650.0))
    assert "dry_sand" in terrain_names(params_dir)
    p = load_model_params("dry_sand", params_dir)
    assert p.terrain.added_mass.grain_density_kg_per_m3 == 2650.0


# --- units -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("key", "text", "si"),
    [
        ("spring_rest_length_m", '"60 mm"', 0.060),
        ("spring_rest_length_m", '"6 cm"', 0.060),
        ("foot_radius_m", '"3.8cm"', 0.038),
        ("motor_mass_kg", '"948 g"', 0.948),
        ("spring_stiffness_n_per_m", '"2.73 N/mm"', 2730.0),
        ("spring_damping_n_s_per_m", '"3 N*s/m"', 3.0),
    ],
)
def test_quantity_strings_are_converted_to_si(params_dir: Path, key: str, text: str,
                                              si: float) -> None:
    replace_line(params_dir / "robot.yaml", key, text)
    robot, _, _ = load_robot_file(params_dir / "robot.yaml")
    assert getattr(robot, key) == pytest.approx(si, rel=1e-12)


def test_drive_and_terrain_quantities(params_dir: Path) -> None:
    replace_line(params_dir / "robot.yaml", "peak_current_a", '"12070 mA"')
    replace_line(params_dir / "terrains" / "poppy_seeds.yaml", "grain_density_kg_per_m3",
                 '"1.0 g/cm^3"')
    replace_line(params_dir / "terrains" / "poppy_seeds.yaml", "resistive_stress_n_per_m3",
                 '"0.12 MN/m^3"')
    p = load_model_params("poppy_seeds", params_dir)
    assert p.drive.peak_current_a == pytest.approx(12.07, rel=1e-12)
    assert p.terrain.added_mass.grain_density_kg_per_m3 == pytest.approx(1000.0, rel=1e-12)
    assert p.terrain.added_mass.resistive_stress_n_per_m3 == pytest.approx(1.2e5, rel=1e-12)


def test_wrong_unit_for_a_length(params_dir: Path) -> None:
    """"27.5 kg" is not a length: the error names file, key, value and the allowed units."""
    replace_line(params_dir / "robot.yaml", "max_actuator_stroke_m", '"27.5 kg"')
    with pytest.raises(ParameterError) as info:
        load_model_params("rigid", params_dir)
    msg = str(info.value)
    assert "robot.yaml" in msg and "[limits]" in msg and "max_actuator_stroke_m" in msg
    assert "'27.5 kg'" in msg and "'mm'" in msg and "'m'" in msg


def test_unit_on_a_dimensionless_key(params_dir: Path) -> None:
    replace_line(params_dir / "robot.yaml", "velocity_feedforward", '"0.5 mm"')
    with pytest.raises(ParameterError, match="'velocity_feedforward' must be a plain number"):
        load_model_params("rigid", params_dir)


def test_exponent_without_sign_is_reported_as_text(params_dir: Path) -> None:
    """PyYAML (YAML 1.1) reads 0.12e6 as a string; the loader says so instead of a unit error."""
    replace_line(params_dir / "terrains" / "poppy_seeds.yaml", "resistive_stress_n_per_m3",
                 "0.12e6")
    assert isinstance(
        yaml.safe_load((params_dir / "terrains" / "poppy_seeds.yaml").read_text())["terrain"][
            "added_mass"]["resistive_stress_n_per_m3"], str)
    with pytest.raises(ParameterError, match=r"'0\.12e6' was read as text, not a number"):
        load_model_params("poppy_seeds", params_dir)


@pytest.mark.parametrize("value", ["true", "[1, 2]", "{a: 1}", "null"])
def test_non_numbers_are_refused(params_dir: Path, value: str) -> None:
    replace_line(params_dir / "robot.yaml", "rod_mass_kg", value)
    with pytest.raises(ParameterError, match="'rod_mass_kg' must be a number"):
        load_model_params("rigid", params_dir)


# --- ranges, keys and sections -----------------------------------------------------


@pytest.mark.parametrize(
    ("section", "key", "value"),
    [
        ("robot", "motor_mass_kg", -0.948),
        ("robot", "foot_mass_kg", 0.0),
        ("robot", "spring_stiffness_n_per_m", -1.0),
        ("robot", "spring_damping_n_s_per_m", -0.1),
        ("drive", "peak_current_a", 0.0),
        ("drive", "velocity_feedforward", 3.0),
        ("limits", "max_actuator_stroke_m", 2.0),
        ("robot", "gravity_m_per_s2", float("nan")),
        ("robot", "rod_mass_kg", float("inf")),
    ],
)
def test_out_of_range_values(params_dir: Path, section: str, key: str, value: float) -> None:
    edit_yaml(params_dir / "robot.yaml", lambda d: d[section].update({key: value}))
    with pytest.raises(ParameterError, match=rf"\[{section}\]: '{key}' = .* is out of range"):
        load_model_params("rigid", params_dir)


def test_negative_mass_message(params_dir: Path) -> None:
    replace_line(params_dir / "robot.yaml", "motor_mass_kg", "-0.948")
    with pytest.raises(ParameterError) as info:
        load_model_params("rigid", params_dir)
    assert str(info.value).endswith("[robot]: 'motor_mass_kg' = -0.948 is out of range (0, 100]")


def test_zero_damping_and_integral_gain_are_allowed(params_dir: Path) -> None:
    edit_yaml(params_dir / "robot.yaml", lambda d: (
        d["robot"].update(spring_damping_n_s_per_m=0.0),
        d["drive"].update(velocity_integral_gain_a_per_m=0.0)))
    p = load_model_params("rigid", params_dir)
    assert p.robot.spring_damping_n_s_per_m == 0.0
    assert p.drive.velocity_integral_gain_a_per_m == 0.0


def test_missing_key(params_dir: Path) -> None:
    edit_yaml(params_dir / "robot.yaml", lambda d: d["robot"].pop("spring_stiffness_n_per_m"))
    with pytest.raises(ParameterError, match=r"\[robot\]: missing key 'spring_stiffness_n_per_m'"):
        load_model_params("rigid", params_dir)


def test_unknown_key_lists_the_expected_ones(params_dir: Path) -> None:
    edit_yaml(params_dir / "robot.yaml", lambda d: d["drive"].update(velocity_gain=60.0))
    with pytest.raises(ParameterError) as info:
        load_model_params("rigid", params_dir)
    msg = str(info.value)
    assert "unknown keys ['velocity_gain']" in msg and "velocity_gain_a_s_per_m" in msg


def test_unknown_granular_key(params_dir: Path) -> None:
    edit_yaml(params_dir / "terrains" / "poppy_seeds.yaml",
              lambda d: d["terrain"]["added_mass"].update(friction_angle_deg=30.0))
    with pytest.raises(ParameterError, match=r"\[added_mass\]: unknown keys \['friction_angle"):
        load_model_params("poppy_seeds", params_dir)


def test_missing_and_unknown_sections(params_dir: Path) -> None:
    edit_yaml(params_dir / "robot.yaml", lambda d: d.pop("limits"))
    with pytest.raises(ParameterError, match=r"missing section 'limits:'"):
        load_model_params("rigid", params_dir)
    edit_yaml(params_dir / "robot.yaml", lambda d: d.update(limits={}, extras={}))
    with pytest.raises(ParameterError, match=r"unknown sections \['extras'\]"):
        load_model_params("rigid", params_dir)


def test_not_a_mapping_and_not_yaml(params_dir: Path) -> None:
    (params_dir / "robot.yaml").write_text("- just\n- a list\n")
    with pytest.raises(ParameterError, match="expected a mapping at the top level"):
        load_model_params("rigid", params_dir)
    (params_dir / "robot.yaml").write_text("robot: [unclosed\n")
    with pytest.raises(ParameterError, match="not valid YAML"):
        load_model_params("rigid", params_dir)


def test_missing_robot_file(tmp_path: Path) -> None:
    (tmp_path / "terrains").mkdir()
    shutil.copy(REPO_PARAMS / "terrains" / "rigid.yaml", tmp_path / "terrains")
    with pytest.raises(ParameterError, match="robot.yaml: cannot read parameter file"):
        load_model_params("rigid", tmp_path)


# --- terrain profiles --------------------------------------------------------------


def test_unknown_terrain_lists_known_ones() -> None:
    with pytest.raises(UnknownTerrainError) as info:
        load_model_params("sand", REPO_PARAMS)
    msg = str(info.value)
    assert "unknown terrain 'sand'" in msg and "poppy_seeds" in msg and "rigid" in msg
    assert isinstance(info.value, ParameterError)  # callers may catch either


def test_unknown_terrain_model(params_dir: Path) -> None:
    edit_yaml(params_dir / "terrains" / "rigid.yaml", lambda d: d["terrain"].update(model="mud"))
    with pytest.raises(ParameterError) as info:
        load_model_params("rigid", params_dir)
    msg = str(info.value)
    assert "rigid.yaml" in msg and "'model' must be one of ['rigid', 'added_mass']" in msg
    assert "'mud'" in msg


@pytest.mark.parametrize(
    "schedule",
    [[], ["stance"], ["flight", "stance"], ["stance", "flight", "flight"], "stance, flight",
     ["hold", "flight"]],
)
def test_bad_phase_schedules(params_dir: Path, schedule: Any) -> None:
    edit_yaml(params_dir / "terrains" / "rigid.yaml",
              lambda d: d["terrain"].update(phase_schedule=schedule))
    with pytest.raises(ParameterError, match="'phase_schedule' must be a list of phases"):
        load_model_params("rigid", params_dir)


def test_phase_repeated_back_to_back(params_dir: Path) -> None:
    edit_yaml(params_dir / "terrains" / "poppy_seeds.yaml",
              lambda d: d["terrain"].update(phase_schedule=["hold", "hold", "flight"]))
    with pytest.raises(ParameterError, match="repeats a phase back to back"):
        load_model_params("poppy_seeds", params_dir)


def test_granular_parameters_on_rigid_terrain(params_dir: Path) -> None:
    grains = yaml.safe_load((params_dir / "terrains" / "poppy_seeds.yaml").read_text())
    edit_yaml(params_dir / "terrains" / "rigid.yaml",
              lambda d: d["terrain"].update(added_mass=grains["terrain"]["added_mass"]))
    with pytest.raises(ParameterError, match="'added_mass' parameters given for a rigid terrain"):
        load_model_params("rigid", params_dir)


def test_granular_profile_needs_its_section(params_dir: Path) -> None:
    edit_yaml(params_dir / "terrains" / "poppy_seeds.yaml",
              lambda d: d["terrain"].pop("added_mass"))
    with pytest.raises(ParameterError, match="missing section 'added_mass:'"):
        load_model_params("poppy_seeds", params_dir)


def test_name_must_match_file(params_dir: Path) -> None:
    edit_yaml(params_dir / "terrains" / "rigid.yaml",
              lambda d: d["terrain"].update(name="concrete"))
    with pytest.raises(ParameterError,
                       match="'name' is 'concrete', but the file is named 'rigid'"):
        load_model_params("rigid", params_dir)
    assert load_terrain_file(params_dir / "terrains" / "rigid.yaml").name == "concrete"


@pytest.mark.parametrize("name", ["Rigid", "dry sand", "1st", ""])
def test_bad_terrain_names(params_dir: Path, name: str) -> None:
    edit_yaml(params_dir / "terrains" / "rigid.yaml", lambda d: d["terrain"].update(name=name))
    with pytest.raises(ParameterError, match="'name' must be a lower_snake_case string"):
        load_terrain_file(params_dir / "terrains" / "rigid.yaml")


# --- scaling (model mismatch) -------------------------------------------------------


@pytest.fixture(scope="module")
def grains() -> ModelParams:
    return load_model_params("poppy_seeds", REPO_PARAMS)


def test_scaled_multiplies_and_leaves_original(grains: ModelParams) -> None:
    scaled = grains.scaled({"terrain.drag_factor": 1.5, "robot.spring_stiffness_n_per_m": 0.9,
                            "drive.position_gain_per_s": 2.0})
    assert scaled.terrain.added_mass.drag_factor == pytest.approx(17.2 * 1.5)
    assert scaled.robot.spring_stiffness_n_per_m == pytest.approx(2730.0 * 0.9)
    assert scaled.drive.position_gain_per_s == pytest.approx(
        2.0 * grains.drive.position_gain_per_s)
    assert scaled.robot.motor_mass_kg == grains.robot.motor_mass_kg
    assert grains.terrain.added_mass.drag_factor == 17.2  # frozen original unchanged
    assert scaled.fingerprint() != grains.fingerprint()
    assert grains.scaled({}).fingerprint() == grains.fingerprint()
    assert load_model_params("poppy_seeds", REPO_PARAMS).fingerprint() == grains.fingerprint()


@pytest.mark.parametrize(
    ("factors", "message"),
    [
        ({"terrain.friction": 2.0}, "cannot scale unknown parameter 'terrain.friction'"),
        ({"drag_factor": 2.0}, "cannot scale unknown parameter 'drag_factor'"),
        ({"robot.motor_mass_kg": -1.0}, "must be a finite number >= 0"),
        ({"robot.motor_mass_kg": math.nan}, "must be a finite number >= 0"),
        ({"robot.motor_mass_kg": "2"}, "must be a finite number >= 0"),
    ],
)
def test_scaled_refuses_bad_requests(grains: ModelParams, factors: dict[str, Any],
                                     message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        grains.scaled(factors)


def test_cannot_scale_granular_parameters_of_rigid_terrain() -> None:
    rigid = load_model_params("rigid", REPO_PARAMS)
    with pytest.raises(ParameterError,
                       match="cannot scale unknown parameter 'terrain.drag_factor'"):
        rigid.scaled({"terrain.drag_factor": 2.0})


def test_to_yaml_round_trips_values(grains: ModelParams) -> None:
    data = yaml.safe_load(grains.to_yaml())
    assert data["robot"]["motor_mass_kg"] == 0.948
    assert data["terrain"]["added_mass"]["drag_factor"] == 17.2
    assert data["terrain"]["phase_schedule"] == list(grains.terrain.phase_schedule)


# --- files that are not text, paths that are not paths ---------------------------------


@pytest.mark.parametrize("which", ["robot.yaml", "terrains/rigid.yaml"])
def test_a_file_that_is_not_utf8_is_named_without_its_bytes(params_dir: Path, which) -> None:
    path = params_dir / which
    data = path.read_bytes()
    path.write_bytes(data[:10] + b"\xff\xfe\x00 binary" + data[10:])
    with pytest.raises(ParameterError) as info:
        load_model_params("rigid", params_dir)
    message = str(info.value)
    assert message == (f"{path}: not a UTF-8 text file (byte 0xff at offset 10); "
                       f"parameter files are UTF-8 YAML")


def test_a_yaml_error_is_one_line(params_dir: Path) -> None:
    (params_dir / "robot.yaml").write_text("robot: [1, 2\n  drive: {\n")
    with pytest.raises(ParameterError, match="not valid YAML") as info:
        load_model_params("rigid", params_dir)
    assert "\n" not in str(info.value)


def test_a_path_with_a_nul_byte(tmp_path: Path) -> None:
    assert terrain_names(str(tmp_path) + "\x00x") == []
    with pytest.raises(ParameterError, match="not a usable path"):
        load_robot_file(str(tmp_path / "robot\x00.yaml"))


def test_check_ranges_finds_a_scaled_value_the_model_cannot_take() -> None:
    rigid = load_model_params("rigid")
    rigid.check_ranges()  # the shipped values are in range
    rigid.scaled({"robot.spring_damping_n_s_per_m": 0.0}).check_ranges()  # [0, ...]: allowed
    with pytest.raises(ParameterError,
                       match=r"--scale: 'robot.spring_stiffness_n_per_m' = 0.0 is out of range "
                             r"\(0, 1e\+07\]"):
        rigid.scaled({"robot.spring_stiffness_n_per_m": 0.0}).check_ranges("--scale")
    with pytest.raises(ParameterError, match="'drive.peak_current_a'"):
        rigid.scaled({"drive.peak_current_a": 1e6}).check_ranges()


def test_the_control_group_fit_is_the_paper_profile_with_three_factors() -> None:
    """params/calibrated/: the paper-table fit is poppy_seeds with k_sh x3.2, sigma and b
    x0.25, everything else the paper's (checked against the shipped profile's values)."""
    repo = Path(__file__).resolve().parents[2]
    paper = load_terrain_file(repo / "params" / "terrains" / "poppy_seeds.yaml").added_mass
    fit_terrain = load_terrain_file(
        repo / "params" / "calibrated" / "poppy_seeds_control_group_fit.yaml")
    fit = fit_terrain.added_mass
    assert fit_terrain.name == "poppy_seeds_control_group_fit"
    assert paper is not None and fit is not None
    assert fit.penetration_stiffness_n_per_m == pytest.approx(1600.0 * 3.2)
    assert fit.resistive_stress_n_per_m3 == pytest.approx(1.2e5 * 0.25)
    assert fit.drag_factor == pytest.approx(17.2 * 0.25)
    changed = {"penetration_stiffness_n_per_m", "resistive_stress_n_per_m3", "drag_factor"}
    for f in dataclasses.fields(paper):
        if f.name not in changed:
            assert getattr(fit, f.name) == getattr(paper, f.name), f.name
