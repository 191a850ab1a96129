"""The segments of a jump: the plan's whole command sampled uniformly in time.

The command is :meth:`Plan.command` (the cubic Hermite curve through the plan's
samples, on through the landing samples to rest), evaluated at k * dt for
k = 0 .. K with K * dt >= its last sample: every point is taken at its time,
never by counting host ticks. A drive's PVT mode interpolates these points by the
same kind of cubic, so with z_d and zdot_d both given it reproduces the command.
"""

from __future__ import annotations

import math

import numpy as np

from terrain_jump.errors import CommandError
from terrain_jump.execution.outcome import PlanRejectedError
from terrain_jump.hardware.interface import Segment, SegmentSchedule, SegmentTiming
from terrain_jump.plan import Plan


def segment_duration(timing: SegmentTiming, segment_duration_s: float | None = None) -> float:
    """The duration to use: the drive's default unless given; PlanRejectedError when the
    drive does not take it."""
    duration = timing.default_s if segment_duration_s is None else float(segment_duration_s)
    if not (math.isfinite(duration) and duration > 0.0 and timing.accepts(duration)):
        quantum = f", whole multiples of {timing.quantum_s * 1e3:g} ms" if timing.quantum_s else ""
        raise PlanRejectedError(
            f"segment duration {duration * 1e3:g} ms is not one the drive takes "
            f"({timing.min_s * 1e3:g}..{timing.max_s * 1e3:g} ms{quantum})")
    return duration


def build_segments(plan: Plan, timing: SegmentTiming, *,
                   segment_duration_s: float | None = None
                   ) -> tuple[SegmentSchedule, list[Segment]]:
    """The schedule and the PVT points of the plan's whole command (point 0 at t = 0).

    Raises :class:`PlanRejectedError` when the command cannot be built (NaN, times not
    increasing) or the drive does not take the segment duration.
    """
    dt = segment_duration(timing, segment_duration_s)
    try:
        command = plan.command()
    except CommandError as exc:
        raise PlanRejectedError(f"plan {plan.id!r}: {exc}") from None
    start, end = command.start_time_s, command.end_time_s
    count = int(math.ceil((end - start) / dt - 1e-9)) + 1
    times = start + dt * np.arange(count)
    z, zdot, _ = command.evaluate(times)
    segments = [
        Segment(index=k, time_s=k * dt, duration_s=0.0 if k == 0 else dt,
                position_m=float(z[k]), velocity_m_per_s=float(zdot[k]))
        for k in range(count)
    ]
    schedule = SegmentSchedule(segment_duration_s=dt, segment_count=count,
                               duration_s=(count - 1) * dt)
    return schedule, segments
