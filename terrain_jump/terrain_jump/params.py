"""Typed robot, drive, limit and terrain parameters, loaded from ``params/``.

Files are YAML. Every key names its unit (``spring_stiffness_n_per_m``); a
value is either a plain number in that SI unit or a string with a unit of the
same dimension (``"27.5 mm"``), converted here. Loading checks types, units
and ranges, and every error names the file, the key and what was expected.

A terrain profile (``params/terrains/<name>.yaml``) names its model
(``rigid`` or ``added_mass``) and the phase schedule the planner uses on it,
so a new substrate is a new file, not new code.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import yaml

from terrain_jump.errors import ParameterError, UnknownTerrainError
from terrain_jump.resources import default_params_dir

# --- units -----------------------------------------------------------------

# Unit suffix of a key -> {unit spelling: factor to the SI unit of the key}.
_UNITS: dict[str, dict[str, float]] = {
    "m": {"m": 1.0, "cm": 1e-2, "mm": 1e-3},
    "kg": {"kg": 1.0, "g": 1e-3},
    "n": {"N": 1.0},
    "n_per_m": {"N/m": 1.0, "N/mm": 1e3},
    "n_s_per_m": {"N*s/m": 1.0, "N s/m": 1.0, "Ns/m": 1.0},
    "n_per_a": {"N/A": 1.0},
    "a": {"A": 1.0, "mA": 1e-3},
    "hz": {"Hz": 1.0, "kHz": 1e3},
    "s": {"s": 1.0, "ms": 1e-3},
    "deg": {"deg": 1.0},
    "m_per_s2": {"m/s^2": 1.0, "m/s2": 1.0},
    "kg_per_m3": {"kg/m^3": 1.0, "kg/m3": 1.0, "g/cm^3": 1e3},
    "n_per_m3": {"N/m^3": 1.0, "N/m3": 1.0, "MN/m^3": 1e6},
    "per_s": {"1/s": 1.0},
    "a_s_per_m": {"A*s/m": 1.0, "A s/m": 1.0},
    "a_per_m": {"A/m": 1.0},
    "a_s2_per_m": {"A*s^2/m": 1.0, "A s^2/m": 1.0},
}
_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(\S.*?)\s*$")


def _unit_suffix(key: str) -> str | None:
    """The unit suffix of a key name, longest match first (``_n_per_m`` before ``_m``)."""
    for suffix in sorted(_UNITS, key=len, reverse=True):
        if key.endswith("_" + suffix):
            return suffix
    return None


def _to_si(value: Any, key: str, where: str) -> float:
    """A YAML value as a float in the SI unit the key names."""
    if isinstance(value, bool):
        raise ParameterError(f"{where}: '{key}' must be a number, got a boolean ({value})")
    if isinstance(value, (int, float)):
        return float(value)
    suffix = _unit_suffix(key)
    if isinstance(value, str):
        try:
            float(value)
        except ValueError:
            pass
        else:  # PyYAML (YAML 1.1) reads 0.12e6 as a string: say so
            raise ParameterError(
                f"{where}: '{key}' = {value!r} was read as text, not a number "
                f"(YAML needs a sign in the exponent, e.g. 1.2e+5, or plain 120000.0)"
            )
        match = _QUANTITY.match(value)
        if suffix is None:
            raise ParameterError(f"{where}: '{key}' must be a plain number, got {value!r}")
        allowed = _UNITS[suffix]
        if match is None or match.group(2) not in allowed:
            raise ParameterError(
                f"{where}: '{key}' expects a number or a quantity in one of "
                f"{sorted(allowed)}, got {value!r}"
            )
        return float(match.group(1)) * allowed[match.group(2)]
    raise ParameterError(f"{where}: '{key}' must be a number, got {type(value).__name__}")


# --- typed parameter groups ------------------------------------------------

# (key, minimum, maximum, inclusive-minimum) ranges; every group checks its own.
_Range = tuple[float, float, bool]


@dataclass(frozen=True)
class RobotParams:
    """The hopper: three masses on a rail, a spring leg and a disc foot (paper IV-A, eq 4)."""

    motor_mass_kg: float
    rod_mass_kg: float
    foot_mass_kg: float
    spring_stiffness_n_per_m: float
    spring_damping_n_s_per_m: float
    spring_rest_length_m: float
    foot_radius_m: float
    gravity_m_per_s2: float

    RANGES = {
        "motor_mass_kg": (0.0, 100.0, False),
        "rod_mass_kg": (0.0, 100.0, False),
        "foot_mass_kg": (0.0, 100.0, False),
        "spring_stiffness_n_per_m": (0.0, 1e7, False),
        "spring_damping_n_s_per_m": (0.0, 1e4, True),
        "spring_rest_length_m": (0.0, 1.0, False),
        "foot_radius_m": (0.0, 1.0, False),
        "gravity_m_per_s2": (0.0, 100.0, True),
    }

    @property
    def total_mass_kg(self) -> float:
        """m_m + m_r + m_f."""
        return self.motor_mass_kg + self.rod_mass_kg + self.foot_mass_kg


@dataclass(frozen=True)
class DriveParams:
    """The Copley drive's cascaded loop, eqs 5-6, plus Aff and the gain multiplier.

    Gains are in SI form: v_err = G (P_P e + V_ff zdot_d) - v [m/s];
    F_m = K_m (V_P v_err + V_I int(v_err) + A_ff zddot_d), saturated at
    K_m * peak_current_a.
    """

    force_constant_n_per_a: float
    peak_current_a: float
    position_gain_per_s: float
    velocity_feedforward: float
    acceleration_feedforward_a_s2_per_m: float
    gain_multiplier: float
    velocity_gain_a_s_per_m: float
    velocity_integral_gain_a_per_m: float
    servo_rate_hz: float

    RANGES = {
        "force_constant_n_per_a": (0.0, 1e4, False),
        "peak_current_a": (0.0, 1e3, False),
        "position_gain_per_s": (0.0, 1e5, False),
        "velocity_feedforward": (0.0, 2.0, True),
        "acceleration_feedforward_a_s2_per_m": (0.0, 1e4, True),
        "gain_multiplier": (0.0, 100.0, False),
        "velocity_gain_a_s_per_m": (0.0, 1e6, False),
        "velocity_integral_gain_a_per_m": (0.0, 1e9, True),
        "servo_rate_hz": (1.0, 1e6, True),
    }

    @property
    def peak_force_n(self) -> float:
        """The largest motor force the current limit allows."""
        return self.force_constant_n_per_a * self.peak_current_a


@dataclass(frozen=True)
class LimitParams:
    """Task limits of the paper's footnote 3."""

    max_motor_force_n: float
    max_actuator_stroke_m: float
    min_rod_foot_distance_m: float

    RANGES = {
        "max_motor_force_n": (0.0, 1e4, False),
        "max_actuator_stroke_m": (0.0, 1.0, False),
        "min_rod_foot_distance_m": (0.0, 1.0, True),
    }


@dataclass(frozen=True)
class AddedMassParams:
    """The added-mass granular model, eqs 7-11."""

    recruitment_rate: float
    shear_band_angle_deg: float
    volume_fraction: float
    grain_density_kg_per_m3: float
    surrounding_mass_factor: float
    penetration_stiffness_n_per_m: float
    drag_factor: float
    resistive_stress_n_per_m3: float

    RANGES = {
        "recruitment_rate": (0.0, 100.0, False),
        "shear_band_angle_deg": (0.0, 90.0, False),
        "volume_fraction": (0.0, 1.0, False),
        "grain_density_kg_per_m3": (0.0, 1e5, False),
        "surrounding_mass_factor": (0.0, 100.0, True),
        "penetration_stiffness_n_per_m": (0.0, 1e8, True),
        "drag_factor": (0.0, 1e4, True),
        "resistive_stress_n_per_m3": (0.0, 1e10, True),
    }


TERRAIN_MODELS = ("rigid", "added_mass")
# Phases each terrain model allows in its schedule (see planner docs).
MODEL_PHASES = {
    "rigid": ("stance", "flight"),
    "added_mass": ("hold", "penetration", "flight"),
}


@dataclass(frozen=True)
class TerrainParams:
    """A terrain profile: its model, the planner's phase schedule and model parameters."""

    name: str
    model: str
    description: str
    phase_schedule: tuple[str, ...]
    added_mass: AddedMassParams | None = None

    @property
    def is_granular(self) -> bool:
        """True for a terrain the foot sinks into."""
        return self.model == "added_mass"


@dataclass(frozen=True)
class ModelParams:
    """Everything the model needs: robot, drive, limits and one terrain."""

    robot: RobotParams
    drive: DriveParams
    limits: LimitParams
    terrain: TerrainParams

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (SI numbers), the canonical form for hashing and plans."""
        data = asdict(self)
        data["terrain"]["phase_schedule"] = list(self.terrain.phase_schedule)
        return data

    def to_yaml(self) -> str:
        """The parameter set as YAML (what a plan carries)."""
        return yaml.safe_dump(self.to_dict(), sort_keys=False)

    def fingerprint(self) -> str:
        """Short stable hash of every value: the parameter-set key of caches."""
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def check_ranges(self, where: str = "parameters") -> None:
        """Raise ParameterError naming the first value outside the range its file would
        allow (a :meth:`scaled` copy can leave it: a stiffness scaled by 0, say)."""
        groups = {"robot": self.robot, "drive": self.drive, "limits": self.limits,
                  "terrain": self.terrain.added_mass}
        for group_name, group in groups.items():
            for name, (lo, hi, inclusive) in getattr(group, "RANGES", {}).items():
                value = getattr(group, name)
                if not (math.isfinite(value) and (value >= lo if inclusive else value > lo)
                        and value <= hi):
                    bound = "[" if inclusive else "("
                    raise ParameterError(f"{where}: '{group_name}.{name}' = {value!r} is out of "
                                         f"range {bound}{lo:g}, {hi:g}]")

    def scaled(self, factors: dict[str, float]) -> ModelParams:
        """A copy with parameters multiplied, for model-mismatch studies.

        Keys are ``group.field``, e.g. ``{"terrain.drag_factor": 1.2,
        "robot.spring_stiffness_n_per_m": 0.9}`` (``terrain.`` addresses the
        terrain model's parameters).
        """
        groups: dict[str, Any] = {
            "robot": self.robot,
            "drive": self.drive,
            "limits": self.limits,
            "terrain": self.terrain.added_mass,
        }
        for key, factor in factors.items():
            group_name, _, field_name = key.partition(".")
            if not isinstance(factor, (int, float)) or not math.isfinite(factor) or factor < 0:
                raise ParameterError(f"scale factor for '{key}' must be a finite number >= 0")
            group = groups.get(group_name)
            if group is None or field_name not in {f.name for f in fields(group)}:
                known = [
                    f"{g}.{f.name}" for g, obj in groups.items() if obj is not None
                    for f in fields(obj)
                ]
                raise ParameterError(f"cannot scale unknown parameter '{key}'; known: {known}")
            groups[group_name] = replace(
                group, **{field_name: getattr(group, field_name) * float(factor)}
            )
        terrain = replace(self.terrain, added_mass=groups["terrain"])
        return ModelParams(groups["robot"], groups["drive"], groups["limits"], terrain)


# --- loading ---------------------------------------------------------------


def _read_yaml(path: Path) -> dict[str, Any]:
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as exc:
        raise ParameterError(
            f"{path}: cannot read parameter file: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:  # named by position, never echoed (the bytes may be binary)
        raise ParameterError(
            f"{path}: not a UTF-8 text file (byte 0x{exc.object[exc.start]:02x} at offset "
            f"{exc.start}); parameter files are UTF-8 YAML") from None
    except ValueError as exc:  # a NUL byte in the path
        raise ParameterError(f"{str(path)!r}: not a usable path ({exc})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:  # PyYAML words it over several lines: one line here
        raise ParameterError(f"{path}: not valid YAML: {' '.join(str(exc).split())}") from None
    if not isinstance(data, dict):
        raise ParameterError(f"{path}: expected a mapping at the top level")
    return data


def _section(data: dict[str, Any], key: str, where: str) -> dict[str, Any]:
    section = data.get(key)
    if not isinstance(section, dict):
        raise ParameterError(f"{where}: missing section '{key}:' (a mapping)")
    return section


def _build(cls: Any, section: dict[str, Any], where: str) -> Any:
    """Instantiate a parameter dataclass from a YAML mapping, checking every key."""
    names = [f.name for f in fields(cls)]
    unknown = sorted(set(section) - set(names))
    if unknown:
        raise ParameterError(f"{where}: unknown keys {unknown}; expected {names}")
    values: dict[str, float] = {}
    for name in names:
        if name not in section:
            raise ParameterError(f"{where}: missing key '{name}'")
        value = _to_si(section[name], name, where)
        lo, hi, inclusive = cls.RANGES[name]
        ok = math.isfinite(value) and (value >= lo if inclusive else value > lo) and value <= hi
        if not ok:
            bound = "[" if inclusive else "("
            raise ParameterError(
                f"{where}: '{name}' = {section[name]!r} is out of range {bound}{lo:g}, {hi:g}]"
            )
        values[name] = value
    return cls(**values)


def load_robot_file(
    path: str | os.PathLike[str],
) -> tuple[RobotParams, DriveParams, LimitParams]:
    """Load ``robot.yaml``: sections ``robot:``, ``drive:`` and ``limits:``."""
    p = Path(path)
    data = _read_yaml(p)
    unknown = sorted(set(data) - {"robot", "drive", "limits"})
    if unknown:
        raise ParameterError(f"{p}: unknown sections {unknown}; expected robot, drive, limits")
    robot = _build(RobotParams, _section(data, "robot", str(p)), f"{p} [robot]")
    drive = _build(DriveParams, _section(data, "drive", str(p)), f"{p} [drive]")
    limits = _build(LimitParams, _section(data, "limits", str(p)), f"{p} [limits]")
    return robot, drive, limits


def load_terrain_file(path: str | os.PathLike[str]) -> TerrainParams:
    """Load one terrain profile (section ``terrain:``)."""
    p = Path(path)
    data = _read_yaml(p)
    section = _section(data, "terrain", str(p))
    where = f"{p} [terrain]"
    allowed = {"name", "model", "description", "phase_schedule", "added_mass"}
    unknown = sorted(set(section) - allowed)
    if unknown:
        raise ParameterError(f"{where}: unknown keys {unknown}; expected {sorted(allowed)}")
    name = section.get("name", p.stem)
    if not isinstance(name, str) or not re.fullmatch(r"[a-z][a-z0-9_]*", name):
        raise ParameterError(f"{where}: 'name' must be a lower_snake_case string, got {name!r}")
    model = section.get("model")
    if model not in TERRAIN_MODELS:
        raise ParameterError(
            f"{where}: 'model' must be one of {list(TERRAIN_MODELS)}, got {model!r}"
        )
    description = section.get("description", "")
    if not isinstance(description, str):
        raise ParameterError(f"{where}: 'description' must be a string")
    schedule = section.get("phase_schedule")
    allowed_phases = MODEL_PHASES[model]
    if (
        not isinstance(schedule, list)
        or not schedule
        or not all(isinstance(s, str) and s in allowed_phases for s in schedule)
        or schedule[-1] != "flight"
        or "flight" in schedule[:-1]
    ):
        raise ParameterError(
            f"{where}: 'phase_schedule' must be a list of phases from {list(allowed_phases)} "
            f"ending with a single 'flight', got {schedule!r}"
        )
    if any(a == b for a, b in zip(schedule, schedule[1:])):
        raise ParameterError(f"{where}: 'phase_schedule' repeats a phase back to back")
    added_mass = None
    if model == "added_mass":
        added_mass = _build(
            AddedMassParams, _section(section, "added_mass", where), f"{where} [added_mass]"
        )
    elif "added_mass" in section:
        raise ParameterError(f"{where}: 'added_mass' parameters given for a rigid terrain")
    return TerrainParams(name, model, description, tuple(schedule), added_mass)


def terrain_names(params_dir: str | os.PathLike[str] | None = None) -> list[str]:
    """Names of the terrain profiles in ``params_dir/terrains/``."""
    directory = Path(params_dir or default_params_dir()) / "terrains"
    try:
        return sorted(p.stem for p in directory.glob("*.yaml"))
    except (OSError, ValueError):  # a path the system refuses (too long, a NUL byte): none
        return []


def load_terrain(name: str, params_dir: str | os.PathLike[str] | None = None) -> TerrainParams:
    """Load the terrain profile called ``name``; UnknownTerrainError lists the known ones."""
    directory = Path(params_dir or default_params_dir())
    known = terrain_names(directory)
    if name not in known:
        raise UnknownTerrainError(f"unknown terrain {name!r}; known terrains: {', '.join(known)}")
    terrain = load_terrain_file(directory / "terrains" / f"{name}.yaml")
    if terrain.name != name:
        raise ParameterError(
            f"{directory / 'terrains' / f'{name}.yaml'}: 'name' is {terrain.name!r}, "
            f"but the file is named {name!r}"
        )
    return terrain


def load_model_params(
    terrain: str,
    params_dir: str | os.PathLike[str] | None = None,
    *,
    robot_file: str | os.PathLike[str] | None = None,
) -> ModelParams:
    """Load robot.yaml and a terrain profile into one validated parameter set."""
    directory = Path(params_dir or default_params_dir())
    robot, drive, limits = load_robot_file(robot_file or directory / "robot.yaml")
    return ModelParams(robot, drive, limits, load_terrain(terrain, directory))
