"""Mismatch files: validation with clear errors, seeded draws, scale factors on ModelParams."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from terrain_jump.params import load_model_params
from terrain_jump.simulation.mismatch import (
    MismatchError,
    apply_scale_factors,
    load_mismatch,
    parse_mismatch,
)


def test_a_file_with_aliases_units_and_distributions(tmp_path: Path) -> None:
    path = tmp_path / "m.yaml"
    path.write_text("terrain.b: {uniform: [0.8, 1.2]}\n"
                    "drive.kp: {normal: [1.0, 0.1]}\n"
                    "robot.spring_stiffness_n_per_m: 1.1\n"
                    "camera_noise_m: 0.5 mm\nseed: 3\n")
    spec = load_mismatch(path)
    keys = [k for k, _ in spec.factors]
    assert keys == sorted(["terrain.drag_factor", "drive.position_gain_per_s",
                           "robot.spring_stiffness_n_per_m"])
    assert spec.camera_noise_m == pytest.approx(5e-4)
    assert spec.seed == 3
    draws = [spec.draw(np.random.default_rng(k)) for k in range(200)]
    b = [d["terrain.drag_factor"] for d in draws]
    assert 0.8 <= min(b) and max(b) <= 1.2 and max(b) - min(b) > 0.3
    assert all(d["robot.spring_stiffness_n_per_m"] == 1.1 for d in draws)
    assert all(d["drive.position_gain_per_s"] > 0 for d in draws)
    # The same generator state gives the same factors.
    assert spec.draw(np.random.default_rng(9)) == spec.draw(np.random.default_rng(9))


@pytest.mark.parametrize("data, message", [
    ({"terrain.bb": 1.0}, "unknown parameter 'terrain.bb'"),
    ({"terrain.b": {"uniform": [1.2, 0.8]}}, "uniform takes [low, high]"),
    ({"terrain.b": {"uniform": [0.8]}}, "uniform takes [low, high]"),
    ({"terrain.b": {"gauss": [1, 0.1]}}, "expected a number or one of"),
    ({"terrain.b": {"normal": [1.0, 2.0]}}, "0 <= std <= mean"),
    ({"terrain.b": "big"}, "expected a finite number"),
    ({"terrain.b": -1.0}, "a factor must be in [0, 100]"),
    ({"terrain.b": 1.1, "terrain.drag_factor": 1.2}, "given twice"),
    ({"camera_noise_m": "5 furlongs"}, "camera_noise_m"),
    ({"camera_noise_m": 1.0}, "must be in [0, 0.05] m"),
    ({"seed": -1}, "'seed' must be an integer"),
    ([1, 2], "expected a mapping"),
])
def test_bad_entries_are_named(data: object, message: str) -> None:
    with pytest.raises(MismatchError) as err:
        parse_mismatch(data, "m.yaml")
    assert message in str(err.value) and "m.yaml" in str(err.value)


def test_a_missing_or_broken_file(tmp_path: Path) -> None:
    with pytest.raises(MismatchError, match="cannot read the mismatch file"):
        load_mismatch(tmp_path / "none.yaml")
    (tmp_path / "bad.yaml").write_text("terrain.b: [unclosed\n")
    with pytest.raises(MismatchError, match="not valid YAML"):
        load_mismatch(tmp_path / "bad.yaml")


def test_scale_factors_multiply_the_named_parameters_only() -> None:
    poppy = load_model_params("poppy_seeds")
    scaled = apply_scale_factors(poppy, {"terrain.b": 1.3, "drive.position_gain_per_s": 0.9})
    assert poppy.terrain.added_mass is not None and scaled.terrain.added_mass is not None
    assert scaled.terrain.added_mass.drag_factor == pytest.approx(
        1.3 * poppy.terrain.added_mass.drag_factor)
    assert scaled.drive.position_gain_per_s == pytest.approx(
        0.9 * poppy.drive.position_gain_per_s)
    assert scaled.robot == poppy.robot and scaled.limits == poppy.limits
    assert scaled.terrain.added_mass.penetration_stiffness_n_per_m == (
        poppy.terrain.added_mass.penetration_stiffness_n_per_m)
    assert poppy.terrain.added_mass.drag_factor == 17.2  # the original is untouched


def test_terrain_factors_leave_rigid_ground_as_it_is() -> None:
    rigid = load_model_params("rigid")
    scaled = apply_scale_factors(rigid, {"terrain.k_sh": 6.0, "robot.k": 1.1})
    assert scaled.terrain == rigid.terrain
    assert scaled.robot.spring_stiffness_n_per_m == pytest.approx(
        1.1 * rigid.robot.spring_stiffness_n_per_m)


def test_a_factor_that_leaves_the_range_is_refused() -> None:
    with pytest.raises(MismatchError, match="volume_fraction"):
        apply_scale_factors(load_model_params("poppy_seeds"), {"terrain.phi": 2.0})
    with pytest.raises(MismatchError, match="unknown parameter"):
        apply_scale_factors(load_model_params("poppy_seeds"), {"terrain.nope": 1.0})


def test_the_shipped_robustness_file_is_valid() -> None:
    from terrain_jump.resources import default_params_dir

    spec = load_mismatch(default_params_dir() / "mismatch" / "robustness.yaml")
    assert dict(spec.factors)["terrain.drag_factor"].args == (0.8, 1.2)
    assert spec.camera_noise_m == pytest.approx(5e-4)
