"""The streaming loop: keep the drive's segment buffer ahead of the motion.

The drive interpolates buffered PVT points at its own servo rate, so the host
only has to keep points in its buffer: pre-fill it, start the motion, then on
every pass read the buffer's free slots and send that many of the next points.
Points are precomputed from the plan by time (:mod:`.schedule`); which point goes
next is the count the drive took, never a count of host ticks. The loop sleeps
until a deadline on the monotonic clock, a fraction of the buffer's lead time
(depth x segment duration) apart, and records how late it woke (host lateness).

A point is *late* when it reached the drive after the drive needed it: the drive
had executed every point it held (its fill was 0) and reported an underrun, and
every point sent while it stays dry counts. This uses the drive's own buffer
figures, so a drive consuming in real time and one running as fast as points
arrive (which waits, and never underruns) are judged alike. A point is *missed*
when it was never delivered (the motion stopped first).

Any status but OK from the plugin (ERROR, or DEACTIVATE: the drive asks to be
deactivated), a stalled call (the component's watchdog) or the cancel event ends the
loop with an emergency stop. The message of a stream that ends early also names the
slowest plugin call of its loop and how late the host woke at worst: a slow drive or
link shows as a slow call, a starved host as lateness with quick calls.

A drive that consumes points as fast as they arrive holds none: its minimum fill is
0 and the loop does not wait between passes while the drive keeps up.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import TypeVar

import numpy as np

from terrain_jump.execution.outcome import ExecutionStatus, Feedback, StreamResult
from terrain_jump.hardware.component import HardwareComponent, PluginCallError
from terrain_jump.hardware.interface import ActuatorState, BufferStatus, Segment, SegmentSchedule

FeedbackCallback = Callable[[Feedback], None]
StatesCallback = Callable[[list[ActuatorState]], None]
_T = TypeVar("_T")

# The loop wakes this many times per buffer lead time: a full 32 x 2 ms buffer (64 ms)
# is topped up every 8 ms, so the host may wake ~50 ms late before the drive runs dry.
POLLS_PER_LEAD_TIME = 8
MIN_POLL_PERIOD_S = 0.001
MAX_POLL_PERIOD_S = 0.020
# States are handed on in batches of this many (recording, not control); the motion's
# first state goes at once: it names the plan for whoever reads /actuator_state (a rig
# simulator's camera waits for it to label its frames; half a second of states first
# left the camera's first second unlabelled on a loaded machine).
STATE_BATCH = 25
# After the last point is sent, the drive must report the end within its buffered time
# plus this much.
END_GRACE_S = 2.0


def poll_period(depth: int, segment_duration_s: float) -> float:
    """Seconds between the loop's passes for a buffer of ``depth`` segments."""
    lead_s = depth * segment_duration_s
    return min(max(lead_s / POLLS_PER_LEAD_TIME, MIN_POLL_PERIOD_S), MAX_POLL_PERIOD_S)


class _Run:
    """One stream's counters."""

    def __init__(self, segments: Sequence[Segment]) -> None:
        self.segments = segments
        self.sent = 0
        self.late = 0
        self.min_fill: int | None = None
        self.depth = 0
        self.underruns = 0
        self.dry = False
        self.lateness: list[float] = []
        self.states: list[ActuatorState] = []
        self.first_state_handed_on = False
        self.motion_start = 0.0
        self.last_accepted = 0
        self.slowest_call = ""  # the loop's slowest plugin call: name, duration, when
        self.slowest_s = 0.0
        self.slowest_at_s = 0.0


class Streamer:
    """Streams one jump's segments through a component (see the module docstring)."""

    def __init__(self, component: HardwareComponent, *,
                 on_feedback: FeedbackCallback | None = None,
                 on_states: StatesCallback | None = None,
                 cancel: threading.Event | None = None,
                 poll_period_s: float | None = None) -> None:
        self.component = component
        self.on_feedback = on_feedback
        self.on_states = on_states
        self.cancel = cancel or threading.Event()
        self.poll_period_s = poll_period_s

    # --- the loop --------------------------------------------------------------------

    def stream(self, schedule: SegmentSchedule, segments: Sequence[Segment], *,
               plan_id: str = "") -> StreamResult:
        """Run the jump to its end, or to the first fault, cancel or stall."""
        run = _Run(segments)
        c = self.component
        result = c.prepare_motion(schedule)
        if not result.ok:
            return self._stop(run, ExecutionStatus.PLUGIN_ERROR,
                              f"prepare_motion failed: {result.message}", schedule, plan_id)
        try:
            status = c.buffer_status()
            run.depth = status.depth
            error = self._send(run, status)
            if error:
                return self._stop(run, *error, schedule, plan_id)
            if run.sent == 0:
                return self._stop(run, ExecutionStatus.PLUGIN_ERROR,
                                  "the drive took no segment before the start", schedule,
                                  plan_id)
            result = c.start_motion()
            run.motion_start = time.monotonic()
            if not result.ok:
                return self._stop(run, ExecutionStatus.PLUGIN_ERROR,
                                  f"start_motion failed: {result.message}", schedule, plan_id)
            return self._loop(run, schedule, plan_id)
        except PluginCallError as exc:
            return self._stop(run, *self._fault(str(exc)), schedule, plan_id)

    def _loop(self, run: _Run, schedule: SegmentSchedule, plan_id: str) -> StreamResult:
        c = self.component
        total = len(run.segments)
        period = self.poll_period_s or poll_period(run.depth, schedule.segment_duration_s)
        deadline = run.motion_start + period
        ended = False
        end_by = math.inf
        while True:
            if self.cancel.is_set():
                return self._stop(run, ExecutionStatus.CANCELED, "canceled mid-jump",
                                  schedule, plan_id)
            if c.stalled:
                return self._stop(run, *self._fault(""), schedule, plan_id)
            status = self._timed(run, "buffer_status", c.buffer_status)
            if run.sent < total:
                run.min_fill = status.fill if run.min_fill is None else min(run.min_fill,
                                                                            status.fill)
            error = self._send(run, status)
            if error:
                return self._stop(run, *error, schedule, plan_id)
            if run.sent == total and not ended:
                result = self._timed(run, "end_motion", c.end_motion)
                if not result.ok:
                    return self._stop(run, ExecutionStatus.PLUGIN_ERROR,
                                      f"end_motion failed: {result.message}", schedule, plan_id)
                ended = True
                # the drive holds at most a buffer's worth of points from now on
                end_by = time.monotonic() + run.depth * schedule.segment_duration_s + END_GRACE_S
            # a second status only when something changed since the first (a serial
            # drive pays a round trip per query)
            after = (self._timed(run, "buffer_status", c.buffer_status)
                     if run.last_accepted or ended else status)
            problem = self._observe(run, after, total)
            if problem:
                return self._stop(run, *self._fault(problem), schedule, plan_id)
            if ended and after.motion_done:
                return self._finish(run, after, schedule, plan_id)
            if time.monotonic() > end_by:
                return self._stop(run, ExecutionStatus.DRIVE_TIMEOUT,
                                  f"the drive did not report the end of its motion within "
                                  f"{END_GRACE_S:g} s of its last buffered segment", schedule,
                                  plan_id)
            if (run.sent < total and run.last_accepted > 0 and after.free_slots > 0
                    and after.executed >= run.sent):
                continue  # the drive took everything at once (as fast as possible): no wait
            now = time.monotonic()
            if deadline > now:
                time.sleep(deadline - now)
            woke = time.monotonic()
            run.lateness.append(max(woke - deadline, 0.0))
            # next deadline on the fixed grid; passes missed while late are skipped
            deadline += period * max(1, math.ceil((woke - deadline) / period))

    def _send(self, run: _Run, status: BufferStatus) -> tuple[ExecutionStatus, str] | None:
        """Top the buffer up from its free slots; late points counted; an error or None."""
        if status.underruns > run.underruns:
            run.dry = True
        if status.fill > 0:
            run.dry = False
        run.underruns = status.underruns
        free = status.free_slots
        run.last_accepted = 0
        if run.sent >= len(run.segments) or free <= 0:
            return None
        batch = run.segments[run.sent:run.sent + free]
        result = self._timed(run, "write", lambda: self.component.write(batch))
        if not result.ok:  # ERROR, or DEACTIVATE: the drive asks to stop
            return self._fault(f"write failed ({result.status.value}): {result.message}")
        if run.dry and run.motion_start:
            run.late += result.accepted
        run.sent += result.accepted
        run.last_accepted = result.accepted
        return None

    def _observe(self, run: _Run, status: BufferStatus, total: int) -> str:
        """Read the drive's state; hand on states and feedback. Why the read failed, or ""."""
        read = self._timed(run, "read", self.component.read)
        if not read.ok:
            return f"read failed ({read.status.value}): {read.message}"
        if read.state is None:
            return ""
        state = read.state
        if state.fault:  # a latched drive fault (an underrun on a Copley drive, say)
            return f"the drive reports a fault: {state.fault}"
        run.states.append(state)
        if self.on_states is not None and (len(run.states) >= STATE_BATCH
                                           or not run.first_state_handed_on):
            run.first_state_handed_on = True
            self.on_states(run.states)
            run.states = []
        if self.on_feedback is not None:
            self.on_feedback(Feedback(
                progress=min(status.executed / total, 1.0) if total else 1.0,
                elapsed_s=time.monotonic() - run.motion_start,
                commanded_position_m=state.commanded_position_m,
                measured_position_m=state.position_m, segments_sent=run.sent))
        return ""

    @staticmethod
    def _timed(run: _Run, name: str, call: Callable[[], _T]) -> _T:
        """``call()``, remembered in ``run`` when it is the slowest plugin call so far."""
        start = time.monotonic()
        try:
            return call()
        finally:
            took = time.monotonic() - start
            if run.motion_start and took > run.slowest_s:  # the loop's, not the pre-fill's
                run.slowest_call, run.slowest_s = name, took
                run.slowest_at_s = start - run.motion_start if run.motion_start else 0.0

    def _fault(self, message: str) -> tuple[ExecutionStatus, str]:
        """A stalled component is the watchdog's doing; anything else a plugin error."""
        if self.component.stalled:
            return ExecutionStatus.WATCHDOG, self.component.stall_message
        return ExecutionStatus.PLUGIN_ERROR, message

    # --- endings ---------------------------------------------------------------------

    def _flush(self, run: _Run) -> None:
        if self.on_states is not None and run.states:
            self.on_states(run.states)
            run.states = []

    def _result(self, run: _Run, status: ExecutionStatus, message: str,
                schedule: SegmentSchedule, plan_id: str) -> StreamResult:
        lateness = np.asarray(run.lateness or [0.0])
        return StreamResult(
            status=status, message=message, plan_id=plan_id, segments_total=len(run.segments),
            segments_sent=run.sent, late_segments=run.late,
            missed_segments=len(run.segments) - run.sent,
            min_buffer_fill=run.min_fill if run.min_fill is not None else 0,
            buffer_depth=run.depth, underruns=run.underruns,
            max_lateness_s=float(lateness.max()),
            lateness_p50_s=float(np.percentile(lateness, 50)),
            lateness_p99_s=float(np.percentile(lateness, 99)),
            duration_s=time.monotonic() - run.motion_start if run.motion_start else 0.0,
            segment_duration_s=schedule.segment_duration_s)

    def _finish(self, run: _Run, status: BufferStatus, schedule: SegmentSchedule,
                plan_id: str) -> StreamResult:
        run.underruns = status.underruns
        self._flush(run)
        late = f", {run.late} late" if run.late else ""
        return self._result(run, ExecutionStatus.SUCCEEDED,
                            f"jump done: {run.sent} segments of "
                            f"{schedule.segment_duration_s * 1e3:g} ms sent{late}",
                            schedule, plan_id)

    def _stop(self, run: _Run, status: ExecutionStatus, message: str,
              schedule: SegmentSchedule, plan_id: str) -> StreamResult:
        """Emergency stop, then the result (the executor brings the drive to a safe state)."""
        stop = self.component.emergency_stop(f"{status.value}: {message}")
        if not stop.ok:
            message += f"; the emergency stop reported: {stop.message}"
        if status is not ExecutionStatus.CANCELED and run.slowest_call:
            late_s = max(run.lateness, default=0.0)
            message += (f" [slowest plugin call: {run.slowest_call} {run.slowest_s * 1e3:.0f} ms "
                        f"at t = {run.slowest_at_s:.3f} s; host loop up to "
                        f"{late_s * 1e3:.0f} ms late]")
        self._flush(run)
        return self._result(run, status, message, schedule, plan_id)
