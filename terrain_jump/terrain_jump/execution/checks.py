"""The checks a plan passes before anything moves; each refusal says which and by how much.

In order: every command sample finite, times strictly increasing (and the rest of
:meth:`Plan.validate`), made for the rig's terrain and parameter set (unless the
caller overrides that), the sampled command within the stroke and speed limits, the
planned motor force within the force limit and the drive's peak current, the
segment duration one the drive takes, and the link able to keep the drive's buffer
ahead of the whole jump (the plugin's own link-budget check).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import yaml

from terrain_jump.errors import PlanFileError
from terrain_jump.execution.outcome import PlanRejectedError
from terrain_jump.hardware.interface import LinkCheck, Segment, SegmentSchedule
from terrain_jump.params import ModelParams
from terrain_jump.plan import LANDING_ARRAYS, Plan

# The paper gives no speed limit for the actuator; this bounds the command's speed at a
# few times what any planned jump of this robot asks (about 1 m/s), so a corrupted plan
# cannot slam the motor across its stroke. The executor node exposes it as a parameter.
DEFAULT_MAX_SPEED_M_PER_S = 3.0
# Relative slack on the limits: a plan the planner made exactly at a limit passes.
_LIMIT_SLACK = 1e-6

_COMMAND_ARRAYS = ("time", "z_d", "zdot_d", *LANDING_ARRAYS)


def _rejected(plan: Plan, reason: str) -> PlanRejectedError:
    return PlanRejectedError(f"plan {plan.id!r} refused: {reason}")


def check_samples(plan: Plan) -> None:
    """Every command sample finite and times strictly increasing, then :meth:`Plan.validate`."""
    for name in _COMMAND_ARRAYS:
        for k, value in enumerate(getattr(plan, name)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise _rejected(plan, f"{name}[{k}] is {value!r}: every command sample must be "
                                f"a finite number")
    times = [*plan.time, *plan.landing_time]
    for k in range(1, len(times)):
        if not times[k] > times[k - 1]:
            raise _rejected(plan, f"its times must increase, but sample {k} at {times[k]!r} s "
                            f"follows {times[k - 1]!r} s")
    try:
        plan.validate()
    except PlanFileError as exc:
        raise _rejected(plan, str(exc)) from None


def _differences(planned: Any, rig: Any, path: str = "") -> Iterator[str]:
    """Where two parameter trees differ, as ``key: plan value vs rig value``."""
    if isinstance(planned, dict) and isinstance(rig, dict):
        for key in sorted(set(planned) | set(rig), key=str):
            where = f"{path}.{key}" if path else str(key)
            if key not in planned or key not in rig:
                yield f"{where} only in the {'rig' if key in rig else 'plan'}'s set"
            else:
                yield from _differences(planned[key], rig[key], where)
    elif isinstance(planned, float) or isinstance(rig, float):
        try:
            same = math.isclose(float(planned), float(rig), rel_tol=1e-12, abs_tol=0.0)
        except (TypeError, ValueError):
            same = False
        if not same:
            yield f"{path} = {planned!r} in the plan, {rig!r} on the rig"
    elif planned != rig:
        yield f"{path} = {planned!r} in the plan, {rig!r} on the rig"


def check_made_for(plan: Plan, model: ModelParams, terrain: str, *,
                   terrain_override: bool = False, parameters_override: bool = False) -> None:
    """The plan was made for this terrain and parameter set (unless overridden)."""
    if plan.terrain != terrain and not terrain_override:
        raise _rejected(plan, f"it was made for terrain {plan.terrain!r}, the rig is configured "
                        f"for {terrain!r} (override the terrain check to run it anyway)")
    if parameters_override:
        return
    if not plan.parameters_yaml.strip():
        raise _rejected(plan, "it carries no parameter set, so it cannot be checked against "
                        "the rig's (override the parameter check to run it anyway)")
    try:
        planned = yaml.safe_load(plan.parameters_yaml)
    except yaml.YAMLError as exc:
        raise _rejected(plan, f"its parameter set is not valid YAML ({exc})") from None
    rig = model.to_dict()
    if terrain_override and isinstance(planned, dict):
        planned = {k: v for k, v in planned.items() if k != "terrain"}
        rig = {k: v for k, v in rig.items() if k != "terrain"}
    different = list(_differences(planned, rig))
    if different:
        more = f" (and {len(different) - 1} more)" if len(different) > 1 else ""
        raise _rejected(plan, f"it was made for another parameter set than the rig's: "
                        f"{different[0]}{more}")


def check_limits(plan: Plan, model: ModelParams, segments: Sequence[Segment], *,
                 max_speed_m_per_s: float = DEFAULT_MAX_SPEED_M_PER_S) -> None:
    """The sampled command within stroke and speed, the planned force within its limits."""
    stroke = model.limits.max_actuator_stroke_m
    for seg in segments:
        if abs(seg.position_m) > stroke * (1 + _LIMIT_SLACK):
            raise _rejected(plan, f"its command reaches {seg.position_m * 1e3:.2f} mm at "
                            f"t = {seg.time_s:.3f} s, beyond the stroke limit of "
                            f"+-{stroke * 1e3:.2f} mm")
        if abs(seg.velocity_m_per_s) > max_speed_m_per_s * (1 + _LIMIT_SLACK):
            raise _rejected(plan, f"its command moves at {seg.velocity_m_per_s:.3f} m/s at "
                            f"t = {seg.time_s:.3f} s, beyond the speed limit of "
                            f"{max_speed_m_per_s:g} m/s")
    force_limit = min(model.limits.max_motor_force_n, model.drive.peak_force_n)
    forces = [(abs(f), f"at t = {t:.3f} s") for t, f in zip(plan.time, plan.motor_force,
                                                           strict=False)]
    forces.append((abs(plan.landing_peak_motor_force_n), "after the apex"))
    for value, when in forces:
        if not math.isfinite(value):
            raise _rejected(plan, f"its planned motor force {when} is {value!r}")
        if value > force_limit * (1 + _LIMIT_SLACK):
            raise _rejected(plan, f"it needs {value:.2f} N of motor force {when}, beyond the "
                            f"limit of {force_limit:.2f} N (task limit "
                            f"{model.limits.max_motor_force_n:g} N, drive peak "
                            f"{model.drive.peak_force_n:.2f} N)")


def check_link(plan: Plan, schedule: SegmentSchedule,
               link: Callable[[SegmentSchedule], LinkCheck]) -> LinkCheck:
    """The plugin's link-budget check of the schedule; PlanRejectedError when it fails."""
    result = link(schedule)
    if not result.ok:
        raise _rejected(plan, f"the link cannot keep the drive's buffer ahead of "
                        f"{schedule.segment_count} segments of "
                        f"{schedule.segment_duration_s * 1e3:g} ms: "
                        f"{result.message or 'the plugin says no'}")
    return result


def check_plan(plan: Plan, *, model: ModelParams, terrain: str,
               segments: Sequence[Segment] | None = None,
               schedule: SegmentSchedule | None = None,
               link: Callable[[SegmentSchedule], LinkCheck] | None = None,
               terrain_override: bool = False, parameters_override: bool = False,
               max_speed_m_per_s: float = DEFAULT_MAX_SPEED_M_PER_S) -> LinkCheck | None:
    """Every check of the module docstring; raises :class:`PlanRejectedError` at the first
    that fails. ``segments``/``schedule`` are the sampled command (the limits are checked
    on them when given), ``link`` the plugin's link check (e.g.
    ``component.check_link``). Returns the link check's result (None without ``link``).
    """
    check_samples(plan)
    check_made_for(plan, model, terrain, terrain_override=terrain_override,
                   parameters_override=parameters_override)
    check_limits(plan, model, segments or [], max_speed_m_per_s=max_speed_m_per_s)
    if link is not None and schedule is not None:
        return check_link(plan, schedule, link)
    return None
