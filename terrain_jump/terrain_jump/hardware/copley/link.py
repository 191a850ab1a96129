"""The serial link's budget: can the host keep the drive's PVT buffer from running dry?

The ASCII protocol is one command, one reply: every PVT point costs its command
and the drive's ``ok`` on the wire, and every pass of the host's loop also asks
for the free slots (``g r0x115``) and reads the state. The drive consumes one
point per segment time. :func:`check_serial_link` plays the driver's own loop
forward on a clock (the bytes at the baud rate, nothing else: Python's own time
is not counted, so the prediction is a lower bound on the real fill's
shortfall), from one write's worth of points at ``t 1`` (the executor writes
once before it starts the motion) to the last point, and refuses a
schedule whose buffer would run dry, naming the limit and by how much.

Timing of the drive (the simulated drive does the same): at ``t 1`` it takes
point 0 and point 1 (segment 1 runs from point 0 to point 1); segment k starts
at (k-1) T and needs point k in the buffer then.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from terrain_jump.hardware.copley import protocol
from terrain_jump.hardware.interface import LinkCheck, SegmentSchedule


@dataclass(frozen=True)
class SerialLinkBudget:
    """What one segment and one pass of the host's loop cost on the wire."""

    baud: int  # [bit/s]
    buffer_depth: int  # PVT slots of the drive
    segment_bytes: int  # one ``s r0x115 T P V`` command and its ``ok``
    pass_bytes: int  # the rest of a pass: the free-slot query, the state read, replies
    max_batch: int  # points the driver sends in one write call at most

    @property
    def bytes_per_s(self) -> float:
        return self.baud / protocol.BITS_PER_BYTE

    @property
    def segments_per_s(self) -> float:
        """What the link carries with nothing else on it."""
        return self.bytes_per_s / self.segment_bytes

    @property
    def segment_s(self) -> float:
        """[s] one point on the wire."""
        return self.segment_bytes / self.bytes_per_s

    @property
    def pass_s(self) -> float:
        """[s] the polling of one pass of the host's loop on the wire."""
        return self.pass_bytes / self.bytes_per_s


class LinkCosts(Protocol):
    """What :func:`predict_fill` needs of a link (serial here, CAN in :mod:`.can_link`)."""

    @property
    def buffer_depth(self) -> int: ...

    @property
    def max_batch(self) -> int: ...

    @property
    def segment_s(self) -> float: ...

    @property
    def pass_s(self) -> float: ...

    @property
    def segments_per_s(self) -> float: ...


@dataclass(frozen=True)
class FillPrediction:
    """The buffer's predicted lowest fill (points waiting when a segment starts)."""

    min_fill: int  # negative: that many points were late at the worst moment
    dry_at_s: float | None  # [s] after t 1, the first segment whose point was not there


def predict_fill(budget: LinkCosts, segment_count: int,
                 segment_duration_s: float) -> FillPrediction:
    """Play the driver's loop forward (see the module docstring) for a uniform schedule."""
    if segment_count < 2:
        return FillPrediction(0, None)
    seg_s, pass_s = budget.segment_s, budget.pass_s
    # The executor writes once before ``t 1``: one write's worth is pre-filled.
    prefill = min(budget.buffer_depth, budget.max_batch, segment_count)
    sent_at = np.full(segment_count, -math.inf)  # when each point was in the drive's buffer
    sent, t = prefill, 0.0

    def taken(at_s: float) -> int:  # points the drive has taken by at_s
        return min(segment_count, 2 + int(math.floor(at_s / segment_duration_s + 1e-12)))

    while sent < segment_count:
        t += pass_s  # the state read and the free-slot query
        free = budget.buffer_depth - (sent - taken(t))
        if free <= 0:  # nothing to send: the next pass comes after the next pop
            t = max(t, (taken(t) - 1) * segment_duration_s)
            continue
        for _ in range(min(free, segment_count - sent, budget.max_batch)):
            t += seg_s
            sent_at[sent] = t
            sent += 1
    # Segment k (k = 1..n-1) starts at (k-1) T and takes point k: the fill then is the
    # points in the buffer by that time minus those taken (k + 1).
    k = np.arange(1, segment_count)
    starts = (k - 1) * segment_duration_s
    in_buffer = np.searchsorted(np.sort(sent_at), starts, side="right")
    fill = in_buffer - (k + 1)
    dry = np.nonzero(fill < 0)[0]
    # Once every point is in the buffer it empties by design: the fill that matters is
    # while points are still to come.
    feeding = in_buffer < segment_count
    min_fill = int(np.min(fill[feeding])) if feeding.any() else int(fill[0])
    return FillPrediction(min_fill, float(starts[dry[0]]) if dry.size else None)


def check_serial_link(schedule: SegmentSchedule, budget: SerialLinkBudget) -> LinkCheck:
    """Whether ``budget`` feeds ``schedule`` for the whole jump; if not, which limit and
    by how much, and the shortest whole-millisecond segment time that would pass."""
    required = schedule.segments_per_s
    carried = budget.segments_per_s
    prediction = predict_fill(budget, schedule.segment_count, schedule.segment_duration_s)
    utilisation = required / carried
    ms = schedule.segment_duration_s * 1e3
    if utilisation <= 1.0 and prediction.dry_at_s is None:
        return LinkCheck(True, "", carried, required, prediction.min_fill, utilisation)
    hint = shortest_segment_ms(schedule.duration_s, budget,
                               first_ms=math.floor(schedule.segment_duration_s * 1e3) + 1)
    advice = (f"use segment_ms >= {hint}" if hint is not None
              else f"no segment time up to {protocol.MAX_SEGMENT_MS} ms passes: raise the baud "
                   f"rate")
    if utilisation > 1.0:
        message = (
            f"{budget.baud} baud carries {carried:.0f} segments/s ({budget.segment_bytes} bytes "
            f"per segment command and reply), the plan needs {required:.0f} ({ms:g} ms "
            f"segments): {required - carried:.0f} segments/s short; {advice}")
    else:
        assert prediction.dry_at_s is not None
        message = (
            f"at {budget.baud} baud the {budget.buffer_depth}-slot PVT buffer runs dry "
            f"{prediction.dry_at_s:.3f} s into the {schedule.duration_s:.3f} s jump ({ms:g} ms "
            f"segments, {required:.0f}/s of {carried:.0f}/s the link carries, "
            f"{budget.pass_bytes} bytes of polling per pass): predicted minimum fill "
            f"{prediction.min_fill} slots; {advice}")
    return LinkCheck(False, message, carried, required, prediction.min_fill, utilisation)


def shortest_segment_ms(duration_s: float, budget: LinkCosts, *,
                        first_ms: int = 1) -> int | None:
    """The shortest whole-millisecond segment time (from ``first_ms``) whose schedule over
    ``duration_s`` the link feeds to the end; None if none up to 255 ms does. Its inverse
    is the highest segment rate the link sustains for a jump that long."""
    for ms in range(max(1, first_ms), protocol.MAX_SEGMENT_MS + 1):
        seg_s = ms * 1e-3
        if 1.0 / seg_s > budget.segments_per_s:
            continue
        count = math.ceil(duration_s / seg_s - 1e-9) + 1
        if predict_fill(budget, count, seg_s).dry_at_s is None:
            return ms
    return None
