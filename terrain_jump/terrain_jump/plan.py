"""The jump plan: what the planner produces and the executor, simulator and
analysis consume. Mirrors ``terrain_msgs/msg/JumpPlan`` field by field (the
planner node converts one into the other), and reads/writes plan JSON files.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from terrain_jump.commands import HermiteCommand
from terrain_jump.errors import PlanFileError
from terrain_jump.files import atomic_write_text

PLAN_FILE_FORMAT = "terrain_jump.plan/2"
# Files of format 1 (plans to the apex, before the landing command and its figures)
# are still read: their landing fields keep the defaults below (no samples after the
# apex: the command holds its apex value, as it did).
OLD_PLAN_FILE_FORMATS = ("terrain_jump.plan/1",)

# Sane sizes (a jump lasts a fraction of a second, a plan has ~100 samples): beyond
# these, executing or simulating a plan would take minutes or gigabytes.
MAX_PLAN_SAMPLES = 100_000
MAX_PLAN_DURATION_S = 10.0
MAX_PLAN_FILE_BYTES = 64 * 1024 * 1024
# |z_d| of any plan of this robot is centimetres (the stroke limit is < 1 m).
MAX_COMMAND_M = 1.0

# Per-node arrays, all the same length as `time`.
NODE_ARRAYS: tuple[str, ...] = (
    "time",
    "z_d",
    "zdot_d",
    "z_m",
    "z_r",
    "z_f",
    "zdot_m",
    "zdot_r",
    "zdot_f",
    "motor_force",
    "ground_force",
)
# The command after the apex (landing and settling), all the same length.
LANDING_ARRAYS: tuple[str, ...] = ("landing_time", "landing_z_d", "landing_zdot_d")
# The fields format 2 added (absent from format-1 files).
_FORMAT_2_FIELDS = frozenset({
    *LANDING_ARRAYS, "landing_touchdown_time_s", "landing_touchdowns",
    "landing_peak_motor_force_n", "landing_peak_ground_force_n", "rest_time_s",
    "settled_stroke_m", "settled_rod_height_m", "settled_foot_height_m",
})


@dataclass
class Plan:
    """An open-loop jump plan (SI units; times from the start of motion).

    Positions are relative to the rest state on the plan's terrain: z_m and z_r
    are 0 at rest; z_f is the foot height relative to the undisturbed ground
    surface (negative when sunk into grains).
    """

    id: str
    terrain: str
    target_apex_height_m: float
    predicted_apex_height_m: float
    time: list[float]
    z_d: list[float]
    zdot_d: list[float]
    phase_names: list[str]
    phase_start_index: list[int]
    liftoff_time_s: float
    apex_time_s: float
    z_m: list[float] = field(default_factory=list)
    z_r: list[float] = field(default_factory=list)
    z_f: list[float] = field(default_factory=list)
    zdot_m: list[float] = field(default_factory=list)
    zdot_r: list[float] = field(default_factory=list)
    zdot_f: list[float] = field(default_factory=list)
    motor_force: list[float] = field(default_factory=list)
    ground_force: list[float] = field(default_factory=list)
    solver_status: str = ""
    iterations: int = 0
    solve_time_s: float = 0.0
    constraint_violation: float = 0.0
    objective: float = 0.0
    warm_start_from: str = ""
    stamp_unix_s: float = 0.0
    parameters_yaml: str = ""
    # The whole jump: the command after the apex (samples strictly after apex_time_s;
    # empty: the command holds its apex value) and the predicted landing and rest.
    landing_time: list[float] = field(default_factory=list)  # [s]
    landing_z_d: list[float] = field(default_factory=list)  # [m]
    landing_zdot_d: list[float] = field(default_factory=list)  # [m/s]
    landing_touchdown_time_s: float = 0.0  # [s] first touchdown after the apex (0: none)
    landing_touchdowns: int = 0  # touchdowns after the apex until rest (1: no bounce)
    landing_peak_motor_force_n: float = 0.0  # [N] peak |F_m| from touchdown to rest
    landing_peak_ground_force_n: float = 0.0  # [N] peak ground force after the impact
    rest_time_s: float = 0.0  # [s] at rest from then on (0: not planned to rest)
    settled_stroke_m: float = 0.0  # [m] z_m - z_r at rest
    settled_rod_height_m: float = 0.0  # [m] z_r at rest (0 = its rest height at the start)
    settled_foot_height_m: float = 0.0  # [m] z_f at rest (below 0: sunk into grains)

    def validate(self) -> None:
        """Raise PlanFileError unless the command samples are executable (finite, of a
        sane size and duration) and the scalar figures are finite."""
        n = len(self.time)
        if n < 2:
            raise PlanFileError(f"plan {self.id!r}: needs at least 2 samples, has {n}")
        if n > MAX_PLAN_SAMPLES:
            raise PlanFileError(
                f"plan {self.id!r}: {n} samples is too many (at most {MAX_PLAN_SAMPLES})")
        required = ("time", "z_d", "zdot_d")
        self._check_arrays([a for a in NODE_ARRAYS if a in required or getattr(self, a)],
                           "time")
        t = np.asarray(self.time, dtype=float)
        if np.any(np.diff(t) <= 0.0):
            k = int(np.argmax(np.diff(t) <= 0.0))
            raise PlanFileError(
                f"plan {self.id!r}: times must be strictly increasing, but time[{k + 1}] = "
                f"{float(t[k + 1])!r} s follows time[{k}] = {float(t[k])!r} s"
            )
        if t[-1] - t[0] > MAX_PLAN_DURATION_S:
            raise PlanFileError(
                f"plan {self.id!r}: lasts {float(t[-1] - t[0]):g} s, at most "
                f"{MAX_PLAN_DURATION_S:g} s (a jump lasts a fraction of a second)")
        self._check_command_bound("z_d")
        self._check_arrays(list(LANDING_ARRAYS), "landing_time")
        if self.landing_time:
            lt = np.asarray(self.landing_time)
            if lt[0] <= t[-1] or np.any(np.diff(lt) <= 0.0):
                raise PlanFileError(
                    f"plan {self.id!r}: landing times must be strictly increasing and after "
                    f"the last node ({float(t[-1])!r} s)")
            if lt[-1] - t[0] > MAX_PLAN_DURATION_S:
                raise PlanFileError(
                    f"plan {self.id!r}: its landing command ends {float(lt[-1] - t[0]):g} s "
                    f"after the start, at most {MAX_PLAN_DURATION_S:g} s")
            self._check_command_bound("landing_z_d")
        if len(self.phase_names) != len(self.phase_start_index):
            raise PlanFileError(
                f"plan {self.id!r}: {len(self.phase_names)} phase names but "
                f"{len(self.phase_start_index)} phase start indices"
            )
        if any(isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < n
               for i in self.phase_start_index):
            raise PlanFileError(
                f"plan {self.id!r}: 'phase_start_index' must be sample indices in [0, {n - 1}], "
                f"got {self.phase_start_index!r:.200}")
        for name in _FINITE_SCALARS:
            value = getattr(self, name)
            if not math.isfinite(value):
                raise PlanFileError(f"plan {self.id!r}: '{name}' must be finite, got {value!r}")

    def _check_arrays(self, names: list[str], reference: str) -> None:
        """Each array in ``names`` has as many samples as ``reference``, all finite."""
        n = len(getattr(self, reference))
        for name in names:
            values = getattr(self, name)
            if len(values) != n:
                raise PlanFileError(f"plan {self.id!r}: '{name}' has {len(values)} samples, "
                                    f"'{reference}' has {n}")
            if not all(math.isfinite(v) for v in values):
                raise PlanFileError(f"plan {self.id!r}: '{name}' has a NaN or infinite value")

    def _check_command_bound(self, name: str) -> None:
        """A command array stays within MAX_COMMAND_M (metres of stroke are no command of
        this robot)."""
        values = np.asarray(getattr(self, name), dtype=float)
        if values.size and float(np.max(np.abs(values))) > MAX_COMMAND_M:
            raise PlanFileError(f"plan {self.id!r}: '{name}' reaches beyond "
                                f"{MAX_COMMAND_M:g} m (metres of stroke are no command of "
                                f"this robot)")

    @property
    def duration_s(self) -> float:
        """Time from the start of motion to the end of the plan."""
        return float(self.time[-1] - self.time[0])

    def command(self) -> HermiteCommand:
        """The actuator command this plan asks for: the cubic Hermite curve through
        (time, z_d, zdot_d) and on through the landing samples after the apex, which
        is also what the drive's PVT mode interpolates.

        Raises :class:`~terrain_jump.errors.CommandError` for samples no command can
        follow (unequal lengths, NaN, times not increasing).
        """
        return HermiteCommand.from_samples(
            [*self.time, *self.landing_time], [*self.z_d, *self.landing_z_d],
            [*self.zdot_d, *self.landing_zdot_d])

    @property
    def whole_jump(self) -> bool:
        """True when the plan goes on past the apex to a landing and rest."""
        return bool(self.landing_time) and self.rest_time_s > 0.0

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON dictionary (with a format tag)."""
        return {"format": PLAN_FILE_FORMAT, **asdict(self)}

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str = "<dict>") -> Plan:
        """Build and validate a plan from :meth:`to_dict` output."""
        if not isinstance(data, dict):
            raise PlanFileError(f"{source}: a plan must be a JSON object")
        fmt = data.get("format")
        if fmt != PLAN_FILE_FORMAT and fmt not in OLD_PLAN_FILE_FORMATS:
            raise PlanFileError(
                f"{source}: 'format' is {fmt!r}, expected {PLAN_FILE_FORMAT!r} "
                f"(or the older {', '.join(map(repr, OLD_PLAN_FILE_FORMATS))})"
            )
        known = {f.name for f in fields(cls)}
        if fmt != PLAN_FILE_FORMAT:  # an older file cannot have the newer fields
            known -= _FORMAT_2_FIELDS
        unknown = sorted(set(data) - known - {"format"})
        if unknown:
            raise PlanFileError(f"{source}: unknown keys {unknown}")
        try:
            plan = cls(**{k: v for k, v in data.items() if k in known})
        except TypeError as exc:
            raise PlanFileError(f"{source}: {exc}") from None
        for name in (*NODE_ARRAYS, *LANDING_ARRAYS):
            values = getattr(plan, name)
            if not isinstance(values, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in values
            ):
                raise PlanFileError(f"{source}: '{name}' must be a list of numbers")
        _check_field_types(plan, source)
        try:
            plan.validate()
        except PlanFileError as exc:
            raise PlanFileError(f"{source}: {exc}") from None
        return plan


# Scalars that must be finite numbers, and the type every other checked field must have.
_FINITE_SCALARS: tuple[str, ...] = (
    "target_apex_height_m", "predicted_apex_height_m", "liftoff_time_s", "apex_time_s",
    "solve_time_s", "constraint_violation", "objective", "stamp_unix_s",
    "landing_touchdown_time_s", "landing_peak_motor_force_n", "landing_peak_ground_force_n",
    "rest_time_s", "settled_stroke_m", "settled_rod_height_m", "settled_foot_height_m",
)
_TEXT_FIELDS: tuple[str, ...] = (
    "id", "terrain", "solver_status", "warm_start_from", "parameters_yaml",
)


def _check_field_types(plan: Plan, source: str) -> None:
    """Raise PlanFileError naming the first field of a plan file of the wrong type."""
    for name in _FINITE_SCALARS:
        value = getattr(plan, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise PlanFileError(f"{source}: '{name}' must be a number, got "
                                f"{type(value).__name__}")
    for name in _TEXT_FIELDS:
        if not isinstance(getattr(plan, name), str):
            raise PlanFileError(f"{source}: '{name}' must be a string, got "
                                f"{type(getattr(plan, name)).__name__}")
    if not plan.terrain:
        raise PlanFileError(f"{source}: 'terrain' must name a terrain profile, got ''")
    for name in ("iterations", "landing_touchdowns"):
        value = getattr(plan, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise PlanFileError(f"{source}: '{name}' must be an integer >= 0, got "
                                f"{value!r:.50}")
    if not isinstance(plan.phase_names, list) or not all(
            isinstance(v, str) for v in plan.phase_names):
        raise PlanFileError(f"{source}: 'phase_names' must be a list of strings")
    if not isinstance(plan.phase_start_index, list):
        raise PlanFileError(f"{source}: 'phase_start_index' must be a list of integers")


# Keys of a plan's figures in the `--json` outputs, and the Plan attribute of each.
_SUMMARY_FIELDS = {
    "predicted_apex_height_m": "predicted_apex_height_m",
    "solve_time_s": "solve_time_s",
    "iterations": "iterations",
    "solver_status": "solver_status",
    "objective": "objective",
    "constraint_violation": "constraint_violation",
    "warm_start_from": "warm_start_from",
    "plan_id": "id",
    "liftoff_time_s": "liftoff_time_s",
    "apex_time_s": "apex_time_s",
    "landing_touchdown_time_s": "landing_touchdown_time_s",
    "landing_touchdowns": "landing_touchdowns",
    "landing_peak_motor_force_n": "landing_peak_motor_force_n",
    "landing_peak_ground_force_n": "landing_peak_ground_force_n",
    "rest_time_s": "rest_time_s",
    "settled_stroke_m": "settled_stroke_m",
    "settled_rod_height_m": "settled_rod_height_m",
    "settled_foot_height_m": "settled_foot_height_m",
}


def plan_summary(plan: Plan | None) -> dict[str, Any]:
    """A plan's figures as `terrain-jump plan --json` and `call plan --json` report them
    (each None, and 0 samples, when there is no plan)."""
    out: dict[str, Any] = {
        key: None if plan is None else getattr(plan, attr)
        for key, attr in _SUMMARY_FIELDS.items()
    }
    out["samples"] = 0 if plan is None else len(plan.time)
    return out


def save_plan(plan: Plan, path: str | os.PathLike[str]) -> Path:
    """Write a plan as JSON atomically (no half-written file on error)."""
    plan.validate()
    return atomic_write_text(path, json.dumps(plan.to_dict(), indent=1))


def load_plan(path: str | os.PathLike[str]) -> Plan:
    """Read and validate a plan JSON file."""
    p = Path(path)
    try:
        if p.stat().st_size > MAX_PLAN_FILE_BYTES:  # a plan is kilobytes; never read gigabytes
            raise PlanFileError(f"{p}: {p.stat().st_size} bytes is too large for a plan file "
                                f"(at most {MAX_PLAN_FILE_BYTES})")
        text = p.read_bytes().decode("utf-8")
    except OSError as exc:
        raise PlanFileError(f"{p}: cannot read plan file: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise PlanFileError(f"{p}: not a UTF-8 text file (byte 0x{exc.object[exc.start]:02x} "
                            f"at offset {exc.start}); plan files are JSON") from None
    except ValueError as exc:  # a NUL byte in the path
        raise PlanFileError(f"{str(p)!r}: not a usable path ({exc})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PlanFileError(f"{p}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    except RecursionError:  # [[[[...]]]] nested too deep for the parser
        raise PlanFileError(f"{p}: not valid JSON (nested too deeply)") from None
    return Plan.from_dict(data, source=str(p))
