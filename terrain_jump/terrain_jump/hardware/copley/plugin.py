"""``copley``: the Copley Accelnet driver (ASCII over RS-232, or CANopen).

With ``transport: canopen`` every call goes to :class:`.canopen_driver.CanopenCopley`
(CiA 402 interpolated position mode, PVT segments on RPDO1, heartbeat); what
follows describes the serial transport.

Sequence, as in Copley's serial PVT example: configure opens the port at the
drive's power-on 9600 baud, switches both ends to ``baud`` with
``s r0x90 RATE`` and learns the PVT buffer's depth (free slots of the cleared
buffer); activate disables, clears latched faults and enables in programmed
position mode (``s r0x24 21``); prepare_motion clears the buffer, selects PVT
(``s r0xc8 3``) and latches the commanded position as the start; write sends
points as ``s r0x115 T P V`` with P = start + round((z_d - z_d(0)) *
counts_per_m) and V in 0.1 counts/s, T the duration of the segment that
starts at the point (0 on the last: the move ends there), as many as the
free-slot count (``g r0x115``) allows; start_motion is ``t 1``; an ``e CODE``
reply, a garbled reply or no reply within ``reply_timeout_s`` is an ERROR;
deactivate and emergency_stop abort (``t 0``) and disable (``s r0x24 0``).

A transition that cannot be done (a port that does not exist or is busy, no
drive answering, a latched fault that will not clear, no node on the CAN bus)
raises :class:`CopleyConfigError` with the reason: the component reports its
text and brings the plugin back to UNCONFIGURED through ``on_error`` (a bare
FAILURE would carry no reason). The drive's faults surface in
:meth:`CopleyDrive.buffer_status` (it raises :class:`DriveFaultError`, so the
streaming loop stops) and in :meth:`CopleyDrive.read` (ERROR, with the fault in
the state).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import NoReturn

from terrain_jump.hardware.copley import protocol as p
from terrain_jump.hardware.copley.canopen_driver import CanopenCopley
from terrain_jump.hardware.copley.errors import CopleyConfigError, DriveFaultError
from terrain_jump.hardware.copley.link import LinkCosts, SerialLinkBudget, check_serial_link
from terrain_jump.hardware.copley.serial_driver import SerialLink, SerialPortError
from terrain_jump.hardware.interface import (
    ActuatorState,
    BufferStatus,
    CallbackReturn,
    HardwarePlugin,
    LinkCheck,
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
from terrain_jump.plan import MAX_COMMAND_M

TRANSPORTS = ("serial", "canopen")
# No actuator speed of this robot comes near this (it bounds the digits of V on the wire).
MAX_SPEED_M_PER_S = 10.0
_READ_REGISTERS = (p.Register.ACTUAL_POSITION, p.Register.COMMANDED_POSITION,
                   p.Register.EVENT_STATUS)


class CopleyDrive(HardwarePlugin):
    """A Copley Accelnet over its RS-232 ASCII interface (see the module docstring)."""

    PARAMETERS = (
        ParameterSpec("transport", "serial", "How to reach the drive: serial (ASCII over "
                      "RS-232) or canopen (CiA 402 over a CAN bus)."),
        ParameterSpec("port", "", "Serial device of the drive (/dev/ttyUSB0, a pty path)."),
        ParameterSpec("baud", 115200, "[bit/s] Serial rate to run at (the port opens at the "
                      "drive's power-on 9600 and switches with r0x90).",
                      int_range=(9600, 115200)),
        ParameterSpec("can_interface", "virtual", "python-can interface (canopen transport)."),
        ParameterSpec("can_channel", "copley", "python-can channel (canopen transport)."),
        ParameterSpec("node_id", 1, "[-] CANopen node id of the drive (canopen transport).",
                      int_range=(1, 127)),
        ParameterSpec("bitrate", 1_000_000, "[bit/s] CAN bus bitrate (canopen transport; set "
                      "on socketcan-like interfaces, used by the link check on all).",
                      int_range=(10_000, 1_000_000)),
        ParameterSpec("heartbeat_ms", 20, "[ms] Heartbeat period the drive is set to produce "
                      "(0x1017; canopen transport).", int_range=(1, 1000)),
        ParameterSpec("heartbeat_timeout_s", 0.25, "[s] A heartbeat older than this is a "
                      "faulted drive (canopen transport).", float_range=(0.005, 10.0)),
        ParameterSpec("sdo_turnaround_s", 0.001, "[s] The drive's SDO reply latency the link "
                      "check assumes (canopen transport).", float_range=(0.0, 0.1)),
        ParameterSpec("bus_load", 0.0, "[-] Share of the CAN bus other nodes' traffic takes, "
                      "for the link check (canopen transport).", float_range=(0.0, 1.0)),
        ParameterSpec("counts_per_m", 1e6, "[counts/m] Encoder counts per metre of actuator "
                      "travel.", float_range=(1.0, 1e9)),
        # 10 ms: a 32-slot buffer then holds 320 ms, more than a loaded host's worst pause.
        ParameterSpec("segment_ms", 10, "[ms] PVT segment time the executor uses by default "
                      "(whole ms, 1-255).", int_range=(1, p.MAX_SEGMENT_MS)),
        ParameterSpec("reply_timeout_s", 0.2, "[s] How long to wait for a reply beyond its "
                      "bytes' time on the wire; longer is a drive that stopped answering.",
                      float_range=(0.005, 5.0)),
        ParameterSpec("max_write_s", 0.1, "[s] Wire time one write call may take (it sends "
                      "fewer points than free slots beyond it; below the watchdog).",
                      float_range=(0.001, 1.0)),
    )

    def __init__(self) -> None:
        self.last_message = ""
        self._link: SerialLink | None = None
        self._counts_per_m = 1e6
        self._segment_ms = 10
        self._max_write_s = 0.1
        self._baud = p.POWER_ON_BAUD
        self._depth = 32
        self._reset_motion()
        self._stopped = ""  # why an emergency stop happened ("" : none)
        self._last_read: tuple[float, int] | None = None
        self._can: CanopenCopley | None = None  # the CANopen transport, when configured so

    def _reset_motion(self) -> None:
        self._start_counts = 0
        self._z0_m: float | None = None
        self._schedule: SegmentSchedule | None = None
        self._motion_ms = 5
        self._sent = 0
        self._free = 0
        self._ended = False
        self._last_point: p.PvtPoint | None = None
        self._last_point_final = False
        self._started_at: float | None = None
        self._underruns = 0
        self._motion_done = False

    # --- lifecycle -----------------------------------------------------------------

    def _fail(self, message: str) -> NoReturn:
        self.last_message = message
        raise CopleyConfigError(message)

    def on_configure(self, config: PluginConfig) -> CallbackReturn:
        params = config.parameters
        transport = str(params.get("transport", "serial"))
        if transport == "canopen":
            can = CanopenCopley()
            try:
                returned = can.on_configure(config)
            finally:
                self.last_message = can.last_message
            self._can = can
            return returned
        if transport not in TRANSPORTS:
            self._fail(f"copley.transport must be one of {TRANSPORTS}, got "
                              f"{transport!r}")
        port = str(params.get("port", ""))
        if not port:
            self._fail("copley.port is empty: give the drive's serial device path")
        baud = int(params.get("baud", 115200))
        if baud not in p.SUPPORTED_BAUDS:
            self._fail(f"copley.baud must be one of {p.SUPPORTED_BAUDS}, got {baud}")
        self._counts_per_m = float(params.get("counts_per_m", 1e6))
        self._segment_ms = int(params.get("segment_ms", 10))
        self._max_write_s = float(params.get("max_write_s", 0.1))
        timeout_s = float(params.get("reply_timeout_s", 0.2))
        try:
            link = SerialLink(port, baud=p.POWER_ON_BAUD, reply_timeout_s=timeout_s)
        except SerialPortError as exc:
            self._fail(str(exc))
        try:
            self._connect(link, baud)
            link.command(p.set_command(p.Register.PVT_BUFFER, p.PVT_CLEAR_BUFFER))
            self._depth = link.command(p.get_command(p.Register.PVT_BUFFER)).value
        except p.CopleyProtocolError as exc:
            link.close()
            self._fail(f"the drive on {port} does not answer as a Copley drive: {exc}")
        self._link, self._baud = link, baud
        self.last_message = f"Copley drive on {port} at {baud} baud, {self._depth}-slot buffer"
        return CallbackReturn.SUCCESS

    def _connect(self, link: SerialLink, baud: int) -> None:
        """Find the drive at 9600 (power-on) or already at ``baud``; switch to ``baud``."""
        try:
            link.command(p.get_command(p.Register.EVENT_STATUS))
        except p.ReplyTimeoutError:
            if baud == p.POWER_ON_BAUD:
                raise
            link.set_baud(baud)  # a drive left at the rate by an earlier session
            link.command(p.get_command(p.Register.EVENT_STATUS))
        if link.baud != baud:
            link.command(p.set_command(p.Register.BAUD_RATE, baud))
            time.sleep(0.01)
            link.set_baud(baud)
            link.command(p.get_command(p.Register.EVENT_STATUS))

    def on_activate(self) -> CallbackReturn:
        if self._can is not None:
            return self._can.on_activate()
        link = self._require_link()
        try:
            link.command(p.set_command(p.Register.DESIRED_STATE, p.DESIRED_STATE_DISABLED))
            link.command(p.set_command(p.Register.LATCHED_FAULTS, p.ALL_FAULTS))
            link.command(p.set_command(p.Register.DESIRED_STATE,
                                       p.DESIRED_STATE_PROGRAMMED_POSITION))
            latched = link.command(p.get_command(p.Register.LATCHED_FAULTS)).value
        except p.CopleyProtocolError as exc:
            self._fail(f"enabling the drive failed: {exc}")
        if latched:
            self._disable_quietly()
            self._fail(f"the drive keeps a latched fault after clearing: "
                              f"{p.describe_faults(latched)} (r0xa4 = 0x{latched:x})")
        self._stopped = ""
        self._reset_motion()
        return CallbackReturn.SUCCESS

    def on_deactivate(self) -> CallbackReturn:
        if self._can is not None:
            return self._can.on_deactivate()
        link = self._require_link()
        try:
            link.command(p.trajectory_command(0))
            link.command(p.set_command(p.Register.DESIRED_STATE, p.DESIRED_STATE_DISABLED))
        except p.CopleyProtocolError as exc:
            self.last_message = f"could not disable the drive: {exc}"
            return CallbackReturn.ERROR
        self._reset_motion()
        return CallbackReturn.SUCCESS

    def on_cleanup(self) -> CallbackReturn:
        if self._can is not None:
            can, self._can = self._can, None
            return can.on_cleanup()
        self._close(back_to_power_on=True)
        return CallbackReturn.SUCCESS

    def on_shutdown(self) -> CallbackReturn:
        if self._can is not None:
            can, self._can = self._can, None
            return can.on_shutdown()
        self._disable_quietly()
        self._close(back_to_power_on=True)
        return CallbackReturn.SUCCESS

    def on_error(self) -> CallbackReturn:
        if self._can is not None:
            can, self._can = self._can, None
            return can.on_error()
        self._disable_quietly()
        self._close(back_to_power_on=False)
        return CallbackReturn.SUCCESS

    def _close(self, *, back_to_power_on: bool) -> None:
        link, self._link = self._link, None
        if link is None:
            return
        if back_to_power_on and link.baud != p.POWER_ON_BAUD:
            try:  # the next session finds the drive where a power cycle would leave it
                link.command(p.set_command(p.Register.BAUD_RATE, p.POWER_ON_BAUD))
            except p.CopleyProtocolError:
                pass
        link.close()

    def _disable_quietly(self) -> None:
        if self._link is None:
            return
        for line in (p.trajectory_command(0),
                     p.set_command(p.Register.DESIRED_STATE, p.DESIRED_STATE_DISABLED)):
            try:
                self._link.command(line, timeout_s=0.05)
            except p.CopleyProtocolError:
                pass

    def _require_link(self) -> SerialLink:
        if self._link is None:
            raise p.CopleyProtocolError("the copley plugin is not configured (no open port)")
        return self._link

    # --- state -----------------------------------------------------------------------

    def read(self) -> ReadResult:
        if self._can is not None:
            return self._can.read()
        link = self._require_link()
        try:
            position, commanded, status = (link.command(p.get_command(r)).value
                                           for r in _READ_REGISTERS)
            latched = (link.command(p.get_command(p.Register.LATCHED_FAULTS)).value
                       if status & p.EventStatus.LATCHED_FAULT else 0)
        except p.CopleyProtocolError as exc:
            return ReadResult(ReturnType.ERROR, str(exc))
        now = time.monotonic()
        velocity = 0.0
        if self._last_read is not None and now > self._last_read[0]:
            velocity = (position - self._last_read[1]) / (now - self._last_read[0])
        self._last_read = (now, position)
        in_motion = bool(status & p.EventStatus.IN_MOTION)
        fault = p.describe_faults(latched)
        state = ActuatorState(
            time_s=0.0 if self._started_at is None else now - self._started_at,
            position_m=self._to_m(position), velocity_m_per_s=velocity / self._counts_per_m,
            commanded_position_m=self._to_m(commanded), in_motion=in_motion, fault=fault)
        if fault:
            return ReadResult(ReturnType.ERROR, f"drive fault: {fault} (r0xa4 = 0x{latched:x})",
                              state)
        return ReadResult(ReturnType.OK, "", state)

    def _to_m(self, counts: int) -> float:
        """Drive counts in the plan's metres (relative to the start latched for the jump)."""
        z0 = 0.0 if self._z0_m is None else self._z0_m
        return float(z0 + (counts - self._start_counts) / self._counts_per_m)

    # --- motion --------------------------------------------------------------------------

    def segment_timing(self) -> SegmentTiming:
        if self._can is not None:
            return self._can.segment_timing()
        return SegmentTiming(default_s=self._segment_ms * 1e-3, min_s=1e-3,
                             max_s=p.MAX_SEGMENT_MS * 1e-3, quantum_s=1e-3)

    def buffer_status(self) -> BufferStatus:
        """Free slots (``g r0x115``) and the drive's status (``g r0xa0``): raises
        :class:`DriveFaultError` on a latched fault, the link's errors as they come."""
        if self._can is not None:
            return self._can.buffer_status()
        link = self._require_link()
        if not self._stopped and self._schedule is not None:
            self._free = link.command(p.get_command(p.Register.PVT_BUFFER)).value
            status = link.command(p.get_command(p.Register.EVENT_STATUS)).value
            if status & p.EventStatus.LATCHED_FAULT:
                latched = link.command(p.get_command(p.Register.LATCHED_FAULTS)).value
                raise DriveFaultError(f"drive fault: {p.describe_faults(latched)} "
                                      f"(r0xa4 = 0x{latched:x})")
            in_motion = bool(status & p.EventStatus.IN_MOTION)
            if self._started_at is not None and not in_motion and not self._motion_done:
                if self._ended and self._free == self._depth:
                    self._motion_done = True
                else:  # it stopped with points still to execute: its buffer ran dry
                    self._underruns = max(self._underruns, 1)
        fill = self._depth - self._free
        return BufferStatus(depth=self._depth, free_slots=self._free,
                            executed=max(0, self._sent - fill), underruns=self._underruns,
                            motion_done=self._motion_done)

    def link_budget(self, start_counts: int | None = None) -> SerialLinkBudget:
        """What a point and a pass of the loop cost on the wire at the configured rate."""
        big = abs(self._start_counts if start_counts is None else start_counts) + \
            math.ceil(MAX_COMMAND_M * self._counts_per_m)
        fast = math.ceil(MAX_SPEED_M_PER_S * self._counts_per_m / p.VELOCITY_UNIT_COUNTS_PER_S)
        segment = len(p.segment_command(p.MAX_SEGMENT_MS, -big, -fast)) + len(p.ok_reply())
        status_query = len(p.get_command(p.Register.EVENT_STATUS)) + len(
            p.value_reply(-(2**31)))
        # A pass of the executor's loop: two buffer_status calls (free slots and status
        # each) around the write, and one read (positions and status).
        poll = 2 * (len(p.get_command(p.Register.PVT_BUFFER)) + len(p.value_reply(self._depth))
                    + status_query)
        read = sum(len(p.get_command(r)) for r in _READ_REGISTERS[:2]) + 2 * len(
            p.value_reply(-big)) + status_query
        seg_s = p.transmission_s(segment, self._baud)
        return SerialLinkBudget(self._baud, self._depth, segment, poll + read,
                                max(1, int(self._max_write_s / seg_s)))

    def link_costs(self) -> LinkCosts:
        """The configured transport's link costs (serial bytes or CAN frames), for
        :func:`.link.shortest_segment_ms` and benchmarks."""
        if self._can is not None:
            return self._can.link_budget()
        return self.link_budget()

    def check_link(self, schedule: SegmentSchedule) -> LinkCheck:
        if self._can is not None:
            return self._can.check_link(schedule)
        ms = schedule.segment_duration_s * 1e3
        if not self.segment_timing().accepts(schedule.segment_duration_s):
            return LinkCheck(False, f"a Copley PVT segment lasts a whole 1-{p.MAX_SEGMENT_MS} "
                             f"ms, the plan asks for {ms:g} ms",
                             required_segments_per_s=schedule.segments_per_s)
        start = self._start_counts
        if self._link is not None:
            try:
                start = self._link.command(p.get_command(p.Register.COMMANDED_POSITION)).value
            except p.CopleyProtocolError as exc:
                return LinkCheck(False, f"cannot check the link: {exc}")
        return check_serial_link(schedule, self.link_budget(start))

    def prepare_motion(self, schedule: SegmentSchedule) -> Result:
        if self._can is not None:
            return self._can.prepare_motion(schedule)
        if self._stopped:
            return Result.error(f"stopped ({self._stopped}): deactivate first")
        check = self.check_link(schedule)
        if not check.ok:
            return Result.error(check.message)
        link = self._require_link()
        self._reset_motion()
        try:
            link.command(p.set_command(p.Register.PVT_BUFFER, p.PVT_CLEAR_BUFFER))
            link.command(p.set_command(p.Register.TRAJECTORY_MODE, p.PVT_MODE))
            self._start_counts = link.command(p.get_command(p.Register.COMMANDED_POSITION)).value
            self._free = link.command(p.get_command(p.Register.PVT_BUFFER)).value
        except p.CopleyProtocolError as exc:
            return Result.error(str(exc))
        self._schedule = schedule
        self._motion_ms = round(schedule.segment_duration_s * 1e3)
        return Result.success()

    def write(self, segments: Sequence[Segment]) -> WriteResult:
        if self._can is not None:
            return self._can.write(segments)
        if self._stopped:
            return WriteResult(ReturnType.ERROR, f"stopped ({self._stopped})")
        if self._schedule is None:
            return WriteResult(ReturnType.ERROR, "write before prepare_motion")
        link = self._require_link()
        budget = self.link_budget()
        take = min(len(segments), self._free, budget.max_batch)
        accepted = 0
        last_index = self._schedule.segment_count - 1
        for segment in segments[:take]:
            if self._stopped:  # an emergency stop came from another thread mid-write
                return WriteResult(ReturnType.ERROR, f"stopped ({self._stopped})", accepted)
            if self._z0_m is None:
                if segment.index != 0:
                    return WriteResult(ReturnType.ERROR, f"the first segment written must be "
                                       f"point 0, got point {segment.index}", accepted)
                self._z0_m = float(segment.position_m)
            final = segment.index >= last_index
            point = p.PvtPoint(
                0 if final else self._motion_ms,
                self._start_counts + round((segment.position_m - self._z0_m)
                                           * self._counts_per_m),
                round(segment.velocity_m_per_s * self._counts_per_m
                      / p.VELOCITY_UNIT_COUNTS_PER_S))
            try:
                link.command(p.segment_command(point.time_ms, point.position_counts,
                                               point.velocity_tenth_counts_per_s))
            except p.CopleyProtocolError as exc:
                return WriteResult(ReturnType.ERROR, f"point {segment.index}: {exc}", accepted)
            accepted += 1
            self._sent += 1
            self._free -= 1
            self._last_point, self._last_point_final = point, final
        return WriteResult(ReturnType.OK, "", accepted)

    def start_motion(self) -> Result:
        if self._can is not None:
            return self._can.start_motion()
        if self._stopped:
            return Result.error(f"stopped ({self._stopped})")
        try:
            self._require_link().command(p.trajectory_command(1))
        except p.CopleyProtocolError as exc:
            return Result.error(str(exc))
        self._started_at = time.monotonic()
        return Result.success()

    def end_motion(self) -> Result:
        if self._can is not None:
            return self._can.end_motion()
        if self._last_point is not None and not self._last_point_final:
            # The move ends on a point with T = 0: repeat the last one so marked.
            last = self._last_point
            try:
                self._require_link().command(p.segment_command(
                    0, last.position_counts, 0))
            except p.CopleyProtocolError as exc:
                return Result.error(f"ending the move: {exc}")
            self._sent += 1
            self._last_point_final = True
        self._ended = True
        return Result.success()

    def emergency_stop(self, reason: str) -> Result:
        if self._can is not None:
            return self._can.emergency_stop(reason)
        self._stopped = reason or "emergency stop"
        link = self._link
        if link is None:
            return Result.success()
        lines = (p.trajectory_command(0),
                 p.set_command(p.Register.DESIRED_STATE, p.DESIRED_STATE_DISABLED))
        try:
            for line in lines:
                if link.try_command(line, timeout_s=0.05, lock_timeout_s=0.02) is None:
                    break  # another call holds the line: stop it anyway (below)
            else:
                return Result.success()
        except p.CopleyProtocolError as exc:
            return Result.error(f"emergency stop sent, the drive did not confirm: {exc}")
        for line in lines:  # another call holds the line: stop it anyway
            link.blind_write(line)
        return Result.success()
