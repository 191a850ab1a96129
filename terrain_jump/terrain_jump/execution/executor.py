"""The executor: check a plan, then stream it through a hardware component (ROS-free).

``Executor(component).execute(plan)`` refuses a plan before anything is written
(:class:`PlanRejectedError`, from :mod:`.checks`), runs one jump at a time
(:class:`ExecutorBusyError` for a second one), streams the whole command with
:class:`~.streamer.Streamer` in a worker thread, and after any stop (cancel,
plugin error, watchdog) brings the drive to a safe state: deactivated (motion
stopped, drive disabled) and, unless told otherwise, activated again so the
next jump starts clean. The ``executor_node`` package is its ROS face.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, replace

from terrain_jump.execution.checks import DEFAULT_MAX_SPEED_M_PER_S, check_plan
from terrain_jump.execution.outcome import (
    ExecutionStatus,
    ExecutorBusyError,
    PlanRejectedError,
    StreamResult,
)
from terrain_jump.execution.schedule import build_segments
from terrain_jump.execution.streamer import FeedbackCallback, StatesCallback, Streamer
from terrain_jump.hardware.component import HardwareComponent, PluginCallError
from terrain_jump.hardware.interface import LifecycleState, LinkCheck, Segment, SegmentSchedule
from terrain_jump.plan import Plan

# Once the watchdog has stopped a stalled call, how long the executor waits for that call
# to come back (in watchdog timeouts) before it reports the jump ended without it.
STALL_GRACE_TIMEOUTS = 4.0


@dataclass(frozen=True)
class PreparedJump:
    """A plan that passed every check, sampled into the segments the drive will get."""

    plan: Plan
    schedule: SegmentSchedule
    segments: list[Segment]
    link: LinkCheck | None


class Executor:
    """Runs jumps on one hardware component, one at a time (see the module docstring)."""

    def __init__(self, component: HardwareComponent, *, rearm_after_stop: bool = True,
                 max_speed_m_per_s: float = DEFAULT_MAX_SPEED_M_PER_S) -> None:
        self.component = component
        self.rearm_after_stop = rearm_after_stop
        self.max_speed_m_per_s = max_speed_m_per_s
        self._running = threading.Lock()
        self._current_plan = ""

    @property
    def busy(self) -> bool:
        """True while a jump runs."""
        return self._running.locked()

    def prepare(self, plan: Plan, *, segment_duration_s: float | None = None,
                terrain_override: bool = False,
                parameters_override: bool = False) -> PreparedJump:
        """Run every check on ``plan`` and sample it; :class:`PlanRejectedError` if one fails.

        Writes nothing to the drive. Needs the component configured (INACTIVE or ACTIVE).
        """
        component = self.component
        config = component.config
        if config is None or component.state not in (LifecycleState.INACTIVE,
                                                     LifecycleState.ACTIVE):
            raise PlanRejectedError(
                f"plan {plan.id!r} cannot be checked: the {component.plugin_name} component is "
                f"{component.state.value} (it must be configured)")
        try:
            timing = component.segment_timing()
        except PluginCallError as exc:
            raise PlanRejectedError(f"plan {plan.id!r} cannot be checked: {exc}") from None
        # The samples first: NaN or disordered times would fail the sampling less clearly.
        check_plan(plan, model=config.model, terrain=config.terrain,
                   terrain_override=terrain_override, parameters_override=parameters_override,
                   max_speed_m_per_s=self.max_speed_m_per_s)
        schedule, segments = build_segments(plan, timing, segment_duration_s=segment_duration_s)
        link = check_plan(plan, model=config.model, terrain=config.terrain, segments=segments,
                          schedule=schedule, link=component.check_link,
                          terrain_override=terrain_override,
                          parameters_override=parameters_override,
                          max_speed_m_per_s=self.max_speed_m_per_s)
        return PreparedJump(plan, schedule, segments, link)

    def execute(self, plan: Plan, *, dry_run: bool = False,
                cancel: threading.Event | None = None,
                on_feedback: FeedbackCallback | None = None,
                on_states: StatesCallback | None = None,
                terrain_override: bool = False, parameters_override: bool = False,
                segment_duration_s: float | None = None) -> StreamResult:
        """Check ``plan`` and run it (or, with ``dry_run``, only check it).

        Raises :class:`ExecutorBusyError` while another jump runs and
        :class:`PlanRejectedError` (nothing written) when a check fails. The callbacks run
        on the streaming thread: ``on_feedback`` once per pass, ``on_states`` with batches
        of :class:`~terrain_jump.hardware.interface.ActuatorState`.
        """
        if not self._running.acquire(blocking=False):
            raise ExecutorBusyError(
                f"a jump (plan {self._current_plan!r}) is running: one jump at a time")
        try:
            self._current_plan = plan.id
            prepared = self.prepare(plan, segment_duration_s=segment_duration_s,
                                    terrain_override=terrain_override,
                                    parameters_override=parameters_override)
            if dry_run:
                return self._dry_run(prepared)
            if self.component.state is not LifecycleState.ACTIVE:
                return StreamResult(ExecutionStatus.NOT_READY,
                                    f"the {self.component.plugin_name} component is "
                                    f"{self.component.state.value}, not active: nothing moved",
                                    plan_id=plan.id)
            streamer = Streamer(self.component, on_feedback=on_feedback, on_states=on_states,
                                cancel=cancel)
            result = self._run(streamer, prepared)
            if result.status is not ExecutionStatus.SUCCEEDED:
                result = self._make_safe(result)
            return result
        finally:
            self._current_plan = ""
            self._running.release()

    def _dry_run(self, prepared: PreparedJump) -> StreamResult:
        s = prepared.schedule
        link = prepared.link
        budget = "" if link is None or not link.required_segments_per_s else (
            f"; link at {link.utilisation:.0%} of its budget" if link.utilisation else "")
        return StreamResult(
            ExecutionStatus.DRY_RUN,
            f"dry run: plan {prepared.plan.id!r} passes every check ({s.segment_count} segments "
            f"of {s.segment_duration_s * 1e3:g} ms over {s.duration_s:.3f} s{budget}); "
            f"nothing was sent",
            plan_id=prepared.plan.id, segments_total=s.segment_count,
            missed_segments=0, segment_duration_s=s.segment_duration_s)

    def _run(self, streamer: Streamer, prepared: PreparedJump) -> StreamResult:
        """Stream on a worker thread, so that a plugin call that never returns (even after
        the watchdog's emergency stop) cannot hold the caller forever."""
        box: list[StreamResult] = []
        worker = threading.Thread(
            target=lambda: box.append(streamer.stream(prepared.schedule, prepared.segments,
                                                      plan_id=prepared.plan.id)),
            daemon=True, name=f"stream-{prepared.plan.id}")
        worker.start()
        grace_s = STALL_GRACE_TIMEOUTS * self.component.watchdog_timeout_s
        stalled_since: float | None = None
        while worker.is_alive():
            worker.join(timeout=min(0.05, grace_s))
            if self.component.stalled and worker.is_alive():
                stalled_since = stalled_since or time.monotonic()
                if time.monotonic() - stalled_since > grace_s:
                    s = prepared.schedule
                    return StreamResult(
                        ExecutionStatus.WATCHDOG,
                        f"{self.component.stall_message}; the call has still not returned "
                        f"{grace_s:g} s later",
                        plan_id=prepared.plan.id, segments_total=s.segment_count,
                        missed_segments=s.segment_count,
                        segment_duration_s=s.segment_duration_s)
        return box[0]

    def _make_safe(self, result: StreamResult) -> StreamResult:
        """After a stop: deactivate (motion stopped, drive disabled), then re-arm."""
        notes = []
        down = self.component.deactivate()
        if down.ok:
            notes.append("drive deactivated")
            if self.rearm_after_stop:
                up = self.component.activate()
                notes.append("and re-activated" if up.ok else
                             f"but not re-activated: {up.message}")
        else:
            notes.append(f"deactivate failed: {down.message}")
        return replace(result, message=f"{result.message} ({' '.join(notes)})")
