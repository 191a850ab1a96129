"""``minimal_example``: a perfect PVT drive, written only against the public plugin API.

It is what a lab's driver looks like with the hardware taken out: a buffer of
``buffer_depth`` PVT points, consumed on the monotonic clock from
``start_motion`` on; the measured position is the cubic Hermite curve through
the points (a drive that tracks perfectly). A real driver replaces the three
marked places with its link: send the point, ask the drive for its free slots,
read its position.

Contract (terrain_jump.hardware.interface): every step returns a status, never
raises on purpose, and ``emergency_stop`` takes no lock.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from collections.abc import Sequence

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


def _hermite(a: Segment, b: Segment, t: float) -> float:
    """Position at t of the cubic Hermite segment from point a to point b (what PVT means)."""
    h = b.time_s - a.time_s
    s = min(max((t - a.time_s) / h, 0.0), 1.0)
    return ((2 * s**3 - 3 * s**2 + 1) * a.position_m
            + (s**3 - 2 * s**2 + s) * h * a.velocity_m_per_s
            + (-2 * s**3 + 3 * s**2) * b.position_m
            + (s**3 - s**2) * h * b.velocity_m_per_s)


class MinimalDrive(HardwarePlugin):
    """A perfect PVT drive (see the module docstring)."""

    PARAMETERS = (
        ParameterSpec("buffer_depth", 32, "[slots] PVT buffer depth", int_range=(2, 1024)),
        ParameterSpec("segment_ms", 2, "[ms] preferred segment duration", int_range=(1, 255)),
    )

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._depth = 32
        self._segment_ms = 2
        self._enabled = False
        self._clear()

    def _clear(self) -> None:
        self._buffer: collections.deque[Segment] = collections.deque()
        self._done: list[Segment] = []  # the points executed (the last two matter)
        self._next_index = 0
        self._start_s: float | None = None  # monotonic time of point 0
        self._ended = False
        self._held: float | None = None  # the position held after a stop or underrun
        self._underruns = 0
        self._fault = ""

    # --- lifecycle ---------------------------------------------------------------------

    def on_configure(self, config: PluginConfig) -> CallbackReturn:
        # The component has checked the values and filled in the defaults. A real driver
        # opens its port here and checks the drive answers.
        self._depth = int(config.parameters["buffer_depth"])
        self._segment_ms = int(config.parameters["segment_ms"])
        self._clear()
        return CallbackReturn.SUCCESS

    def on_activate(self) -> CallbackReturn:
        self._enabled = True  # a real driver enables the amplifier here
        return CallbackReturn.SUCCESS

    def on_deactivate(self) -> CallbackReturn:
        with self._lock:
            self._advance()
            position = self._position()
            self._clear()
            self._held = position  # motion stopped where it was
            self._enabled = False
        return CallbackReturn.SUCCESS

    # --- the buffer, consumed on the clock ------------------------------------------------

    def _now(self) -> float:
        return 0.0 if self._start_s is None else time.monotonic() - self._start_s

    def _advance(self) -> None:
        """Execute the points whose time has come (lock held)."""
        if self._start_s is None or self._held is not None:
            return
        now = self._now()
        while self._buffer and self._buffer[0].time_s <= now:
            self._done.append(self._buffer.popleft())
        if not self._buffer and not self._ended and self._done and now > self._done[-1].time_s:
            self._underruns += 1  # nothing to interpolate towards: hold the last point
            self._fault = f"buffer underrun after point {self._done[-1].index}"
            self._held = self._done[-1].position_m

    def _position(self) -> float:
        """Where the drive is (lock held, after _advance). A real driver reads it."""
        if self._held is not None:
            return self._held
        if not self._done:
            return self._buffer[0].position_m if self._buffer else 0.0
        if not self._buffer:
            return self._done[-1].position_m
        return _hermite(self._done[-1], self._buffer[0], self._now())

    def read(self) -> ReadResult:
        with self._lock:
            self._advance()
            position = self._position()
            moving = self._start_s is not None and self._held is None and bool(self._buffer
                                                                           or not self._ended)
            state = ActuatorState(time_s=self._now(), position_m=position, velocity_m_per_s=0.0,
                                  commanded_position_m=position, in_motion=moving,
                                  fault=self._fault)
        return ReadResult(ReturnType.OK, state=state)

    def segment_timing(self) -> SegmentTiming:
        return SegmentTiming(default_s=self._segment_ms * _MS, min_s=_MS, max_s=255 * _MS,
                             quantum_s=_MS)

    def buffer_status(self) -> BufferStatus:
        with self._lock:
            self._advance()
            return BufferStatus(depth=self._depth, free_slots=self._depth - len(self._buffer),
                                executed=len(self._done), underruns=self._underruns,
                                motion_done=self._ended and not self._buffer
                                and self._held is None and self._start_s is not None)

    # --- motion ----------------------------------------------------------------------------

    def prepare_motion(self, schedule: SegmentSchedule) -> Result:
        with self._lock:
            if not self._enabled:
                return Result.error("minimal_example: not enabled")
            if self._fault.startswith("emergency stop"):
                return Result.error(f"minimal_example: {self._fault}: deactivate first")
            self._clear()
        return Result.success()

    def write(self, segments: Sequence[Segment]) -> WriteResult:
        with self._lock:
            self._advance()
            if self._held is not None or self._ended:
                return WriteResult(ReturnType.ERROR, "minimal_example: the motion is over "
                                   f"({self._fault or 'end_motion was called'})")
            taking = list(segments[: self._depth - len(self._buffer)])
            for k, seg in enumerate(taking):
                if seg.index != self._next_index + k or not all(math.isfinite(v) for v in (
                        seg.time_s, seg.position_m, seg.velocity_m_per_s)):
                    return WriteResult(ReturnType.ERROR,
                                       f"minimal_example: bad segment {seg.index}", 0)
            self._buffer.extend(taking)  # a real driver sends each point here
            self._next_index += len(taking)
        return WriteResult(ReturnType.OK, accepted=len(taking))

    def start_motion(self) -> Result:
        with self._lock:
            if not self._buffer or self._buffer[0].index != 0:
                return Result.error("minimal_example: write point 0 first")
            self._start_s = time.monotonic()
            self._advance()
        return Result.success()

    def end_motion(self) -> Result:
        with self._lock:
            self._ended = True
        return Result.success()

    def emergency_stop(self, reason: str) -> Result:
        # No lock (the call may come while another holds it): hold where the drive is.
        try:
            position = self._position()
        except (IndexError, RuntimeError, ZeroDivisionError):  # the buffer changed meanwhile
            position = self._done[-1].position_m if self._done else 0.0
        self._held = position
        self._fault = f"emergency stop: {reason}"
        return Result.success()
