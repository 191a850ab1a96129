"""The ``copley`` plugin found by name and run through HardwareComponent and the Executor
(the executor's own streaming loop and checks) against the simulated drive on a pty."""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable, Iterator

import pytest

from copley_support import COUNTS_PER_M, ORIGIN_COUNTS, DriveProcess, unique_multicast_group
from terrain_jump.execution import Executor
from terrain_jump.execution.checks import PlanRejectedError
from terrain_jump.execution.outcome import ExecutionStatus
from terrain_jump.hardware.component import HardwareComponent
from terrain_jump.hardware.copley import SimulatedCopleyDrive
from terrain_jump.hardware.copley.canopen_sim import CanopenSimulatedDrive
from terrain_jump.hardware.interface import CallbackReturn, LifecycleState
from terrain_jump.params import ModelParams
from terrain_jump.plan import Plan


def active_component(rigid: ModelParams, port: str, **parameters: object) -> HardwareComponent:
    component = HardwareComponent("copley")
    configured = component.configure(rigid, "rigid", {"port": port, "counts_per_m": COUNTS_PER_M,
                                                      **parameters})
    assert configured.status is CallbackReturn.SUCCESS, configured.message
    activated = component.activate()
    assert activated.status is CallbackReturn.SUCCESS, activated.message
    return component


def test_the_executor_jumps_through_copley_to_the_count(
        rigid: ModelParams, plan: Plan, drive_process: Callable[..., DriveProcess]) -> None:
    drive = drive_process()
    component = active_component(rigid, drive.port, baud=115200)
    executor = Executor(component)
    prepared = executor.prepare(plan)
    assert prepared.link is not None and prepared.link.ok
    result = executor.execute(plan)
    assert result.status is ExecutionStatus.SUCCEEDED, result.message
    assert result.underruns == 0 and result.late_segments == 0
    assert result.min_buffer_fill >= 1
    assert component.deactivate().status is CallbackReturn.SUCCESS
    assert component.cleanup().status is CallbackReturn.SUCCESS
    record = drive.close()
    assert record["underruns"] == 0
    assert result.segments_sent == len(prepared.segments) == len(record["points"])
    z0 = prepared.segments[0].position_m
    worst = max(abs(position - ORIGIN_COUNTS - (s.position_m - z0) * COUNTS_PER_M)
                for (_, _, position, _), s in zip(record["points"], prepared.segments,
                                                  strict=True))
    assert worst <= 0.5
    assert record["hop_height_m"] == pytest.approx(plan.predicted_apex_height_m, abs=2e-3)


def test_the_executor_refuses_a_plan_the_link_cannot_feed(
        rigid: ModelParams, plan: Plan, drive: SimulatedCopleyDrive) -> None:
    component = active_component(rigid, drive.port, baud=9600)
    with pytest.raises(PlanRejectedError, match="9600 baud carries 2[0-9] segments/s") as info:
        Executor(component).execute(plan, segment_duration_s=0.001)
    assert "the plan needs 1000 (1 ms segments)" in str(info.value)
    assert drive.record.executed == [] and not drive.moving
    component.shutdown()


def test_a_drive_fault_mid_jump_stops_it_and_the_executor_serves_the_next(
        rigid: ModelParams, plan: Plan, drive_process: Callable[..., DriveProcess]) -> None:
    drive = drive_process(inject=["fault:100"])
    component = active_component(rigid, drive.port, baud=115200)
    executor = Executor(component)
    result = executor.execute(plan)
    assert result.status is ExecutionStatus.PLUGIN_ERROR
    assert "drive fault: following error (r0xa4 = 0x200)" in result.message
    status = drive.status()
    assert drive.wait_until_still() and status["executed"] < result.segments_total
    # Made safe and re-armed: the next jump runs to its end.
    assert component.state is LifecycleState.ACTIVE
    again = executor.execute(plan)
    assert again.status is ExecutionStatus.SUCCEEDED, again.message
    component.shutdown()


def test_configure_failures_say_why_through_the_component(rigid: ModelParams) -> None:
    component = HardwareComponent("copley")
    missing = component.configure(rigid, "rigid", {"port": "/dev/does-not-exist-copley"})
    assert "cannot open serial port /dev/does-not-exist-copley" in missing.message
    assert component.state is LifecycleState.UNCONFIGURED
    unknown = component.configure(rigid, "rigid", {"port": "/dev/null", "parity": "odd"})
    assert unknown.status is CallbackReturn.FAILURE and "parity" in unknown.message


# --- over CANopen ------------------------------------------------------------------------


@pytest.fixture
def can_channel() -> str:
    return f"copley-exec-{uuid.uuid4().hex[:12]}"


@pytest.fixture
def can_drive(rigid: ModelParams, plan: Plan,
              can_channel: str) -> Iterator[CanopenSimulatedDrive]:
    drive = CanopenSimulatedDrive(rigid, can_channel=can_channel, counts_per_m=COUNTS_PER_M,
                                  origin_counts=ORIGIN_COUNTS, start_position_m=plan.z_d[0])
    drive.start()
    yield drive
    drive.close()


def active_can_component(rigid: ModelParams, channel: str,
                         **parameters: object) -> HardwareComponent:
    return active_component(rigid, "", transport="canopen", can_channel=channel,
                            **parameters)


def test_the_executor_jumps_through_copley_over_canopen_to_the_count(
        rigid: ModelParams, plan: Plan, can_channel: str,
        can_drive: CanopenSimulatedDrive) -> None:
    component = active_can_component(rigid, can_channel)
    executor = Executor(component)
    prepared = executor.prepare(plan)
    assert prepared.link is not None and prepared.link.ok
    assert prepared.link.utilisation < 0.05  # 100 segments/s of the 7383/s at 1 Mbit/s
    result = executor.execute(plan)
    assert result.status is ExecutionStatus.SUCCEEDED, result.message
    assert result.underruns == 0 and result.min_buffer_fill >= 1
    executed = [point for _, point in can_drive.record.executed]
    assert result.segments_sent == len(prepared.segments) == len(executed)
    z0 = prepared.segments[0].position_m
    worst = max(abs(point.position_counts - ORIGIN_COUNTS - (s.position_m - z0) * COUNTS_PER_M)
                for point, s in zip(executed, prepared.segments, strict=True))
    assert worst <= 0.5 and can_drive.record.underruns == 0
    assert component.deactivate().status is CallbackReturn.SUCCESS
    assert component.cleanup().status is CallbackReturn.SUCCESS


def test_the_executor_refuses_a_plan_the_can_bus_cannot_feed(
        rigid: ModelParams, plan: Plan, can_channel: str,
        can_drive: CanopenSimulatedDrive) -> None:
    component = active_can_component(rigid, can_channel, bitrate=10_000)
    with pytest.raises(PlanRejectedError, match="the 10000 bit/s CAN bus carries 50 "
                       "segments/s"):
        Executor(component).execute(plan, segment_duration_s=0.001)
    assert can_drive.record.executed == [] and not can_drive.moving
    component.shutdown()


def test_a_can_drive_fault_mid_jump_stops_it_and_the_executor_serves_the_next(
        rigid: ModelParams, plan: Plan, can_channel: str,
        can_drive: CanopenSimulatedDrive) -> None:
    component = active_can_component(rigid, can_channel)
    executor = Executor(component)
    can_drive.inject("fault", 100)
    result = executor.execute(plan)
    assert result.status is ExecutionStatus.PLUGIN_ERROR
    assert "drive fault: following error (0x603F = 0x8611" in result.message
    assert not can_drive.moving and len(can_drive.record.executed) < result.segments_total
    assert component.state is LifecycleState.ACTIVE
    again = executor.execute(plan)
    assert again.status is ExecutionStatus.SUCCEEDED, again.message
    component.shutdown()


def test_a_can_bus_with_no_drive_fails_configure_through_the_component(
        rigid: ModelParams, can_channel: str) -> None:
    component = HardwareComponent("copley")
    result = component.configure(rigid, "rigid", {"transport": "canopen",
                                                  "can_channel": can_channel,
                                                  "reply_timeout_s": 0.05})
    assert result.status is not CallbackReturn.SUCCESS
    assert f"no CANopen node 1 answers on CAN interface 'virtual' channel '{can_channel}'" \
        in result.message
    assert component.state is LifecycleState.UNCONFIGURED


def test_the_standalone_can_drive_process_jumps_over_udp_multicast(
        rigid: ModelParams, plan: Plan, drive_process: Callable[..., DriveProcess]) -> None:
    group = unique_multicast_group()
    drive = drive_process(can_channel=group)
    component = active_can_component(rigid, drive.port, can_interface="udp_multicast")
    result = Executor(component).execute(plan)
    assert result.status is ExecutionStatus.SUCCEEDED, result.message
    assert result.underruns == 0
    component.shutdown()
    record = drive.close()
    assert record["underruns"] == 0 and len(record["points"]) == result.segments_sent
    assert record["hop_height_m"] == pytest.approx(plan.predicted_apex_height_m, abs=2e-3)


def test_the_simulated_drive_is_the_rigs_camera(
        rigid: ModelParams, plan: Plan, drive: SimulatedCopleyDrive) -> None:
    """What the sim-copley-* profiles publish on /rod_track: the rod's rise above rest on
    the move's clock. Its highest sample is at least the rod's rise at the plant's CoM
    apex (hop_height_m; 1 ms frames, where the rod barely moves) and not much more (the
    rod, riding on the body, may peak a little apart from the CoM)."""
    component = active_component(rigid, drive.port, baud=115200)
    result = Executor(component).execute(plan)
    assert result.status is ExecutionStatus.SUCCEEDED, result.message
    deadline = time.monotonic() + 30.0
    while drive.plant.hop_height_m is None and time.monotonic() < deadline:
        time.sleep(0.05)
    component.shutdown()
    samples = drive.take_camera_samples()
    assert drive.take_camera_samples().time_s == []  # taken once
    times = list(samples.time_s)
    assert times == sorted(times) and 0.0 < times[0] < 0.01
    # one frame per servo step (1 kHz) over the jump's command at least
    assert len(times) >= 0.9 * plan.time[-1] * 1000
    apex = drive.plant.hop_height_m
    assert apex is not None
    assert apex - 5e-5 <= max(samples.rod_height_m) <= apex + 1e-3
    assert abs(samples.rod_height_m[0]) < 1e-3  # at rest when the move starts
