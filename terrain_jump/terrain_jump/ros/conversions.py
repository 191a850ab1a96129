"""Pure conversions between the core's types and terrain_msgs messages.

``terrain_jump.plan.Plan`` mirrors ``terrain_msgs/msg/JumpPlan`` field by
field; the table below is the whole mapping (core name, message name), and a
test checks that it covers every field of both, so adding a field to one and
not the other fails loudly. The executor's side: ExecuteJump results and
feedback from the core's streamer, ActuatorState and camera samples as the
batches of /actuator_state and /rod_track.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from builtin_interfaces.msg import Time
from terrain_msgs.action import ExecuteJump
from terrain_msgs.msg import ActuatorStateBatch, JumpPlan, RodTrackBatch
from terrain_msgs.srv import PlanJump

from terrain_jump.hardware.interface import ActuatorState, CameraSamples
from terrain_jump.plan import LANDING_ARRAYS, NODE_ARRAYS, Plan

#: Plan field -> JumpPlan field, for every field but the stamp (converted
#: between Plan.stamp_unix_s [s since the epoch] and JumpPlan.stamp).
SCALAR_FIELDS: tuple[tuple[str, str], ...] = (
    ("id", "id"),
    ("terrain", "terrain"),
    ("target_apex_height_m", "target_apex_height"),
    ("predicted_apex_height_m", "predicted_apex_height"),
    ("liftoff_time_s", "liftoff_time"),
    ("apex_time_s", "apex_time"),
    ("solver_status", "solver_status"),
    ("iterations", "iterations"),
    ("solve_time_s", "solve_time"),
    ("constraint_violation", "constraint_violation"),
    ("objective", "objective"),
    ("warm_start_from", "warm_start_from"),
    ("parameters_yaml", "parameters_yaml"),
    ("landing_touchdown_time_s", "landing_touchdown_time"),
    ("landing_touchdowns", "landing_touchdowns"),
    ("landing_peak_motor_force_n", "landing_peak_motor_force"),
    ("landing_peak_ground_force_n", "landing_peak_ground_force"),
    ("rest_time_s", "rest_time"),
    ("settled_stroke_m", "settled_stroke"),
    ("settled_rod_height_m", "settled_rod_height"),
    ("settled_foot_height_m", "settled_foot_height"),
)
_INT_SCALARS = frozenset({"iterations", "landing_touchdowns"})

#: Sequence fields with the same name in both: the plan's per-node arrays and its
#: command after the apex.
FLOAT_ARRAY_FIELDS: tuple[str, ...] = NODE_ARRAYS + LANDING_ARRAYS
INT_ARRAY_FIELDS: tuple[str, ...] = ("phase_start_index",)
STRING_ARRAY_FIELDS: tuple[str, ...] = ("phase_names",)

STAMP_FIELD = ("stamp_unix_s", "stamp")


def unix_to_time(seconds: float) -> Time:
    """Seconds since the epoch -> builtin_interfaces/Time (0 stays 0)."""
    if not math.isfinite(seconds) or seconds < 0.0:
        raise ValueError(f"stamp must be a finite time >= 0 s, got {seconds!r}")
    total_ns = round(seconds * 1e9)
    sec, nanosec = divmod(total_ns, 1_000_000_000)
    return Time(sec=int(sec), nanosec=int(nanosec))


def time_to_unix(stamp: Time) -> float:
    """builtin_interfaces/Time -> seconds since the epoch."""
    return stamp.sec + stamp.nanosec * 1e-9


def plan_to_msg(plan: Plan) -> JumpPlan:
    """A core Plan as a JumpPlan message."""
    msg = JumpPlan()
    for core, ros in SCALAR_FIELDS:
        value = getattr(plan, core)
        if ros in _INT_SCALARS:
            value = int(value)
        elif isinstance(getattr(msg, ros), float):
            value = float(value)
        setattr(msg, ros, value)
    for name in FLOAT_ARRAY_FIELDS:
        setattr(msg, name, [float(v) for v in getattr(plan, name)])
    for name in INT_ARRAY_FIELDS:
        setattr(msg, name, [int(v) for v in getattr(plan, name)])
    for name in STRING_ARRAY_FIELDS:
        setattr(msg, name, [str(v) for v in getattr(plan, name)])
    msg.stamp = unix_to_time(float(plan.stamp_unix_s))
    return msg


def msg_to_plan(msg: JumpPlan, *, validate: bool = True) -> Plan:
    """A JumpPlan message as a core Plan (validated unless told otherwise).

    Raises terrain_jump.errors.PlanFileError when ``validate`` and the samples
    are not executable (too few, mismatched lengths, NaN, times not increasing).
    """
    kwargs: dict[str, object] = {}
    for core, ros in SCALAR_FIELDS:
        kwargs[core] = getattr(msg, ros)
    for name in FLOAT_ARRAY_FIELDS:
        kwargs[name] = [float(v) for v in getattr(msg, name)]
    for name in INT_ARRAY_FIELDS:
        kwargs[name] = [int(v) for v in getattr(msg, name)]
    for name in STRING_ARRAY_FIELDS:
        kwargs[name] = [str(v) for v in getattr(msg, name)]
    kwargs[STAMP_FIELD[0]] = time_to_unix(msg.stamp)
    plan = Plan(**kwargs)  # type: ignore[arg-type]
    if validate:
        plan.validate()
    return plan


def plan_response(success: bool, message: str, plan: Plan | None) -> PlanJump.Response:
    """A PlanJump response (an empty JumpPlan when there is no plan)."""
    response = PlanJump.Response()
    response.success = bool(success)
    response.message = str(message)
    response.plan = plan_to_msg(plan) if plan is not None else JumpPlan()
    return response


# --- the executor: ExecuteJump results and feedback, state and camera batches ----------


def execute_result(stream: Any, plan_id: str) -> ExecuteJump.Result:
    """An ExecuteJump result from the core's StreamResult (terrain_jump.execution)."""
    result = ExecuteJump.Result()
    status = str(stream.status)
    result.success = status in ("succeeded", "dry_run")
    result.status = status
    result.message = str(stream.message)
    result.plan_id = str(plan_id)
    result.samples_sent = int(stream.segments_sent)
    result.late_samples = int(stream.late_segments)
    result.missed_samples = int(stream.missed_segments)
    result.underruns = int(stream.underruns)
    result.min_buffer_fill = max(int(stream.min_buffer_fill), 0)
    result.buffer_depth = int(stream.buffer_depth)
    result.max_lateness = _finite(stream.max_lateness_s)
    result.lateness_p50 = _finite(stream.lateness_p50_s)
    result.lateness_p99 = _finite(stream.lateness_p99_s)
    result.duration = _finite(stream.duration_s)
    return result


def execute_feedback(feedback: Any) -> ExecuteJump.Feedback:
    """An ExecuteJump feedback message from the streamer's feedback."""
    msg = ExecuteJump.Feedback()
    msg.progress = _finite(feedback.progress)
    msg.elapsed = _finite(feedback.elapsed_s)
    msg.samples_sent = int(feedback.segments_sent)
    msg.commanded_position = _finite(feedback.commanded_position_m)
    msg.measured_position = _finite(feedback.measured_position_m)
    return msg


def actuator_batch(
    states: Sequence[ActuatorState], plan_id: str, start_unix_s: float
) -> ActuatorStateBatch:
    """ActuatorState samples as one batch; ``start_unix_s``: host time at the start of
    motion (the stamp is that plus the first sample's time)."""
    msg = ActuatorStateBatch()
    msg.plan_id = str(plan_id)
    msg.stamp = unix_to_time(max(start_unix_s + (states[0].time_s if states else 0.0), 0.0))
    msg.time = [float(s.time_s) for s in states]
    msg.z_d = [float(s.commanded_position_m) for s in states]
    msg.actuator_position = [float(s.position_m) for s in states]
    msg.actuator_velocity = [float(s.velocity_m_per_s) for s in states]
    msg.motor_current = [float(s.current_a) for s in states]
    return msg


def rod_track_batch(samples: CameraSamples, plan_id: str, start_unix_s: float) -> RodTrackBatch:
    """Camera samples as one RodTrackBatch (stamp as :func:`actuator_batch`)."""
    msg = RodTrackBatch()
    msg.plan_id = str(plan_id)
    times = [float(t) for t in samples.time_s]
    msg.stamp = unix_to_time(max(start_unix_s + (times[0] if times else 0.0), 0.0))
    msg.time = times
    msg.rod_height = [float(h) for h in samples.rod_height_m]
    return msg


def _finite(value: Any) -> float:
    """A float for a message field (NaN / inf as 0: "not measured")."""
    number = float(value)
    return number if math.isfinite(number) else 0.0
