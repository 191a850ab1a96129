"""The ``copley`` plugin over CANopen against the simulated drive (a canopen LocalNode) on
python-can's virtual bus: a whole jump to the count, the link check, each injected fault,
a bus with no drive, the drive's refusals of out-of-order commands; and on vcan0 where
the kernel has it."""

from __future__ import annotations

import subprocess
import time
import uuid
from collections.abc import Iterator

import canopen
import pytest
from canopen.sdo import SdoAbortedError

from copley_support import (
    COUNTS_PER_M,
    ORIGIN_COUNTS,
    can_parameters,
    configure_can,
    plan_segments,
    stream,
)
from terrain_jump.hardware.copley import CopleyConfigError, CopleyDrive
from terrain_jump.hardware.copley import canopen_od as cod
from terrain_jump.hardware.copley.canopen_sim import CanopenSimulatedDrive
from terrain_jump.hardware.copley.errors import CanLinkError
from terrain_jump.hardware.interface import CallbackReturn, PluginConfig
from terrain_jump.params import ModelParams
from terrain_jump.plan import Plan


@pytest.fixture
def channel() -> str:
    """A virtual bus of this test alone."""
    return f"copley-{uuid.uuid4().hex[:12]}"


@pytest.fixture
def can_drive(rigid: ModelParams, plan: Plan, channel: str) -> Iterator[CanopenSimulatedDrive]:
    drive = CanopenSimulatedDrive(rigid, can_channel=channel, counts_per_m=COUNTS_PER_M,
                                  origin_counts=ORIGIN_COUNTS, start_position_m=plan.z_d[0])
    drive.start()
    yield drive
    drive.close()


def wait_still(drive: CanopenSimulatedDrive, polls: int = 400) -> bool:
    """True once the drive has stopped moving (polled, bounded by a count)."""
    for _ in range(polls):
        if not drive.moving:
            return True
        time.sleep(0.01)
    return False


def test_a_planned_jump_executes_to_the_count_and_never_runs_dry(
        rigid: ModelParams, plan: Plan, channel: str, can_drive: CanopenSimulatedDrive) -> None:
    plugin = configure_can(rigid, channel)
    schedule, segments = plan_segments(plan, 0.01)
    outcome = stream(plugin, schedule, segments)
    assert outcome.error == ""
    assert outcome.underruns == 0 and can_drive.record.underruns == 0
    assert outcome.min_fill_while_feeding is not None and outcome.min_fill_while_feeding >= 1
    executed = [point for _, point in can_drive.record.executed]
    assert len(executed) == len(segments) == outcome.sent
    z0 = segments[0].position_m
    # Each executed point is the plan's z_d in counts, to the count's rounding.
    worst = max(abs(point.position_counts - ORIGIN_COUNTS - (s.position_m - z0) * COUNTS_PER_M)
                for point, s in zip(executed, segments, strict=True))
    assert worst <= 0.5
    # PVT velocities cross the bus in whole counts/s: the plan's zdot_d to that rounding.
    assert all(abs(point.velocity_tenth_counts_per_s / 10 - s.velocity_m_per_s * COUNTS_PER_M)
               <= 0.5 for point, s in zip(executed[:-1], segments[:-1], strict=True))
    assert executed[-1].time_ms == 0 and all(p.time_ms == 10 for p in executed[:-1])
    assert plugin.on_deactivate() is CallbackReturn.SUCCESS
    assert can_drive.summary()["state"] == "READY_TO_SWITCH_ON"  # powered down
    assert wait_still(can_drive)
    # The rig moved by the plan: the simulated hop reaches the planner's apex.
    for _ in range(400):
        if can_drive.plant.hop_height_m is not None:
            break
        time.sleep(0.01)
    assert can_drive.plant.hop_height_m == pytest.approx(plan.predicted_apex_height_m,
                                                         abs=2e-3)
    assert plugin.on_cleanup() is CallbackReturn.SUCCESS


def test_the_link_check_refuses_an_impossible_plan_before_motion(
        rigid: ModelParams, plan: Plan, channel: str, can_drive: CanopenSimulatedDrive) -> None:
    plugin = configure_can(rigid, channel, bitrate=10_000)
    schedule, _ = plan_segments(plan, 0.001)
    # Worst-case frames (ISO 11898-1): an 8-byte one is 47 + 64 + 24 stuff bits = 135, the
    # 1-byte heartbeat 47 + 8 + 10 = 65, 50 of them a second at 20 ms: the bus carries
    # (10000 - 50 * 65) / 135 = 50 segment frames a second.
    refused = plugin.prepare_motion(schedule)
    assert not refused.ok
    assert "the 10000 bit/s CAN bus carries 50 segments/s" in refused.message
    assert "the plan needs 1000 (1 ms segments): 950 segments/s short" in refused.message
    # Fast enough a bus, but polling too slow a drive for a 32-slot buffer of 1 ms segments.
    plugin.on_deactivate()
    plugin.on_cleanup()
    slow = configure_can(rigid, channel, sdo_turnaround_s=0.02)
    dry = slow.prepare_motion(schedule)
    assert not dry.ok and "32-slot PVT buffer runs dry" in dry.message
    assert "8 SDO exchanges of 20 ms turnaround per pass" in dry.message
    assert "use segment_ms >= " in dry.message
    assert can_drive.record.executed == [] and not can_drive.moving
    slow.on_deactivate()
    slow.on_cleanup()


@pytest.mark.parametrize(("fault", "expected"), [
    ("fault:60", "drive fault: following error (0x603F = 0x8611"),
    ("drop_sdo_reply:300", "no SDO reply from CANopen node 1"),
    ("stop_heartbeat:300", "no heartbeat from CANopen node 1 for"),
])
def test_each_injected_fault_stops_the_motion_with_a_clear_error(
        rigid: ModelParams, plan: Plan, channel: str, can_drive: CanopenSimulatedDrive,
        fault: str, expected: str) -> None:
    plugin = configure_can(rigid, channel)
    schedule, segments = plan_segments(plan, 0.01)
    kind, _, after = fault.partition(":")
    can_drive.inject(kind, int(after))
    outcome = stream(plugin, schedule, segments)
    assert expected in outcome.error
    assert plugin.emergency_stop(outcome.error).ok  # what the executor does next
    assert wait_still(can_drive)
    assert len(can_drive.record.executed) < len(segments)  # stopped before the end
    assert can_drive.summary()["state"] in ("FAULT", "SWITCH_ON_DISABLED")
    # A drive that still answers is made safe and enabled again, fault reset included.
    assert plugin.on_deactivate() is CallbackReturn.SUCCESS
    if kind != "stop_heartbeat":
        assert plugin.on_activate() is CallbackReturn.SUCCESS, plugin.last_message
        assert can_drive.summary()["state"] == "OPERATION_ENABLED"
    plugin.on_cleanup()


def test_a_stalled_drive_stops_the_stream_and_runs_its_buffer_out(
        rigid: ModelParams, plan: Plan, channel: str, can_drive: CanopenSimulatedDrive) -> None:
    plugin = configure_can(rigid, channel)
    schedule, segments = plan_segments(plan, 0.01)
    can_drive.inject("stall", 300)
    outcome = stream(plugin, schedule, segments)
    assert "no SDO reply from CANopen node 1" in outcome.error or \
        "no heartbeat from CANopen node 1" in outcome.error
    plugin.emergency_stop(outcome.error)
    assert wait_still(can_drive, polls=1000)
    assert len(can_drive.record.executed) < len(segments)
    plugin.on_error()


def test_a_bus_with_no_drive_on_it_fails_configure_clearly(
        rigid: ModelParams, channel: str) -> None:
    plugin = CopleyDrive()
    config = PluginConfig(rigid, "rigid", can_parameters(channel, reply_timeout_s=0.05))
    with pytest.raises(CopleyConfigError, match=f"no CANopen node 1 answers on CAN interface "
                       f"'virtual' channel '{channel}'") as info:
        plugin.on_configure(config)
    assert "within 0.05 s" in str(info.value) and "node id is 1" in str(info.value)


def test_a_drive_at_another_node_id_is_not_found(
        rigid: ModelParams, channel: str, can_drive: CanopenSimulatedDrive) -> None:
    plugin = CopleyDrive()
    config = PluginConfig(rigid, "rigid", can_parameters(channel, node_id=5,
                                                         reply_timeout_s=0.05))
    with pytest.raises(CopleyConfigError, match="no CANopen node 5 answers"):
        plugin.on_configure(config)
    assert can_drive.summary()["commands"] == 0


def test_the_drive_refuses_out_of_order_commands_with_sdo_aborts(
        rigid: ModelParams, channel: str, can_drive: CanopenSimulatedDrive) -> None:
    network = cod.connect_bus("virtual", channel, 1_000_000)
    try:
        node = network.add_node(canopen.RemoteNode(1, cod.object_dictionary(1)))
        # Enable operation straight from SWITCH ON DISABLED skips two transitions.
        with pytest.raises(SdoAbortedError) as refused:
            node.sdo[cod.CONTROLWORD].raw = cod.Control.ENABLE_OPERATION
        assert refused.value.code == 0x08000022
        with pytest.raises(SdoAbortedError) as sub_mode:
            node.sdo[cod.IP_SUB_MODE].raw = 0  # linear: this drive takes PVT only
        assert sub_mode.value.code == 0x06090030
        for word in (cod.Control.SHUTDOWN, cod.Control.SWITCH_ON, cod.Control.ENABLE_OPERATION):
            node.sdo[cod.CONTROLWORD].raw = word
        assert cod.decode_state(node.sdo[cod.STATUSWORD].raw) is cod.State.OPERATION_ENABLED
        # Starting a move in the wrong mode, with an empty buffer, is refused.
        with pytest.raises(SdoAbortedError):
            node.sdo[cod.CONTROLWORD].raw = cod.Control.ENABLE_OPERATION | \
                cod.Control.ENABLE_IP_MOVE
        assert not can_drive.moving
    finally:
        network.disconnect()


def test_a_segment_out_of_sequence_is_a_buffer_error(
        rigid: ModelParams, plan: Plan, channel: str, can_drive: CanopenSimulatedDrive) -> None:
    plugin = configure_can(rigid, channel)
    schedule, segments = plan_segments(plan, 0.01)
    assert plugin.prepare_motion(schedule).ok
    assert plugin.write(segments[:3]).accepted == 3
    # A frame from elsewhere with the wrong sequence number (3 is expected next).
    rogue = cod.CanSegment(6, 10, 0, 0).encode()
    network = cod.connect_bus("virtual", channel, 1_000_000)
    try:
        network.send_message(cod.RPDO1_BASE + 1, rogue)
    finally:
        network.disconnect()
    with pytest.raises(CanLinkError, match="PVT buffer reports sequence error"):
        plugin.buffer_status()
    plugin.on_deactivate()
    plugin.on_cleanup()


def test_the_segment_and_status_formats_round_trip_and_refuse_what_does_not_fit() -> None:
    segment = cod.CanSegment(5, 10, -70_000, 1_234_567)
    data = segment.encode()
    assert len(data) == 8 and data[0] == 5 and data[1] == 10
    assert cod.CanSegment.decode(data) == segment
    with pytest.raises(cod.SegmentFormatError, match="position increment 8388608 does not "
                       "fit"):
        cod.CanSegment(0, 10, 1 << 23, 0).encode()
    with pytest.raises(cod.SegmentFormatError, match="segment time must be 0..255"):
        cod.CanSegment(0, 256, 0, 0).encode()
    status = cod.BufferState(300, 17, cod.BufferFlag.UNDERFLOW, 3)
    raw = status.encode()
    assert raw >> 16 & 0xFF == 17 and raw & 0xFFFF == 300 and raw & (1 << 26)
    assert cod.BufferState.decode(raw) == status
    assert cod.frame_bits(8) == 135 and cod.frame_bits(0) == 47 + 8


def _has_vcan0() -> bool:
    try:
        shown = subprocess.run(["ip", "link", "show", "vcan0"], capture_output=True,
                               text=True, timeout=5)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return shown.returncode == 0


@pytest.mark.skipif(not _has_vcan0(), reason="no vcan0 on this machine (as root: modprobe "
                    "vcan && ip link add vcan0 type vcan && ip link set up vcan0)")
def test_a_jump_over_socketcan_vcan0(rigid: ModelParams, plan: Plan) -> None:
    drive = CanopenSimulatedDrive(rigid, node_id=7, can_interface="socketcan",
                                  can_channel="vcan0", counts_per_m=COUNTS_PER_M,
                                  origin_counts=ORIGIN_COUNTS, start_position_m=plan.z_d[0])
    drive.start()
    try:
        plugin = configure_can(rigid, "vcan0", can_interface="socketcan", node_id=7)
        schedule, segments = plan_segments(plan, 0.01)
        outcome = stream(plugin, schedule, segments)
        assert outcome.error == "" and drive.record.underruns == 0
        assert len(drive.record.executed) == len(segments)
        plugin.on_deactivate()
        plugin.on_cleanup()
    finally:
        drive.close()
