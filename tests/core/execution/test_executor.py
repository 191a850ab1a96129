"""The executor on real plugins: a whole jump, faults, cancel, busy, rejection, dry run."""

from __future__ import annotations

import dataclasses
import re
import threading
from collections.abc import Iterator, Sequence

import pytest

from hardware_support import RaisingDrive, StallingDrive, model, short_plan
from terrain_jump.execution import (
    ExecutionStatus,
    Executor,
    ExecutorBusyError,
    Feedback,
    PlanRejectedError,
)
from terrain_jump.execution.schedule import build_segments
from terrain_jump.execution.streamer import STATE_BATCH
from terrain_jump.hardware.component import HardwareComponent
from terrain_jump.hardware.interface import (
    ActuatorState,
    HardwarePlugin,
    LifecycleState,
    LinkCheck,
    ReadResult,
    ReturnType,
    Segment,
    SegmentSchedule,
    WriteResult,
)
from terrain_jump.hardware.loopback import LoopbackDrive
from terrain_jump.plan import Plan


def component(plugin_class: type[HardwarePlugin] | None = None, *,
              watchdog_timeout_s: float = 0.5, **parameters: object) -> HardwareComponent:
    c = HardwareComponent("loopback" if plugin_class is None else plugin_class.__name__,
                          plugin_class=plugin_class, watchdog_timeout_s=watchdog_timeout_s)
    assert c.configure(model(), "poppy_seeds", parameters).ok
    assert c.activate().ok
    return c


@pytest.fixture
def loopback() -> Iterator[HardwareComponent]:
    c = component()
    yield c
    c.shutdown()


def drive(c: HardwareComponent) -> LoopbackDrive:
    plugin = c.plugin
    assert isinstance(plugin, LoopbackDrive)
    return plugin


def test_a_jump_runs_to_its_end_on_loopback(request: pytest.FixtureRequest) -> None:
    # a 128-slot buffer holds 256 ms: no host hiccup of a loaded test machine drains it
    loopback = component(buffer_depth=128)
    request.addfinalizer(loopback.shutdown)
    plan = short_plan(model(), landing_s=0.5)
    feedback: list[Feedback] = []
    states: list[list[ActuatorState]] = []
    result = Executor(loopback).execute(plan, on_feedback=feedback.append,
                                        on_states=states.append)
    assert result.status is ExecutionStatus.SUCCEEDED and result.success, result.message
    _, expected = build_segments(plan, loopback.segment_timing())
    assert drive(loopback).received == expected  # every point, in order, nothing else
    assert result.segments_sent == result.segments_total == len(expected)
    assert result.missed_segments == 0 and result.late_segments == 0
    assert result.buffer_depth == 128 and 0 < result.min_buffer_fill <= 128
    assert result.max_lateness_s >= result.lateness_p99_s >= result.lateness_p50_s >= 0.0
    # feedback: progress never goes back, ends at 1
    progress = [f.progress for f in feedback]
    assert progress == sorted(progress) and progress[-1] == 1.0
    assert sum(len(b) for b in states) == len(feedback)  # one state per pass, all handed on
    # the motion's first state goes on at once (it names the plan on /actuator_state), the
    # rest in batches
    assert len(states[0]) == 1 and len(states) >= 2
    assert all(len(b) <= STATE_BATCH for b in states)
    end = loopback.read().state
    assert end is not None and not end.in_motion
    assert end.position_m == pytest.approx(expected[-1].position_m)


def test_as_fast_as_possible_nothing_is_late(request: pytest.FixtureRequest) -> None:
    c = component(realtime=False)
    request.addfinalizer(c.shutdown)
    result = Executor(c).execute(short_plan(model(), landing_s=1.0))
    assert result.success and result.late_segments == 0 and result.underruns == 0
    assert result.segments_sent == result.segments_total


def test_a_drive_left_dry_counts_late_segments(loopback: HardwareComponent) -> None:
    """A poll period far beyond the buffer's lead time: the drive runs dry between passes."""
    from terrain_jump.execution.streamer import Streamer

    plan = short_plan(model())
    schedule, segments = build_segments(plan, loopback.segment_timing())
    result = Streamer(loopback, poll_period_s=0.1).stream(schedule, segments)
    assert result.success and result.underruns >= 1
    assert result.late_segments >= 1 and result.min_buffer_fill == 0


def test_a_plugin_raising_in_write_stops_the_jump(request: pytest.FixtureRequest) -> None:
    c = component(RaisingDrive)
    request.addfinalizer(c.shutdown)
    executor = Executor(c)
    result = executor.execute(short_plan(model()))
    assert result.status is ExecutionStatus.PLUGIN_ERROR
    assert "serial port vanished" in result.message and "RuntimeError" in result.message
    assert RaisingDrive.fail_after <= result.segments_sent < result.segments_total
    assert result.missed_segments == result.segments_total - result.segments_sent
    assert c.stats()["emergency_stop"].count == 1
    # safe: re-armed, nothing moving, and the executor serves the next jump
    assert c.state is LifecycleState.ACTIVE
    state = c.read().state
    assert state is not None and not state.in_motion
    drive(c).fail_after = 10**6  # type: ignore[attr-defined]
    assert executor.execute(short_plan(model())).success


def test_a_stalled_plugin_is_stopped_by_the_watchdog(request: pytest.FixtureRequest) -> None:
    # 0.5 s: far beyond any call of a loaded machine, so only the stalled write trips it
    c = component(StallingDrive, watchdog_timeout_s=0.5)
    request.addfinalizer(c.shutdown)
    executor = Executor(c)
    result = executor.execute(short_plan(model()))
    assert result.status is ExecutionStatus.WATCHDOG
    assert "watchdog" in result.message and "write" in result.message
    # the message names the loop's slowest call: the stalled write, held until the stop
    slowest = re.search(r"\[slowest plugin call: write (\d+) ms at t = \d+\.\d{3} s; host "
                        r"loop up to \d+ ms late\]", result.message)
    assert slowest is not None and int(slowest.group(1)) >= 400, result.message
    assert c.stats()["emergency_stop"].count >= 1 and result.missed_segments > 0
    assert c.state is LifecycleState.ACTIVE and not c.stalled
    plugin = c.plugin
    assert isinstance(plugin, StallingDrive) and plugin.stalled_writes == 1
    plugin.stall_after = 10**6
    assert executor.execute(short_plan(model())).success


class HangingDrive(StallingDrive):
    """A write that ignores the emergency stop and returns only after stall_s."""

    stall_s = 4.0

    def emergency_stop(self, reason: str):  # type: ignore[no-untyped-def]
        return LoopbackDrive.emergency_stop(self, reason)


def test_a_call_that_never_returns_still_ends_the_jump(request: pytest.FixtureRequest) -> None:
    c = component(HangingDrive, watchdog_timeout_s=0.25)  # gives up 1 s after the stop
    request.addfinalizer(c.shutdown)
    result = Executor(c).execute(short_plan(model()))
    assert result.status is ExecutionStatus.WATCHDOG
    assert "still not returned" in result.message


def test_cancel_mid_jump_ends_in_a_safe_state(loopback: HardwareComponent) -> None:
    cancel = threading.Event()

    def on_feedback(f: Feedback) -> None:
        if f.progress > 0.3:
            cancel.set()

    executor = Executor(loopback)
    result = executor.execute(short_plan(model(), landing_s=0.5), cancel=cancel,
                              on_feedback=on_feedback)
    assert result.status is ExecutionStatus.CANCELED and "cancel" in result.message
    assert "slowest plugin call" not in result.message  # a cancel is no fault to explain
    assert 0 < result.segments_sent < result.segments_total and result.missed_segments > 0
    state = loopback.read().state
    assert state is not None and not state.in_motion
    assert loopback.state is LifecycleState.ACTIVE
    assert executor.execute(short_plan(model())).success


def test_a_second_jump_while_one_runs_is_refused(loopback: HardwareComponent) -> None:
    executor = Executor(loopback)
    cancel = threading.Event()
    started = threading.Event()
    results = []
    first = threading.Thread(target=lambda: results.append(executor.execute(
        short_plan(model(), landing_s=5.0), cancel=cancel,
        on_feedback=lambda f: started.set())))
    first.start()
    assert started.wait(10.0)
    with pytest.raises(ExecutorBusyError, match="one jump at a time"):
        executor.execute(short_plan(model(), plan_id="second"))
    cancel.set()
    first.join(10.0)
    assert results[0].status is ExecutionStatus.CANCELED
    assert not executor.busy


def bad_plans() -> list[tuple[str, Plan, str]]:
    params = model()
    nan = short_plan(params)
    nan.zdot_d[3] = float("nan")
    far = short_plan(params, amplitude_m=0.05)
    other = short_plan(params.scaled({"drive.peak_current_a": 0.9}))
    return [("nan", nan, "zdot_d[3]"), ("stroke", far, "stroke limit"),
            ("parameters", other, "drive.peak_current_a")]


@pytest.mark.parametrize("case", bad_plans(), ids=lambda c: c[0])
def test_a_bad_plan_is_refused_before_anything_is_written(
        loopback: HardwareComponent, case: tuple[str, Plan, str]) -> None:
    _, plan, reason = case
    for dry_run in (False, True):
        with pytest.raises(PlanRejectedError, match=re.escape(reason)):
            Executor(loopback).execute(plan, dry_run=dry_run)
    assert drive(loopback).received == []
    assert not {"prepare_motion", "write", "start_motion"} & set(loopback.stats())


def test_a_link_the_plugin_refuses_rejects_the_plan(request: pytest.FixtureRequest) -> None:
    class SlowLink(LoopbackDrive):
        def check_link(self, schedule: SegmentSchedule) -> LinkCheck:
            return LinkCheck(ok=False, message="9600 baud carries 28 segments/s")

    c = component(SlowLink)
    request.addfinalizer(c.shutdown)
    with pytest.raises(PlanRejectedError, match="28 segments/s"):
        Executor(c).execute(short_plan(model()))
    assert drive(c).received == []


def test_dry_run_checks_everything_and_writes_nothing(loopback: HardwareComponent) -> None:
    result = Executor(loopback).execute(short_plan(model()), dry_run=True)
    assert result.status is ExecutionStatus.DRY_RUN and "passes every check" in result.message
    assert result.segments_sent == 0 and result.segments_total == 76
    assert drive(loopback).received == []
    assert "check_link" in loopback.stats() and "write" not in loopback.stats()


def test_an_inactive_component_moves_nothing(loopback: HardwareComponent) -> None:
    assert loopback.deactivate().ok
    result = Executor(loopback).execute(short_plan(model()))
    assert result.status is ExecutionStatus.NOT_READY and drive(loopback).received == []


def test_a_drive_asking_to_be_deactivated_stops_the_jump(request: pytest.FixtureRequest) -> None:
    class Faulting(LoopbackDrive):
        def write(self, segments: Sequence[Segment]) -> WriteResult:
            if len(self.received) >= 40:
                return WriteResult(ReturnType.DEACTIVATE, "drive fault: following error")
            return super().write(segments)

    c = component(Faulting)
    request.addfinalizer(c.shutdown)
    result = Executor(c).execute(short_plan(model()))
    assert result.status is ExecutionStatus.PLUGIN_ERROR
    assert "deactivate" in result.message and "following error" in result.message
    state = c.read().state
    assert state is not None and not state.in_motion


def test_a_fault_the_drive_reports_stops_the_jump(request: pytest.FixtureRequest) -> None:
    class Latching(LoopbackDrive):
        def read(self) -> ReadResult:
            result = super().read()
            if len(self.received) >= 40 and result.state is not None:
                return ReadResult(ReturnType.OK, state=dataclasses.replace(
                    result.state, fault="following error"))
            return result

    c = component(Latching)
    request.addfinalizer(c.shutdown)
    result = Executor(c).execute(short_plan(model()))
    assert result.status is ExecutionStatus.PLUGIN_ERROR
    assert "reports a fault: following error" in result.message
    assert result.missed_segments > 0
