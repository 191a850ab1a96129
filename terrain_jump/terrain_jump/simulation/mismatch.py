"""Model mismatch: parameter scale factors drawn from distributions, applied to ModelParams.

A mismatch file says how far the world a plan is executed in may differ from the
model it was planned with. It is YAML, one key per scaled parameter, a plain
number (a fixed factor) or one distribution, plus the measurement noise::

    terrain.drag_factor: {uniform: [0.8, 1.2]}      # b +/- 20 %
    drive.position_gain_per_s: {normal: [1.0, 0.05]}
    drive.velocity_gain_a_s_per_m: 1.1              # always 10 % stiffer
    camera_noise_m: 0.0005                          # or "0.5 mm": std of the apex measurement
    seed: 7                                         # optional, default 0

Keys are ``group.field`` as in :mod:`terrain_jump.params` (``robot.``, ``drive.``,
``limits.``, ``terrain.`` for the terrain model's parameters); the paper's symbols
are accepted as aliases (``terrain.b``, ``terrain.k_sh``, ``terrain.sigma``,
``drive.P_P``...; :data:`ALIASES`). A ``terrain.`` factor applies to a granular
terrain only: rigid ground has no terrain parameters, so it is left as it is.

Distributions: ``{uniform: [low, high]}``, ``{normal: [mean, std]}`` (redrawn until
positive, so a factor never flips a sign), ``{lognormal: [mu, sigma]}`` (of the log)
and ``{choice: [f1, f2, ...]}``. Draws use the generator the caller passes, so a
seeded job draws the same factors on every machine.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from terrain_jump.errors import ParameterError
from terrain_jump.params import (
    AddedMassParams,
    DriveParams,
    LimitParams,
    ModelParams,
    RobotParams,
)

__all__ = [
    "ALIASES", "DISTRIBUTIONS", "Distribution", "MismatchError", "MismatchSpec",
    "apply_scale_factors", "load_mismatch", "parse_mismatch", "scalable_parameters",
]

DISTRIBUTIONS = ("uniform", "normal", "lognormal", "choice")
MAX_FACTOR = 100.0  # a factor beyond this is a typo (a value, not a factor), refused
MAX_CAMERA_NOISE_M = 0.05
_NORMAL_REDRAWS = 1000

# The paper's symbols (eqs 4-11) -> the parameter names of terrain_jump.params.
ALIASES: dict[str, str] = {
    "terrain.b": "terrain.drag_factor",
    "terrain.k_sh": "terrain.penetration_stiffness_n_per_m",
    "terrain.sigma": "terrain.resistive_stress_n_per_m3",
    "terrain.sigma_rft": "terrain.resistive_stress_n_per_m3",
    "terrain.mu": "terrain.recruitment_rate",
    "terrain.theta": "terrain.shear_band_angle_deg",
    "terrain.phi": "terrain.volume_fraction",
    "terrain.rho": "terrain.grain_density_kg_per_m3",
    "terrain.c_g": "terrain.surrounding_mass_factor",
    "drive.kp": "drive.position_gain_per_s",
    "drive.P_P": "drive.position_gain_per_s",
    "drive.V_ff": "drive.velocity_feedforward",
    "drive.V_P": "drive.velocity_gain_a_s_per_m",
    "drive.V_I": "drive.velocity_integral_gain_a_per_m",
    "drive.A_ff": "drive.acceleration_feedforward_a_s2_per_m",
    "drive.K_m": "drive.force_constant_n_per_a",
    "robot.k": "robot.spring_stiffness_n_per_m",
    "robot.c": "robot.spring_damping_n_s_per_m",
}

_GROUPS: dict[str, type] = {
    "robot": RobotParams, "drive": DriveParams, "limits": LimitParams,
    "terrain": AddedMassParams,
}


class MismatchError(ParameterError):
    """A mismatch file or entry that cannot be used (unknown parameter, bad distribution)."""


def scalable_parameters() -> list[str]:
    """Every ``group.field`` a mismatch may scale."""
    return [f"{g}.{f.name}" for g, cls in _GROUPS.items() for f in fields(cls)]


@dataclass(frozen=True)
class Distribution:
    """One factor's distribution: ``kind`` in :data:`DISTRIBUTIONS` (or ``fixed``)."""

    kind: str
    args: tuple[float, ...]

    def draw(self, rng: np.random.Generator) -> float:
        """One factor (>= 0) from ``rng``."""
        if self.kind == "fixed":
            return self.args[0]
        if self.kind == "uniform":
            return float(rng.uniform(self.args[0], self.args[1]))
        if self.kind == "lognormal":
            return float(rng.lognormal(self.args[0], self.args[1]))
        if self.kind == "choice":
            return float(self.args[int(rng.integers(len(self.args)))])
        mean, std = self.args  # normal, truncated to positive factors by redrawing
        for _ in range(_NORMAL_REDRAWS):
            value = float(rng.normal(mean, std))
            if value > 0.0:
                return value
        return mean  # unreachable for the validated mean > 0, std <= mean

    def to_yaml_value(self) -> Any:
        """The value as a mismatch file writes it."""
        return self.args[0] if self.kind == "fixed" else {self.kind: list(self.args)}


@dataclass(frozen=True)
class MismatchSpec:
    """Scale factors (canonical ``group.field`` -> distribution) and the apex noise."""

    factors: tuple[tuple[str, Distribution], ...] = ()
    camera_noise_m: float = 0.0
    seed: int = 0

    @property
    def is_off(self) -> bool:
        """True when it changes nothing (no factors, no noise)."""
        return not self.factors and self.camera_noise_m == 0.0

    def draw(self, rng: np.random.Generator) -> dict[str, float]:
        """One set of factors, drawn in the order of the keys (sorted, so a file's key
        order does not change the draws)."""
        return {key: dist.draw(rng) for key, dist in self.factors}

    def to_dict(self) -> dict[str, Any]:
        """The spec as a mismatch file would hold it (JSON/YAML-ready)."""
        data: dict[str, Any] = {key: dist.to_yaml_value() for key, dist in self.factors}
        data["camera_noise_m"] = self.camera_noise_m
        data["seed"] = self.seed
        return data


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
            value):
        raise MismatchError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def _distribution(key: str, value: Any, where: str) -> Distribution:
    here = f"{where}: '{key}'"
    if not isinstance(value, Mapping):
        factor = _number(value, here)
        if not 0.0 <= factor <= MAX_FACTOR:
            raise MismatchError(f"{here}: a factor must be in [0, {MAX_FACTOR:g}], got {factor}")
        return Distribution("fixed", (factor,))
    if len(value) != 1 or next(iter(value)) not in DISTRIBUTIONS:
        raise MismatchError(f"{here}: expected a number or one of "
                            f"{{{', '.join(f'{d}: [...]' for d in DISTRIBUTIONS)}}}, "
                            f"got {dict(value)!r}")
    kind, raw = next(iter(value.items()))
    if not isinstance(raw, list) or not raw:
        raise MismatchError(f"{here}: {kind} takes a list of numbers, got {raw!r}")
    args = tuple(_number(v, f"{here} ({kind})") for v in raw)
    if kind == "uniform" and not (len(args) == 2 and 0.0 <= args[0] <= args[1] <= MAX_FACTOR):
        raise MismatchError(f"{here}: uniform takes [low, high] with 0 <= low <= high <= "
                            f"{MAX_FACTOR:g}, got {list(args)}")
    if kind == "normal" and not (len(args) == 2 and 0.0 < args[0] <= MAX_FACTOR
                                 and 0.0 <= args[1] <= args[0]):
        raise MismatchError(f"{here}: normal takes [mean, std] with 0 < mean <= "
                            f"{MAX_FACTOR:g} and 0 <= std <= mean, got {list(args)}")
    if kind == "lognormal" and not (len(args) == 2 and abs(args[0]) <= math.log(MAX_FACTOR)
                                    and 0.0 <= args[1] <= 1.0):
        raise MismatchError(f"{here}: lognormal takes [mu, sigma] of the log with |mu| <= "
                            f"{math.log(MAX_FACTOR):.2f} and 0 <= sigma <= 1, got {list(args)}")
    if kind == "choice" and not all(0.0 <= a <= MAX_FACTOR for a in args):
        raise MismatchError(f"{here}: choice takes factors in [0, {MAX_FACTOR:g}], "
                            f"got {list(args)}")
    return Distribution(kind, args)


def _canonical(key: Any, where: str) -> str:
    if not isinstance(key, str):
        raise MismatchError(f"{where}: keys must be text, got {key!r}")
    name = ALIASES.get(key, key)
    if name not in scalable_parameters():
        raise MismatchError(
            f"{where}: cannot scale unknown parameter {key!r}; known: "
            f"{', '.join(scalable_parameters())} (aliases: {', '.join(ALIASES)}), "
            f"and camera_noise_m, seed")
    return name


def parse_mismatch(data: Any, where: str = "mismatch") -> MismatchSpec:
    """A :class:`MismatchSpec` from the mapping of a mismatch file; MismatchError names
    the key and what was expected."""
    if data is None:
        return MismatchSpec()
    if not isinstance(data, Mapping):
        raise MismatchError(f"{where}: expected a mapping of parameter: factor at the top "
                            f"level, got {type(data).__name__}")
    factors: dict[str, Distribution] = {}
    noise = 0.0
    seed = 0
    for key, value in data.items():
        if key == "camera_noise_m":
            noise = _noise(value, where)
        elif key == "seed":
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**63:
                raise MismatchError(f"{where}: 'seed' must be an integer >= 0, got {value!r}")
            seed = value
        else:
            name = _canonical(key, where)
            if name in factors:
                raise MismatchError(f"{where}: {key!r} scales {name}, which is given twice")
            factors[name] = _distribution(str(key), value, where)
    return MismatchSpec(tuple(sorted(factors.items())), noise, seed)


def _noise(value: Any, where: str) -> float:
    if isinstance(value, str):
        text = value.strip()
        scale = {"mm": 1e-3, "um": 1e-6, "cm": 1e-2, "m": 1.0}
        for unit in sorted(scale, key=len, reverse=True):
            if text.endswith(unit):
                try:
                    noise = float(text[: -len(unit)]) * scale[unit]
                except ValueError:
                    break
                break
        else:
            noise = math.nan
        if not math.isfinite(noise):
            raise MismatchError(f"{where}: 'camera_noise_m' expects metres or a quantity "
                                f"in m, cm, mm or um, got {value!r}")
    else:
        noise = _number(value, f"{where}: 'camera_noise_m'")
    if not 0.0 <= noise <= MAX_CAMERA_NOISE_M:
        raise MismatchError(f"{where}: 'camera_noise_m' must be in [0, "
                            f"{MAX_CAMERA_NOISE_M:g}] m, got {value!r}")
    return noise


def load_mismatch(path: str | os.PathLike[str]) -> MismatchSpec:
    """Read and validate a mismatch YAML file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or exc
        raise MismatchError(f"{p}: cannot read the mismatch file: {reason}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise MismatchError(f"{p}: not valid YAML: {' '.join(str(exc).split())}") from None
    return parse_mismatch(data, str(p))


def apply_scale_factors(params: ModelParams, factors: Mapping[str, float]) -> ModelParams:
    """``params`` with each ``group.field`` (or alias) multiplied by its factor.

    ``terrain.`` factors are skipped on a terrain without model parameters (rigid
    ground). The result is range-checked: a factor that leaves a parameter's range
    raises MismatchError naming it. ``params`` itself is never changed.
    """
    canonical = {_canonical(k, "scale factors"): float(v) for k, v in factors.items()}
    if params.terrain.added_mass is None:
        canonical = {k: v for k, v in canonical.items() if not k.startswith("terrain.")}
    for key, value in canonical.items():
        if not math.isfinite(value) or value < 0.0:
            raise MismatchError(f"scale factor for {key!r} must be a finite number >= 0, "
                                f"got {value}")
    scaled = params.scaled(canonical)
    try:
        scaled.check_ranges("scaled parameters")
    except ParameterError as exc:
        raise MismatchError(str(exc)) from None
    return scaled
