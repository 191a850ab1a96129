"""terrain_jump.ros: Plan <-> JumpPlan conversion and the QoS profiles of topics.py,
in this process (no node, no DDS traffic)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from terrain_jump import topics
from terrain_jump.errors import PlanFileError
from terrain_jump.plan import Plan

rclpy = pytest.importorskip("rclpy")
terrain_msgs = pytest.importorskip("terrain_msgs.msg")

from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from terrain_msgs.msg import JumpPlan  # noqa: E402

from terrain_jump.ros import conversions  # noqa: E402
from terrain_jump.ros.qos import qos_profile  # noqa: E402


def sample_plan(n: int = 7) -> Plan:
    t = [0.01 * k for k in range(n)]
    return Plan(
        id="poppy_seeds-0.060-31-abc123",
        terrain="poppy_seeds",
        target_apex_height_m=0.06,
        predicted_apex_height_m=0.0601,
        time=t,
        z_d=[0.001 * k for k in range(n)],
        zdot_d=[0.1] * n,
        phase_names=["hold", "penetration", "flight"],
        phase_start_index=[0, 2, 5],
        liftoff_time_s=0.05,
        apex_time_s=0.06,
        z_m=[0.002 * k for k in range(n)],
        z_r=[0.003 * k for k in range(n)],
        z_f=[-0.001 * k for k in range(n)],
        zdot_m=[0.2] * n,
        zdot_r=[0.3] * n,
        zdot_f=[-0.1] * n,
        motor_force=[40.0 - k for k in range(n)],
        ground_force=[5.0 + k for k in range(n)],
        solver_status="Solve_Succeeded",
        iterations=42,
        solve_time_s=0.75,
        constraint_violation=1e-9,
        objective=1.39,
        warm_start_from="poppy_seeds-0.055-31-def456",
        stamp_unix_s=1_765_000_000.123456789,
        parameters_yaml="robot: {}\n",
        landing_time=[0.08, 0.2, 1.1],
        landing_z_d=[0.015, -0.01, 0.0],
        landing_zdot_d=[0.0, 0.0, 0.0],
        landing_touchdown_time_s=0.15,
        landing_touchdowns=1,
        landing_peak_motor_force_n=30.5,
        landing_peak_ground_force_n=35.25,
        rest_time_s=1.1,
        settled_stroke_m=1e-7,
        settled_rod_height_m=-2e-6,
        settled_foot_height_m=-0.027,
    )


# --- conversions -------------------------------------------------------------


def test_the_conversion_table_covers_every_field_of_both_types() -> None:
    plan_fields = {f.name for f in dataclasses.fields(Plan)}
    msg_fields = set(JumpPlan.get_fields_and_field_types())
    arrays = (
        conversions.FLOAT_ARRAY_FIELDS
        + conversions.INT_ARRAY_FIELDS
        + conversions.STRING_ARRAY_FIELDS
    )
    core_side = {c for c, _ in conversions.SCALAR_FIELDS} | set(arrays)
    ros_side = {r for _, r in conversions.SCALAR_FIELDS} | set(arrays)
    assert core_side | {conversions.STAMP_FIELD[0]} == plan_fields
    assert ros_side | {conversions.STAMP_FIELD[1]} == msg_fields


def test_plan_round_trips_through_a_serialized_jump_plan() -> None:
    plan = sample_plan()
    msg = conversions.plan_to_msg(plan)
    assert msg.target_apex_height == 0.06 and msg.iterations == 42
    assert list(msg.phase_start_index) == [0, 2, 5]
    assert msg.stamp.sec == 1_765_000_000 and abs(msg.stamp.nanosec - 123_456_789) <= 1000
    wire = serialize_message(msg)
    back = conversions.msg_to_plan(deserialize_message(wire, JumpPlan))
    for f in dataclasses.fields(Plan):
        a, b = getattr(plan, f.name), getattr(back, f.name)
        if f.name == "stamp_unix_s":
            assert math.isclose(a, b, abs_tol=1e-6)
        else:
            assert a == b, f.name


def test_a_broken_message_is_refused_unless_validation_is_off() -> None:
    msg = conversions.plan_to_msg(sample_plan())
    msg.z_d = [0.0]  # one sample, time has seven
    with pytest.raises(PlanFileError, match="'z_d' has 1 samples"):
        conversions.msg_to_plan(msg)
    assert conversions.msg_to_plan(msg, validate=False).z_d == [0.0]


def test_stamp_conversion_edges() -> None:
    assert conversions.unix_to_time(0.0).sec == 0
    t = conversions.unix_to_time(2.9999999999)
    assert (t.sec, t.nanosec) == (3, 0)
    with pytest.raises(ValueError):
        conversions.unix_to_time(float("nan"))


def test_failure_response_carries_an_empty_plan() -> None:
    r = conversions.plan_response(False, "target above the reachable 0.08 m", None)
    assert not r.success and r.message.startswith("target above")
    assert len(r.plan.time) == 0 and r.plan.id == ""


def test_latched_plan_qos_is_reliable_transient_local_keep_last_1() -> None:
    q = qos_profile(topics.JUMP_PLAN_QOS)
    assert q.reliability == ReliabilityPolicy.RELIABLE
    assert q.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert q.history == HistoryPolicy.KEEP_LAST and q.depth == 1
    with pytest.raises(ValueError, match="unknown QoS value 'sometimes'"):
        qos_profile({"reliability": "sometimes"})
    for ep in topics.ENDPOINTS:
        if ep.qos is not None:
            qos_profile(ep.qos)


# --- the executor's messages ---------------------------------------------------------


def test_a_stream_result_becomes_an_execute_jump_result_field_by_field() -> None:
    from terrain_jump.execution.outcome import ExecutionStatus, StreamResult

    stream = StreamResult(
        ExecutionStatus.CANCELED, "canceled mid-jump", plan_id="p1", segments_total=900,
        segments_sent=412, late_segments=3, missed_segments=488, min_buffer_fill=11,
        buffer_depth=32, underruns=1, max_lateness_s=0.004, lateness_p50_s=0.0002,
        lateness_p99_s=0.0021, duration_s=0.8,
    )
    r = conversions.execute_result(stream, "p1")
    assert (r.success, r.status, r.message, r.plan_id) == (
        False, "canceled", "canceled mid-jump", "p1")
    assert (r.samples_sent, r.late_samples, r.missed_samples, r.underruns) == (412, 3, 488, 1)
    assert (r.min_buffer_fill, r.buffer_depth) == (11, 32)
    assert (r.max_lateness, r.lateness_p50, r.lateness_p99, r.duration) == (
        0.004, 0.0002, 0.0021, 0.8)
    ok = conversions.execute_result(
        StreamResult(ExecutionStatus.SUCCEEDED, "done", max_lateness_s=math.nan), "p2")
    assert ok.success and ok.max_lateness == 0.0  # not measured: 0, never NaN on the wire
    assert conversions.execute_result(StreamResult(ExecutionStatus.DRY_RUN, "ok"), "").success


def test_states_and_camera_samples_become_batches_with_stamps_from_the_start() -> None:
    from terrain_jump.hardware.interface import ActuatorState, CameraSamples

    states = [ActuatorState(time_s=0.5 + 0.001 * k, position_m=0.001 * k,
                            velocity_m_per_s=0.1, commanded_position_m=0.002 * k,
                            current_a=1.5) for k in range(4)]
    batch = conversions.actuator_batch(states, "p1", 1_700_000_000.0)
    assert batch.plan_id == "p1" and list(batch.time) == [s.time_s for s in states]
    assert list(batch.z_d) == [s.commanded_position_m for s in states]
    assert list(batch.actuator_position) == [s.position_m for s in states]
    assert list(batch.motor_current) == [1.5] * 4
    assert conversions.time_to_unix(batch.stamp) == pytest.approx(1_700_000_000.5, abs=1e-6)
    track = conversions.rod_track_batch(
        CameraSamples(time_s=[0.25, 0.26], rod_height_m=[0.0, 0.0001]), "p1", 1_700_000_000.0)
    assert list(track.rod_height) == [0.0, 0.0001] and track.plan_id == "p1"
    assert conversions.time_to_unix(track.stamp) == pytest.approx(1_700_000_000.25, abs=1e-6)
