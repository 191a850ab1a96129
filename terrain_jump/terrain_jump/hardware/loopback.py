"""``loopback``: the mock drive (as ros2_control's mock_components), no physics.

It has a PVT buffer like a Copley drive's (``buffer_depth`` slots, 32 by
default) that it consumes at the segments' own durations, in real time on the
monotonic clock (or, with ``realtime: false``, as fast as segments arrive: it
never waits and never runs dry). The measured position is the cubic Hermite
interpolation of the points it received, which is what a perfect drive would
track. When its buffer runs dry while moving it counts an underrun and holds
the last point; the next segment starts when it arrives.

It also keeps every segment it was given (:attr:`LoopbackDrive.received`), so a
test can check what reached the drive, and nothing else.
"""

from __future__ import annotations

import collections
import threading
import time
from collections.abc import Sequence
from typing import ClassVar

from terrain_jump.hardware.interface import (
    ActuatorState,
    BufferStatus,
    CallbackReturn,
    HardwarePlugin,
    PluginConfig,
    ReadResult,
    Result,
    ReturnType,
    Segment,
    SegmentSchedule,
    SegmentTiming,
    WriteResult,
)
from terrain_jump.parameter_spec import ParameterSpec

_MS = 1e-3


def hermite(p0: float, v0: float, p1: float, v1: float, duration_s: float,
            s: float) -> tuple[float, float]:
    """Position and velocity at ``s`` in [0, duration_s] of the cubic Hermite segment from
    (p0, v0) to (p1, v1): what a drive's PVT mode interpolates."""
    if duration_s <= 0.0:
        return p1, v1
    u = min(max(s / duration_s, 0.0), 1.0)
    h = duration_s
    h00 = 2 * u**3 - 3 * u**2 + 1
    h10 = u**3 - 2 * u**2 + u
    h01 = -2 * u**3 + 3 * u**2
    h11 = u**3 - u**2
    position = h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1
    # d/ds of the same polynomial
    d00 = (6 * u**2 - 6 * u) / h
    d10 = 3 * u**2 - 4 * u + 1
    d01 = (-6 * u**2 + 6 * u) / h
    d11 = 3 * u**2 - 2 * u
    velocity = d00 * p0 + d10 * v0 + d01 * p1 + d11 * v1
    return position, velocity


class LoopbackDrive(HardwarePlugin):
    """A buffered PVT drive that does exactly what it is told (see the module docstring)."""

    PARAMETERS: ClassVar[tuple[ParameterSpec, ...]] = (
        ParameterSpec("buffer_depth", 32, "[slots] PVT segment buffer depth",
                      int_range=(2, 4096)),
        ParameterSpec("segment_ms", 2, "[ms] preferred segment duration (whole ms, as a "
                      "Copley drive)", int_range=(1, 255)),
        ParameterSpec("realtime", True, "consume the buffer on the wall clock (false: as "
                      "fast as segments arrive)"),
    )

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.depth = 32
        self.segment_ms = 2
        self.realtime = True
        self.configured = False
        self.enabled = False
        self.received: list[Segment] = []
        self._buffer: collections.deque[Segment] = collections.deque()
        self._last: Segment | None = None  # the point the drive passed last
        self._cursor = 0.0  # [s] monotonic time at which the drive passed _last
        self._start = 0.0  # [s] monotonic time of start_motion
        self._moving = False
        self._ended = False
        self._starved = False
        self._executed = 0
        self._underruns = 0
        self._held = (0.0, 0.0)  # (position, velocity) while not moving
        self._fault = ""

    # --- lifecycle -------------------------------------------------------------------

    def on_configure(self, config: PluginConfig) -> CallbackReturn:
        self.depth = int(config.parameters.get("buffer_depth", 32))
        self.segment_ms = int(config.parameters.get("segment_ms", 2))
        self.realtime = bool(config.parameters.get("realtime", True))
        self.configured = True
        return CallbackReturn.SUCCESS

    def on_activate(self) -> CallbackReturn:
        self.enabled = True
        self._fault = ""
        return CallbackReturn.SUCCESS

    def on_deactivate(self) -> CallbackReturn:
        with self._lock:
            self._hold_here(time.monotonic())
        self.enabled = False
        return CallbackReturn.SUCCESS

    def on_cleanup(self) -> CallbackReturn:
        self.configured = False
        return CallbackReturn.SUCCESS

    def on_shutdown(self) -> CallbackReturn:
        self._moving = False
        self.enabled = False
        self.configured = False
        return CallbackReturn.SUCCESS

    # --- the buffer ------------------------------------------------------------------

    def _advance(self, now: float) -> None:
        """Consume every segment whose end time has passed (call with the lock held)."""
        if not self._moving:
            return
        while self._buffer:
            seg = self._buffer[0]
            end = self._cursor + seg.duration_s
            if self.realtime and end > now:
                return
            self._buffer.popleft()
            self._last, self._cursor = seg, end
            self._executed += 1
        if self.realtime and not self._ended and not self._starved:
            self._starved = True  # moving, nothing left: hold the last point
            self._underruns += 1

    def _position(self, now: float) -> tuple[float, float, float]:
        """(position, velocity, drive time) now (call with the lock held, after _advance)."""
        if not self._moving or self._last is None:
            return self._held[0], self._held[1], 0.0
        drive_time = (now if self.realtime else self._cursor) - self._start
        if not self._buffer:  # ended or dry (real time), or caught up (fast): at the point
            held = self._ended or self._starved
            return self._last.position_m, 0.0 if held else self._last.velocity_m_per_s, \
                drive_time
        nxt = self._buffer[0]
        p, v = hermite(self._last.position_m, self._last.velocity_m_per_s, nxt.position_m,
                       nxt.velocity_m_per_s, nxt.duration_s, now - self._cursor)
        return p, v, drive_time

    def _hold_here(self, now: float) -> None:
        """Stop the motion where it is (lock held)."""
        self._advance(now)
        p, _, _ = self._position(now)
        self._held = (p, 0.0)
        self._buffer.clear()
        self._moving = False

    def read(self) -> ReadResult:
        with self._lock:
            now = time.monotonic()
            self._advance(now)
            p, v, t = self._position(now)
            state = ActuatorState(time_s=t, position_m=p, velocity_m_per_s=v,
                                  commanded_position_m=p,
                                  in_motion=self._moving and not (self._ended
                                                                  and not self._buffer),
                                  fault=self._fault)
        return ReadResult(ReturnType.OK, state=state)

    def segment_timing(self) -> SegmentTiming:
        return SegmentTiming(default_s=self.segment_ms * _MS, min_s=_MS, max_s=255 * _MS,
                             quantum_s=_MS)

    def buffer_status(self) -> BufferStatus:
        with self._lock:
            self._advance(time.monotonic())
            return BufferStatus(depth=self.depth, free_slots=self.depth - len(self._buffer),
                                executed=self._executed, underruns=self._underruns,
                                motion_done=self._ended and not self._buffer)

    # --- motion ----------------------------------------------------------------------

    def prepare_motion(self, schedule: SegmentSchedule) -> Result:
        if not self.enabled:
            return Result.error("loopback drive is not enabled")
        with self._lock:
            now = time.monotonic()
            self._advance(now)
            self._held = (self._position(now)[0], 0.0)
            self._buffer.clear()
            self.received = []
            self._last = None
            self._moving = self._ended = self._starved = False
            self._executed = self._underruns = 0
            self._fault = ""
        return Result.success()

    def write(self, segments: Sequence[Segment]) -> WriteResult:
        with self._lock:
            now = time.monotonic()
            self._advance(now)
            if self._ended:
                return WriteResult(ReturnType.ERROR, "write after end_motion")
            take = min(len(segments), self.depth - len(self._buffer))
            for seg in segments[:take]:
                expected = len(self.received)
                if seg.index != expected:
                    return WriteResult(ReturnType.ERROR, f"segment {seg.index} out of order "
                                       f"(expected {expected})", accepted=0)
                if self._starved and not self._buffer:
                    self._cursor, self._starved = now, False  # resume from the held point
                self._buffer.append(seg)
                self.received.append(seg)
            self._advance(now)
        return WriteResult(ReturnType.OK, accepted=take)

    def start_motion(self) -> Result:
        with self._lock:
            if not self._buffer:
                return Result.error("start_motion with an empty buffer")
            now = time.monotonic()
            self._start = self._cursor = now
            self._moving = True
            self._advance(now)
        return Result.success()

    def end_motion(self) -> Result:
        with self._lock:
            self._advance(time.monotonic())
            self._ended = True
        return Result.success()

    def emergency_stop(self, reason: str) -> Result:
        # No lock (the contract): stop consuming and hold where the drive is.
        now = time.monotonic()
        try:
            self._advance(now)
            p, _, _ = self._position(now)
        except (IndexError, RuntimeError):  # the buffer changed under us: hold the last point
            p = self._last.position_m if self._last is not None else self._held[0]
        self._held = (p, 0.0)
        self._moving = False
        self._buffer.clear()
        self._fault = f"emergency stop: {reason}"
        return Result.success()
