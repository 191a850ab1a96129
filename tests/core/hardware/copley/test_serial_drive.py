"""The real ``copley`` plugin against the simulated drive over a pseudo-terminal.

The drive paces its bytes at the baud rate, so what the link budget says is what
happens. The executed points are compared with the plan's z_d converted by hand
(counts relative to the drive's position at the start), the drive's own count of
underruns shows the buffer never ran dry, and each injected fault must stop the
motion with a message saying what happened.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import pytest
import serial

from copley_support import (
    COUNTS_PER_M,
    ORIGIN_COUNTS,
    DriveProcess,
    configure,
    parameters,
    plan_segments,
    stream,
)
from terrain_jump.hardware.copley import CopleyConfigError, CopleyDrive, SimulatedCopleyDrive
from terrain_jump.hardware.copley import protocol as p
from terrain_jump.hardware.interface import CallbackReturn, PluginConfig
from terrain_jump.params import ModelParams
from terrain_jump.plan import Plan

SEGMENT_S = 0.010  # 32 slots x 10 ms: 320 ms of lead for a loaded host


def test_a_planned_jump_executes_to_the_count_and_never_runs_dry(
        rigid: ModelParams, plan: Plan, drive_process: Callable[..., DriveProcess]) -> None:
    drive = drive_process(baud=9600)
    plugin = configure(rigid, drive.port, baud=115200)
    # Switched from the power-on 9600 with r0x90 (the status file is rewritten every 50 ms:
    # polled, bounded by a count).
    for _ in range(100):
        if drive.status()["baud"] == 115200:
            break
        time.sleep(0.02)
    assert drive.status()["baud"] == 115200
    schedule, segments = plan_segments(plan, SEGMENT_S)
    check = plugin.check_link(schedule)
    assert check.ok, check.message
    outcome = stream(plugin, schedule, segments)
    assert outcome.error == ""
    assert outcome.sent == len(segments) and outcome.underruns == 0
    assert plugin.on_deactivate() is CallbackReturn.SUCCESS
    assert plugin.on_cleanup() is CallbackReturn.SUCCESS
    record = drive.close()
    assert record["baud"] == p.POWER_ON_BAUD  # left where a power cycle would leave it
    assert record["underruns"] == 0 and record["errors_sent"] == []
    # Every point executed, in order, at k T, at the start position plus the plan's z_d
    # (relative to z_d(0)) in counts: the quantisation is the only difference.
    assert len(record["points"]) == len(segments)
    z0 = segments[0].position_m
    for (t, _, position, velocity), segment in zip(record["points"], segments, strict=True):
        exact = ORIGIN_COUNTS + (segment.position_m - z0) * COUNTS_PER_M
        assert abs(position - exact) <= 0.5
        assert abs(velocity - segment.velocity_m_per_s * COUNTS_PER_M * 10) <= 0.5
        assert t == pytest.approx(segment.time_s, abs=1e-9)
    assert record["points"][-1][1] == 0  # the last point (T = 0) ends the move
    # The buffer stayed ahead while points were still coming (the link check predicted it).
    assert min(record["fills"][: len(segments) - 32]) >= 1
    assert check.predicted_min_fill is not None and check.predicted_min_fill >= 1
    # The rig jumped: the plant driven by the executed command rose about as planned.
    assert record["hop_height_m"] == pytest.approx(plan.predicted_apex_height_m, abs=2e-3)


def test_a_plan_the_link_cannot_feed_is_refused_before_any_motion(
        rigid: ModelParams, plan: Plan, drive: SimulatedCopleyDrive) -> None:
    plugin = configure(rigid, drive.port, baud=9600)
    schedule, segments = plan_segments(plan, 0.001)
    check = plugin.check_link(schedule)
    assert not check.ok
    assert check.message.startswith("9600 baud carries ")
    assert "the plan needs 1000 (1 ms segments)" in check.message
    assert "use segment_ms >= " in check.message
    outcome = stream(plugin, schedule, segments)
    assert outcome.error == check.message
    assert outcome.sent == 0 and drive.record.executed == [] and not drive.moving
    plugin.on_deactivate()
    plugin.on_cleanup()


@pytest.mark.parametrize(("fault", "expected"), [
    ("fault:60", "drive fault: following error (r0xa4 = 0x200)"),
    ("drop_reply:160", "no reply from the drive on"),
    ("garble_reply:160", "garbled reply to"),
    ("stall:160", "no reply from the drive on"),
])
def test_each_injected_fault_stops_the_motion_with_a_clear_error(
        rigid: ModelParams, plan: Plan, drive_process: Callable[..., DriveProcess], fault: str,
        expected: str) -> None:
    # Mid-jump: after 60 points taken (0.6 s), or 160 replies (about 110 into the motion).
    drive = drive_process(inject=[fault])
    # A generous reply timeout: a loaded machine delays the drive process by tens of ms,
    # which must not pass for the fault under test.
    plugin = configure(rigid, drive.port, baud=115200, reply_timeout_s=0.5)
    schedule, segments = plan_segments(plan, SEGMENT_S)
    outcome = stream(plugin, schedule, segments)
    assert expected in outcome.error
    assert 0 < outcome.sent < len(segments)
    stopped = plugin.emergency_stop(outcome.error)
    assert drive.wait_until_still()  # aborted, faulted, or (stalled link) drained and held
    deactivated = plugin.on_deactivate()
    if fault.startswith("stall"):  # the drive no longer answers: the component's on_error
        assert deactivated is CallbackReturn.ERROR
        assert "could not disable the drive: no reply" in plugin.last_message
        assert plugin.on_error() is CallbackReturn.SUCCESS
    else:
        assert stopped.ok, stopped.message
        assert deactivated is CallbackReturn.SUCCESS
        assert plugin.on_cleanup() is CallbackReturn.SUCCESS
    assert len(drive.close()["points"]) < len(segments)


def test_a_start_while_moving_and_segments_outside_pvt_mode_get_copleys_codes(
        drive: SimulatedCopleyDrive) -> None:
    with serial.Serial(drive.port, 9600, timeout=1.0) as port:
        def ask(line: bytes) -> bytes:
            port.write(line)
            return bytes(port.read_until(b"\r"))

        assert ask(p.segment_command(5, 0, 0)) == b"e 25\r"  # not in PVT mode
        assert ask(b"s r0xzz 1\r") == b"e 33\r"
        assert ask(b"g r0x999\r") == b"e 9\r"
        for line in (p.set_command(p.Register.DESIRED_STATE, 21),
                     p.set_command(p.Register.TRAJECTORY_MODE, p.PVT_MODE),
                     p.segment_command(255, ORIGIN_COUNTS, 0),
                     p.segment_command(0, ORIGIN_COUNTS + 10, 0)):
            assert ask(line) == b"ok\r"
        assert ask(p.trajectory_command(1)) == b"ok\r"
        assert ask(p.trajectory_command(1)) == b"e 18\r"  # start while moving
        assert ask(p.get_command(p.Register.EVENT_STATUS)).startswith(b"v ")
        assert ask(p.trajectory_command(0)) == b"ok\r"


def test_a_port_that_does_not_exist_fails_configure_clearly(rigid: ModelParams) -> None:
    plugin = CopleyDrive()
    config = PluginConfig(rigid, "rigid",
                          parameters("/dev/does-not-exist-copley"))
    with pytest.raises(CopleyConfigError) as info:
        plugin.on_configure(config)
    assert str(info.value).startswith("cannot open serial port /dev/does-not-exist-copley")
    assert "No such file or directory" in str(info.value)


def test_a_busy_port_fails_configure_clearly(rigid: ModelParams,
                                             drive: SimulatedCopleyDrive) -> None:
    with serial.Serial(drive.port, 9600, exclusive=True):
        plugin = CopleyDrive()
        config = PluginConfig(rigid, "rigid", parameters(drive.port))
        with pytest.raises(CopleyConfigError, match=f"^serial port {drive.port} is busy"):
            plugin.on_configure(config)


def test_a_port_with_no_drive_behind_it_fails_configure(rigid: ModelParams) -> None:
    import os
    import tty

    master, slave = os.openpty()  # a serial line nobody answers on
    try:
        tty.setraw(slave)
        plugin = CopleyDrive()
        config = PluginConfig(rigid, "rigid", parameters(os.ttyname(slave),
                                                         reply_timeout_s=0.05))
        with pytest.raises(CopleyConfigError,
                           match="does not answer as a Copley drive: no reply"):
            plugin.on_configure(config)
    finally:
        os.close(master)
        os.close(slave)


def test_a_drive_left_at_the_fast_rate_is_found_there(rigid: ModelParams,
                                                      drive: SimulatedCopleyDrive) -> None:
    first = configure(rigid, drive.port, baud=115200)
    assert first.on_error() is CallbackReturn.SUCCESS  # closes without switching back
    assert drive.baud == 115200
    second = configure(rigid, drive.port, baud=115200)  # 9600 gets no answer: tries 115200
    assert second.read().ok
    assert second.on_cleanup() is CallbackReturn.SUCCESS
    assert drive.baud == p.POWER_ON_BAUD


def test_a_host_at_another_rate_gets_no_answer(drive: SimulatedCopleyDrive) -> None:
    with serial.Serial(drive.port, 115200, timeout=0.3) as port:  # the drive is at 9600
        port.write(p.get_command(p.Register.EVENT_STATUS))
        assert port.read_until(b"\r") == b""
        port.baudrate = 9600
        port.write(p.get_command(p.Register.EVENT_STATUS))
        assert port.read_until(b"\r").startswith(b"v ")


def test_a_buffer_left_to_run_dry_is_an_underrun_and_a_clear_error(
        rigid: ModelParams, plan: Plan, drive: SimulatedCopleyDrive) -> None:
    plugin = configure(rigid, drive.port, baud=115200)
    schedule, segments = plan_segments(plan, SEGMENT_S)
    assert plugin.prepare_motion(schedule).ok
    assert plugin.write(segments[:3]).accepted == 3  # 2 segments (20 ms) of motion
    assert plugin.start_motion().ok
    for _ in range(200):  # bounded wait until the drive has stopped (it runs dry)
        if not drive.moving:
            break
        time.sleep(0.01)
    assert drive.record.underruns == 1
    status = plugin.buffer_status()
    assert status.underruns == 1 and not status.motion_done
    written = plugin.write(segments[3:])
    assert not written.ok and written.accepted == 0
    counts = ORIGIN_COUNTS + round((segments[3].position_m - segments[0].position_m)
                                   * COUNTS_PER_M)
    velocity = round(segments[3].velocity_m_per_s * COUNTS_PER_M * 10)
    assert written.message == (f"point 3: the drive refused 's r0x115 10 {counts} {velocity}': "
                               "error 23 (trajectory buffer underflow)")
    assert plugin.on_deactivate() is CallbackReturn.SUCCESS
