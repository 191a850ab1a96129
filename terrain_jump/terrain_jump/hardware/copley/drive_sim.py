"""A simulated Copley drive on a pseudo-terminal: the ASCII protocol, a PVT buffer, the plant.

:class:`PvtDriveCore` is what any simulated Copley drive is, whatever its link
(the buffer, the clock, the trajectory generator, the plant, the record);
:class:`SimulatedCopleyDrive` puts it on a pty, :mod:`.canopen_sim` on a CAN bus.

:class:`SimulatedCopleyDrive` owns a pty pair; a driver opens :attr:`port`
(the slave's path) as it would ``/dev/ttyUSB0``. The drive reads commands on
the master side and answers as an Accelnet does (:mod:`.protocol`), paced at
its baud rate: a command is taken once its bytes would have arrived at that
rate and its reply takes as long to go out, so the link's limits are as real
as on a cable. ``s r0x90 RATE`` changes the rate after the ``ok``; a command
sent at another rate than the drive's (the host's termios speed on the pty)
gets no answer, as framing errors on a cable would.

The PVT buffer (``buffer_depth`` slots) is consumed at the drive's clock from
``t 1`` (timing as :mod:`.link` describes); each point taken is appended to a
:class:`terrain_jump.simulation.plant.Plant` (counts to metres:
``start_position_m + (P - origin_counts) / counts_per_m``, V in 0.1 counts/s),
which interpolates by cubic Hermite, as the drive does, and is advanced to the
drive's clock ``servo_rate_hz`` times a second. A buffer found empty while
moving is an underflow: the drive holds its last point and answers ``e 23`` to
trajectory commands until the buffer is cleared.

Malformed and out-of-order commands get Copley's error codes (33 parse error,
18 start while moving, 24 overflow, 25 not in PVT mode, ...). Faults to test a
driver with (:meth:`inject`): ``fault`` (a latched following error after a
number of points taken: the drive disables and stops), ``drop_reply`` (one
reply never sent), ``garble_reply`` (one reply replaced by noise) and
``stall`` (the drive stops answering for good).

Camera: a simulated drive is also the rig's camera (:meth:`PvtDriveCore.take_camera_samples`,
the :class:`~terrain_jump.hardware.interface.CameraSource` protocol): the ball's
height above its rest height, z_r - z_r(rest), at each servo step of the plant,
timed from the start of the move as the ``sim`` plugin's camera is. The launch
profiles' drive-sim nodes publish these on /rod_track.
"""

from __future__ import annotations

import contextlib
import os
import select
import termios
import threading
import time
import tty
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from terrain_jump.hardware.copley import protocol as p
from terrain_jump.hardware.interface import CameraSamples
from terrain_jump.params import ModelParams
from terrain_jump.simulation.plant import Plant, SimulationError

FAULT_KINDS = ("fault", "drop_reply", "garble_reply", "stall")
GARBLE = b"o\xfbk?#\r"
FOLLOWING_ERROR = 1 << 9  # r0xa4 bit 9
_TERMIOS_BAUDS = {getattr(termios, f"B{rate}"): rate for rate in p.SUPPORTED_BAUDS
                  if hasattr(termios, f"B{rate}")}
SETTLE_S = 2.0  # [s] the plant is advanced this long after a move ends, then rests
CAMERA_KEEP = 60_000  # camera samples kept when nobody takes them (a minute at 1 kHz)


@dataclass
class DriveRecord:
    """What the drive did, for tests: the points it executed and when (drive clock)."""

    executed: list[tuple[float, p.PvtPoint]] = field(default_factory=list)
    servo: list[tuple[float, float]] = field(default_factory=list)  # (t, commanded counts)
    underruns: int = 0
    min_fill: int | None = None  # lowest buffer fill when a segment started
    fills: list[int] = field(default_factory=list)  # the fill when each point was taken
    errors_sent: list[int] = field(default_factory=list)
    commands: int = 0


class PvtDriveCore:
    """What every simulated Copley drive shares, whatever its transport: the PVT buffer,
    the drive's clock and trajectory generator, the plant it moves, the record, and the
    ``fault`` injection. A transport (the pty here, CANopen in :mod:`.canopen_sim`) feeds
    :attr:`_buffer`, starts a move with :meth:`_begin_motion` and reads the state."""

    #: The faults :meth:`inject` arms (a transport adds its own).
    FAULTS: tuple[str, ...] = ("fault",)

    def __init__(
        self,
        params: ModelParams,
        *,
        counts_per_m: float = 1e6,
        buffer_depth: int = 32,
        servo_rate_hz: float = 1000.0,
        origin_counts: int = 0,
        start_position_m: float = 0.0,
        saturate_current: bool = True,
    ) -> None:
        if not counts_per_m > 0.0 or buffer_depth < 2 or not servo_rate_hz > 0.0:
            raise ValueError("counts_per_m and servo_rate_hz must be > 0, buffer_depth >= 2")
        self.params = params
        self.counts_per_m = counts_per_m
        self.buffer_depth = buffer_depth
        self.servo_period_s = 1.0 / servo_rate_hz
        self.origin_counts = origin_counts
        self.start_position_m = start_position_m
        self.saturate_current = saturate_current
        self.record = DriveRecord()
        self._lock = threading.RLock()
        self._buffer: deque[p.PvtPoint] = deque()
        self._underflow = False
        self._moving = False
        self._plant = self._new_plant(origin_counts)
        self._t0 = 0.0  # monotonic time of the start of the move
        self._segment_end_s = 0.0  # drive time the current segment ends
        self._current: p.PvtPoint | None = None  # the point the current segment starts from
        self._next: p.PvtPoint | None = None  # the point it ends at
        self._plant_work: list[tuple[float, float, float] | None] = []  # for the servo thread
        self._actual = (origin_counts, 0.0)  # measured (counts, m/s), from the plant
        self._held_counts = float(origin_counts)
        self._faults: dict[str, int] = {}  # kind -> after how many points / replies
        self._stalled = False
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        # (plant time, rod height above rest): written by the servo thread only.
        self._camera: deque[tuple[float, float]] = deque(maxlen=CAMERA_KEEP)

    def take_camera_samples(self) -> CameraSamples:
        """The ball's heights above rest since the last call, timed from the move's start
        (the plant's clock), one per servo step while the plant runs."""
        samples = []
        while self._camera:  # popleft is atomic: the servo thread may append meanwhile
            samples.append(self._camera.popleft())
        return CameraSamples(time_s=[s[0] for s in samples],
                             rod_height_m=[s[1] for s in samples])

    def _start_threads(self, *targets: Callable[[], None]) -> None:
        for target in targets:
            thread = threading.Thread(target=target, daemon=True,
                                      name=f"copley-sim-{target.__name__}")
            thread.start()
            self._threads.append(thread)

    def _stop_threads(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=2.0)

    def _common_summary(self, *, full: bool) -> dict[str, object]:
        with self._lock:
            out: dict[str, object] = {
                "moving": self._moving, "executed": len(self.record.executed),
                "underruns": self.record.underruns, "errors_sent": list(self.record.errors_sent),
                "commands": self.record.commands,
            }
            if full:
                out["points"] = [[t, pt.time_ms, pt.position_counts,
                                  pt.velocity_tenth_counts_per_s]
                                 for t, pt in self.record.executed]
                out["fills"] = list(self.record.fills)
        hop = self._plant.hop_height_m
        out["hop_height_m"] = None if hop is None else float(hop)
        return out

    def inject(self, kind: str, after: int = 0) -> None:
        """Inject a fault: ``fault`` after ``after`` more points taken; the transport's
        own kinds (dropped, garbled replies, a stall) after ``after`` more replies."""
        if kind not in self.FAULTS:
            raise ValueError(f"unknown fault {kind!r}; the drive knows {self.FAULTS}")
        with self._lock:
            base = len(self.record.executed) if kind == "fault" else self.record.commands
            self._faults[kind] = base + after

    def _latch_fault(self) -> None:
        """The injected ``fault`` fires: latch it and disable (the transport's registers)."""
        raise NotImplementedError

    def summary(self, *, full: bool = False) -> dict[str, object]:
        """What the drive is and did, as JSON-able data (``full``: every executed point)."""
        return self._common_summary(full=full)

    def close(self) -> None:
        """Stop the drive (a transport also closes its link)."""
        self._stop_threads()

    def _begin_motion(self) -> None:
        """Start consuming the buffer now (its first point is the start of the move)."""
        self._current = self._next = None
        self._t0 = time.monotonic()
        self._moving = True
        self._take(self._buffer.popleft(), 0.0)
        self._drive_step(0.0)

    # --- state, in counts ----------------------------------------------------------

    @property
    def moving(self) -> bool:
        """Executing its buffer (between ``t 1`` and the last point, an abort or a fault)."""
        with self._lock:
            return self._moving

    @property
    def plant(self) -> Plant:
        """The plant of the current (or last) move; advanced by the servo thread only."""
        return self._plant

    def _to_m(self, counts: float) -> float:
        return self.start_position_m + (counts - self.origin_counts) / self.counts_per_m

    def _to_counts(self, metres: float) -> int:
        return self.origin_counts + round((metres - self.start_position_m) * self.counts_per_m)

    def _new_plant(self, counts: float) -> Plant:
        return Plant(self.params, start_position_m=self._to_m(counts),
                     saturate_current=self.saturate_current)

    def _now(self) -> float:
        return time.monotonic() - self._t0

    def _commanded_counts(self, t: float) -> float:
        """The trajectory generator's output at drive time t: the cubic Hermite segment
        from the current point to the next (held between moves)."""
        if not self._moving or self._current is None or self._next is None:
            return self._held_counts
        a, b = self._current, self._next
        duration = a.time_ms * 1e-3
        s = min(max((t - (self._segment_end_s - duration)) / duration, 0.0), 1.0)
        va = a.velocity_tenth_counts_per_s * p.VELOCITY_UNIT_COUNTS_PER_S * duration
        vb = b.velocity_tenth_counts_per_s * p.VELOCITY_UNIT_COUNTS_PER_S * duration
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        return h00 * a.position_counts + h10 * va + h01 * b.position_counts + h11 * vb

    # --- the servo loop ---------------------------------------------------------------
    # The drive's clock, buffer and trajectory generator live under the lock and are
    # cheap; the plant is advanced by the servo thread outside it (an integrator build
    # or a slow step then delays the plant, never the drive's replies or its clock).

    def _servo(self) -> None:
        while not self._stop.wait(self.servo_period_s):
            with self._lock:
                if self._moving:
                    self._drive_step(self._now())
                    self.record.servo.append((self._now(), self._commanded_counts(self._now())))
                work, self._plant_work = self._plant_work, []
                t = self._now()
            self._advance_plant(work, t)

    def _advance_plant(self, work: list[tuple[float, float, float] | None], t: float) -> None:
        for item in work:
            if item is None:
                self._plant.finish()
            elif item[0] < 0.0:  # a new move: a fresh plant at rest at its first point
                self._plant = self._new_plant(item[1])
            else:
                self._plant.append(item[0], self._to_m(item[1]),
                                   item[2] * p.VELOCITY_UNIT_COUNTS_PER_S / self.counts_per_m)
        plant = self._plant
        target = t if plant.finished else min(t, plant.command_end_s)
        # After a move the rig settles for a while; then the plant rests (no CPU).
        if target > plant.time_s and target - plant.command_end_s < SETTLE_S:
            try:
                plant.advance_to(target)
            except SimulationError:
                plant.finish()
            else:
                rod_m = float(plant.state[2] - plant.rest_state[2])
                self._camera.append((plant.time_s, rod_m))
        x = plant.state
        with self._lock:
            self._actual = (self._to_counts(float(x[0] - x[2])), float(x[1] - x[3]))

    def _drive_step(self, t: float) -> None:
        """Take the points of the segments started by drive time t (the drive's clock)."""
        while self._moving and t >= self._segment_end_s:
            reached = self._next if self._next is not None else self._current
            assert reached is not None
            if reached.time_ms == 0:  # the last point: the move is done
                self._finish_motion(self._segment_end_s)
                break
            if not self._buffer:
                self.record.underruns += 1
                self._underflow = True
                self._finish_motion(self._segment_end_s)
                break
            self._take(self._buffer.popleft(), self._segment_end_s)
        fault_at = self._faults.get("fault")
        if self._moving and fault_at is not None and len(self.record.executed) >= fault_at:
            del self._faults["fault"]
            self._latch_fault()
            self._finish_motion(t)

    def _take(self, point: p.PvtPoint, at_s: float) -> None:
        """Take ``point`` from the buffer: the segment from the current point to it starts
        at ``at_s`` (for the first point of a move: the move starts there)."""
        fill = len(self._buffer)
        self.record.fills.append(fill)
        if self.record.min_fill is None or fill < self.record.min_fill:
            self.record.min_fill = fill
        if self._current is None:
            self._segment_end_s = 0.0
            self._plant_work.append((-1.0, float(point.position_counts), 0.0))
            self._plant_work.append((0.0, float(point.position_counts),
                                     float(point.velocity_tenth_counts_per_s)))
            self._current = point
        else:
            if self._next is not None:
                self._current = self._next
            self._segment_end_s = at_s + self._current.time_ms * 1e-3
            self._plant_work.append((self._segment_end_s, float(point.position_counts),
                                     float(point.velocity_tenth_counts_per_s)))
            self._next = point
        self.record.executed.append((self._segment_end_s, point))

    def _finish_motion(self, t: float) -> None:
        self._held_counts = float(round(self._commanded_counts(t)))
        self._moving = False
        self._plant_work.append(None)


class SimulatedCopleyDrive(PvtDriveCore):
    """A Copley Accelnet on a pty (see the module docstring). Start with :meth:`start`."""

    FAULTS = FAULT_KINDS

    def __init__(
        self,
        params: ModelParams,
        *,
        counts_per_m: float = 1e6,
        baud: int = p.POWER_ON_BAUD,
        buffer_depth: int = 32,
        servo_rate_hz: float = 1000.0,
        origin_counts: int = 0,
        start_position_m: float = 0.0,
        saturate_current: bool = True,
    ) -> None:
        if baud not in p.SUPPORTED_BAUDS:
            raise ValueError(f"baud must be one of {p.SUPPORTED_BAUDS}, got {baud}")
        super().__init__(params, counts_per_m=counts_per_m, buffer_depth=buffer_depth,
                         servo_rate_hz=servo_rate_hz, origin_counts=origin_counts,
                         start_position_m=start_position_m, saturate_current=saturate_current)
        self.baud = baud
        self._desired_state = p.DESIRED_STATE_DISABLED
        self._trajectory_mode = 0
        self._latched = 0
        self._master = self._slave = -1
        self.port = ""

    # --- set-up ------------------------------------------------------------------

    def start(self) -> str:
        """Open the pty pair and start the drive; returns the port path to connect to."""
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no \r -> \n: a serial line, not a terminal
        self.port = os.ttyname(self._slave)
        self._start_threads(self._serve, self._servo)
        return self.port

    def close(self) -> None:
        """Stop the threads and close the pty."""
        self._stop_threads()
        for fd in (self._master, self._slave):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = -1

    def __enter__(self) -> SimulatedCopleyDrive:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def summary(self, *, full: bool = False) -> dict[str, object]:
        """What the drive is and did, as JSON-able data (``full``: every executed point)."""
        out: dict[str, object] = {"port": self.port, "baud": self.baud,
                                  "latched_faults": self._latched}
        out.update(self._common_summary(full=full))
        return out

    def _latch_fault(self) -> None:
        self._latched |= FOLLOWING_ERROR
        self._desired_state = p.DESIRED_STATE_DISABLED

    def _status(self) -> int:
        bits = 0
        if self._moving:
            bits |= p.EventStatus.IN_MOTION
        if self._latched:
            bits |= p.EventStatus.LATCHED_FAULT
        if self._desired_state == p.DESIRED_STATE_DISABLED:
            bits |= p.EventStatus.SOFTWARE_DISABLED
        return int(bits)

    # --- the serial side ------------------------------------------------------------

    def _serve(self) -> None:
        pending = b""
        line_clock = 0.0  # when the line is next free (the baud rate's pacing)
        while not self._stop.is_set():
            ready, _, _ = select.select([self._master], [], [], 0.05)
            if not ready:
                continue
            try:
                chunk = os.read(self._master, 4096)
            except OSError:  # no client on the slave side: wait for one
                time.sleep(0.01)
                continue
            arrived = time.monotonic()
            pending += chunk
            while p.LINE_END in pending:
                line, pending = pending.split(p.LINE_END, 1)
                # A command is there once its bytes have crossed the line at the baud rate.
                line_clock = max(line_clock, arrived) + p.transmission_s(len(line) + 1,
                                                                         self.baud)
                _sleep_until(line_clock)
                reply, new_baud = self._answer(line)
                if reply:
                    line_clock = max(line_clock, time.monotonic()) + p.transmission_s(
                        len(reply), self.baud)
                    _sleep_until(line_clock)
                    with contextlib.suppress(OSError):
                        os.write(self._master, reply)
                if new_baud:
                    self.baud = new_baud
            if len(pending) > p.MAX_LINE_BYTES:  # noise without an end: drop it
                pending = b""

    def _host_baud(self) -> int | None:
        """The rate the host set on its end of the line (the pty keeps its termios)."""
        try:
            speed = termios.tcgetattr(self._slave)[5]
        except (termios.error, OSError):
            return None
        return _TERMIOS_BAUDS.get(speed)

    def _answer(self, line: bytes) -> tuple[bytes, int]:
        """The reply to one command line (b"" for none) and a new baud rate (0: same)."""
        host = self._host_baud()
        if host is not None and host != self.baud:
            # On a cable the drive's UART would see framing errors, not a command.
            return b"", 0
        with self._lock:
            if self._stalled:
                return b"", 0
            self.record.commands += 1
            n = self.record.commands
            new_baud = 0
            try:
                reply, new_baud = self._execute(p.parse_command(line))
            except p.CommandParseError as exc:
                reply = p.error_reply(exc.code)
            if reply.startswith(b"e "):
                self.record.errors_sent.append(int(reply[2:-1]))
            for kind in ("stall", "drop_reply", "garble_reply"):
                at = self._faults.get(kind)
                if at is not None and n > at:
                    del self._faults[kind]
                    if kind == "stall":
                        self._stalled = True
                    return (GARBLE if kind == "garble_reply" else b""), 0
            return reply, new_baud

    def _execute(self, cmd: p.Command) -> tuple[bytes, int]:
        if self._moving:
            self._drive_step(self._now())
        if cmd.kind == "t":
            return self._trajectory(cmd.values[0]), 0
        assert cmd.register is not None
        if cmd.kind == "g":
            value = self._get(cmd.register)
            return (p.value_reply(value) if value is not None
                    else p.error_reply(p.E_UNKNOWN_VARIABLE)), 0
        return self._set(cmd.register, cmd.values)

    def _get(self, register: int) -> int | None:
        r = p.Register
        values = {
            r.ACTUAL_POSITION: lambda: self._actual[0],
            r.ACTUAL_VELOCITY: lambda: round(self._actual[1] * self.counts_per_m
                                             / p.VELOCITY_UNIT_COUNTS_PER_S),
            r.COMMANDED_POSITION: lambda: round(self._commanded_counts(self._now())),
            r.DESIRED_STATE: lambda: self._desired_state,
            r.EVENT_STATUS: self._status,
            r.LATCHED_FAULTS: lambda: self._latched,
            r.TRAJECTORY_MODE: lambda: self._trajectory_mode,
            r.BAUD_RATE: lambda: self.baud,
            r.PVT_BUFFER: lambda: self.buffer_depth - len(self._buffer),
        }
        getter = values.get(register)  # type: ignore[call-overload]
        return None if getter is None else int(getter())

    def _set(self, register: int, values: tuple[int, ...]) -> tuple[bytes, int]:
        r = p.Register
        ok = p.ok_reply()
        if register == r.PVT_BUFFER:
            return self._pvt(values), 0
        if len(values) != 1:
            return p.error_reply(p.E_TOO_MUCH_DATA), 0
        value = values[0]
        if register == r.DESIRED_STATE:
            if value not in (p.DESIRED_STATE_DISABLED, p.DESIRED_STATE_PROGRAMMED_POSITION):
                return p.error_reply(p.E_OUT_OF_RANGE), 0
            if value == p.DESIRED_STATE_DISABLED and self._moving:
                self._finish_motion(self._now())
            self._desired_state = value
            return ok, 0
        if register == r.LATCHED_FAULTS:
            self._latched &= ~value
            return ok, 0
        if register == r.TRAJECTORY_MODE:
            if self._moving:
                return p.error_reply(p.E_START_WHILE_MOVING), 0
            self._trajectory_mode = value
            return ok, 0
        if register == r.BAUD_RATE:
            if value not in p.SUPPORTED_BAUDS:
                return p.error_reply(p.E_OUT_OF_RANGE), 0
            return ok, value
        if self._get(register) is not None:
            return p.error_reply(p.E_READ_ONLY), 0
        return p.error_reply(p.E_UNKNOWN_VARIABLE), 0

    def _pvt(self, values: tuple[int, ...]) -> bytes:
        if len(values) == 1:
            if values[0] != p.PVT_CLEAR_BUFFER:
                return p.error_reply(p.E_OUT_OF_RANGE)
            if self._moving:
                return p.error_reply(p.E_START_WHILE_MOVING)
            self._buffer.clear()
            self._underflow = False
            return p.ok_reply()
        if self._underflow:
            return p.error_reply(p.E_BUFFER_UNDERFLOW)
        if self._trajectory_mode != p.PVT_MODE:
            return p.error_reply(p.E_BAD_TRAJECTORY_MODE)
        if len(values) not in (2, 3):
            return p.error_reply(p.E_TOO_MUCH_DATA)
        time_ms, position = values[0], values[1]
        velocity = values[2] if len(values) == 3 else 0
        if not 0 <= time_ms <= p.MAX_SEGMENT_MS:
            return p.error_reply(p.E_OUT_OF_RANGE)
        if len(self._buffer) >= self.buffer_depth:
            return p.error_reply(p.E_BUFFER_OVERFLOW)
        self._buffer.append(p.PvtPoint(time_ms, position, velocity))
        return p.ok_reply()

    def _trajectory(self, code: int) -> bytes:
        if code == 0:  # abort: hold where the command is now
            if self._moving:
                self._finish_motion(self._now())
            self._buffer.clear()
            return p.ok_reply()
        if code != 1:
            return p.error_reply(p.E_OUT_OF_RANGE)
        if self._moving:
            return p.error_reply(p.E_START_WHILE_MOVING)
        if self._desired_state != p.DESIRED_STATE_PROGRAMMED_POSITION or self._latched:
            return p.error_reply(p.E_ILLEGAL_MODE)
        if self._trajectory_mode != p.PVT_MODE:
            return p.error_reply(p.E_BAD_TRAJECTORY_MODE)
        if self._underflow or len(self._buffer) < 2 and not (
                self._buffer and self._buffer[0].time_ms == 0):
            return p.error_reply(p.E_BUFFER_UNDERFLOW)
        self._begin_motion()
        return p.ok_reply()


def _sleep_until(deadline: float) -> None:
    delay = deadline - time.monotonic()
    if delay > 0.0:
        time.sleep(delay)
