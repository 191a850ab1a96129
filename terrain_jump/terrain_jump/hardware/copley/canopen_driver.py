"""The ``copley`` plugin's CANopen transport: CiA 402 interpolated position mode, PVT.

:class:`CanopenCopley` does what the serial transport does (:mod:`.plugin`),
over a CAN bus with the ``canopen`` library on python-can:

* configure joins the bus (``can_interface``, ``can_channel``, ``bitrate``),
  reads the device type (0x1000: no reply is "no drive on the bus"), makes the
  drive produce a heartbeat every ``heartbeat_ms`` and waits for it, maps RPDO1
  to Copley's IP move segment object (0x2010), starts the node (NMT
  OPERATIONAL) and learns the buffer's depth (free slots of the cleared buffer,
  0x2012 bits 16-23);
* activate resets a fault, walks the CiA 402 state machine (shutdown, switch
  on, enable operation: controlword 0x6040, checked on the statusword 0x6041)
  and selects mode 7, interpolated position (0x6060, checked on 0x6061), with
  sub-mode -2, PVT (0x60C0);
* prepare_motion checks the bus budget (:mod:`.can_link`), clears the buffer
  and latches the position demand (0x6062) as the start; write sends points as
  RPDO1 frames (increments of ``round((z_d - z_d(0)) * counts_per_m)``,
  velocities in counts/s, sequence-numbered) up to the free slots;
  start_motion raises controlword bit 4;
* buffer_status reads 0x2012 and the statusword: a FAULT state (which fault:
  0x603F), a buffer error (sequence, overflow) or a heartbeat older than
  ``heartbeat_timeout_s`` raises, so the streaming loop stops;
* deactivate and emergency_stop stop the move and power the drive down; an
  emergency stop that finds the SDO channel busy sends its controlword frame
  without waiting (as the serial transport writes blind).

Every SDO exchange waits at most ``reply_timeout_s`` and is not retried: a
missing reply is an error (:class:`.errors.CanLinkError`).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import NoReturn, TypeVar

import can
import canopen
from canopen.nmt import NmtError
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from terrain_jump.hardware.copley import canopen_od as cod
from terrain_jump.hardware.copley.can_link import CanLinkBudget, check_can_link
from terrain_jump.hardware.copley.errors import CanLinkError, CopleyConfigError, DriveFaultError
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

T = TypeVar("T")
STATE_POLLS = 20  # statusword reads allowed for a state transition to show
STATE_POLL_S = 0.005
NMT_OPERATIONAL = 5  # the heartbeat's state byte


class CanopenCopley(HardwarePlugin):
    """A Copley drive over CANopen (see the module docstring); :class:`.plugin.CopleyDrive`
    hands its calls here when ``transport`` is ``canopen``."""

    def __init__(self) -> None:
        self.last_message = ""
        self._network: canopen.Network | None = None
        self._node: canopen.RemoteNode | None = None
        self._sdo_lock = threading.Lock()
        self._where = ""
        self._bitrate = 1_000_000
        self._counts_per_m = 1e6
        self._segment_ms = 10
        self._max_write_s = 0.1
        self._heartbeat_ms = 20
        self._heartbeat_timeout_s = 0.25
        self._sdo_turnaround_s = 0.001
        self._bus_load = 0.0
        self._depth = 32
        self._last_heartbeat: float | None = None
        self._heartbeat_state: int | None = None
        self._heartbeat_seen = threading.Event()
        self._stopped = ""
        self._last_read: tuple[float, int] | None = None
        self._reset_motion()

    def _reset_motion(self) -> None:
        self._start_counts = 0
        self._z0_m: float | None = None
        self._schedule: SegmentSchedule | None = None
        self._motion_ms = 10
        self._sequence = 0
        self._last_counts = 0
        self._sent = 0
        self._free = 0
        self._executed = 0
        self._ended = False
        self._last_final = True
        self._started_at: float | None = None
        self._underruns = 0
        self._motion_done = False

    # --- SDO, with one lock and no retry --------------------------------------------------

    def _sdo(self, what: str, call: Callable[[], T]) -> T:
        with self._sdo_lock:
            return self._sdo_locked(what, call)

    def _sdo_locked(self, what: str, call: Callable[[], T]) -> T:
        try:
            return call()
        except SdoCommunicationError as exc:
            raise CanLinkError(f"no SDO reply from CANopen node {self._node_id} on "
                               f"{self._where} to {what} ({exc})") from None
        except SdoAbortedError as exc:
            raise CanLinkError(f"CANopen node {self._node_id} refused {what}: {exc}") from None
        except can.CanError as exc:
            raise CanLinkError(f"CAN bus error on {self._where} during {what}: {exc}") from None

    @property
    def _node_id(self) -> int:
        return self._node.id if self._node is not None else 0

    def _require_node(self) -> canopen.RemoteNode:
        if self._node is None:
            raise CanLinkError("the copley plugin is not configured (not on a CAN bus)")
        return self._node

    def _get(self, index: int, subindex: int = 0) -> int:
        node = self._require_node()
        variable = node.sdo[index] if not subindex else node.sdo[index][subindex]
        return int(self._sdo(f"reading 0x{index:04X}:{subindex:02X}",
                             lambda: variable.raw))

    def _set(self, index: int, value: int | bytes, subindex: int = 0) -> None:
        node = self._require_node()
        variable = node.sdo[index] if not subindex else node.sdo[index][subindex]
        shown = value.hex() if isinstance(value, bytes) else value

        def write() -> None:
            variable.raw = value

        self._sdo(f"writing 0x{index:04X}:{subindex:02X} = {shown}", write)

    # --- lifecycle ---------------------------------------------------------------------

    def _fail(self, message: str) -> NoReturn:
        self.last_message = message
        raise CopleyConfigError(message)

    def on_configure(self, config: PluginConfig) -> CallbackReturn:
        params = config.parameters
        interface = str(params.get("can_interface", "virtual"))
        channel = str(params.get("can_channel", "copley"))
        node_id = int(params.get("node_id", 1))
        self._bitrate = int(params.get("bitrate", 1_000_000))
        self._counts_per_m = float(params.get("counts_per_m", 1e6))
        self._segment_ms = int(params.get("segment_ms", 10))
        self._max_write_s = float(params.get("max_write_s", 0.1))
        self._heartbeat_ms = int(params.get("heartbeat_ms", 20))
        self._heartbeat_timeout_s = float(params.get("heartbeat_timeout_s", 0.25))
        self._sdo_turnaround_s = float(params.get("sdo_turnaround_s", 0.001))
        self._bus_load = float(params.get("bus_load", 0.0))
        timeout_s = float(params.get("reply_timeout_s", 0.2))
        if self._heartbeat_timeout_s <= 2e-3 * self._heartbeat_ms:
            self._fail(f"copley.heartbeat_timeout_s ({self._heartbeat_timeout_s} s) must be "
                       f"longer than two heartbeats ({2 * self._heartbeat_ms} ms)")
        self._where = f"CAN interface {interface!r} channel {channel!r}"
        try:
            network = cod.connect_bus(interface, channel, self._bitrate)
        except (can.CanError, OSError, ValueError, ImportError, NotImplementedError) as exc:
            self._fail(f"cannot open {self._where}: {exc}")
        node = canopen.RemoteNode(node_id, cod.object_dictionary(node_id))
        node.sdo.RESPONSE_TIMEOUT = timeout_s
        node.sdo.MAX_RETRIES = 1  # one attempt: a lost reply is an error, not a retry
        network.add_node(node)
        node.nmt.add_heartbeat_callback(self._on_heartbeat)
        self._network, self._node = network, node
        try:
            self._join(node_id, timeout_s)
        except CopleyConfigError:
            self._close()
            raise
        self.last_message = (f"Copley drive, CANopen node {node_id} on {self._where} at "
                             f"{self._bitrate} bit/s, {self._depth}-slot buffer")
        return CallbackReturn.SUCCESS

    def _join(self, node_id: int, timeout_s: float) -> None:
        node = self._require_node()
        try:
            device_type = self._get(cod.DEVICE_TYPE)
        except CanLinkError:
            self._fail(f"no CANopen node {node_id} answers on {self._where}: no reply to "
                       f"an SDO read of 0x1000 (device type) within {timeout_s:g} s; check "
                       f"that the drive is powered, its node id is {node_id} and the bus "
                       f"runs at {self._bitrate} bit/s")
        if device_type & 0xFFFF != cod.DEVICE_TYPE_SERVO & 0xFFFF:
            self._fail(f"CANopen node {node_id} is not a CiA 402 drive (device type "
                       f"0x{device_type:08x})")
        try:
            self._heartbeat_seen.clear()
            self._set(cod.HEARTBEAT_PRODUCER, self._heartbeat_ms)
            if not self._heartbeat_seen.wait(self._heartbeat_timeout_s):
                self._fail(f"CANopen node {node_id} sends no heartbeat within "
                           f"{self._heartbeat_timeout_s:g} s of setting 0x1017 to "
                           f"{self._heartbeat_ms} ms")
            cob = cod.RPDO1_BASE + node_id
            self._set(cod.RPDO1_COMMUNICATION, cob | cod.RPDO_NOT_VALID, 1)
            self._set(cod.RPDO1_MAPPING, 0, 0)
            self._set(cod.RPDO1_MAPPING, cod.SEGMENT_MAPPING, 1)
            self._set(cod.RPDO1_MAPPING, 1, 0)
            self._set(cod.RPDO1_COMMUNICATION, cod.ASYNCHRONOUS, 2)
            self._set(cod.RPDO1_COMMUNICATION, cob, 1)
            node.nmt.state = "OPERATIONAL"
            self._await_operational(node_id)
            self._set(cod.IP_SEGMENT, bytes([cod.BufferCommand.CLEAR]))
            self._depth = cod.BufferState.decode(self._get(cod.IP_BUFFER_STATUS)).free_slots
        except (CanLinkError, NmtError, can.CanError) as exc:
            self._fail(f"setting up CANopen node {node_id} failed: {exc}")
        if self._depth < 2:
            self._fail(f"CANopen node {node_id} reports {self._depth} free PVT slots")

    def _await_operational(self, node_id: int) -> None:
        """Wait until a heartbeat shows NMT OPERATIONAL (the one before the start command
        still shows PRE-OPERATIONAL)."""
        deadline = time.monotonic() + self._heartbeat_timeout_s
        while self._heartbeat_state != NMT_OPERATIONAL:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                self._fail(f"CANopen node {node_id} does not report NMT OPERATIONAL in its "
                           f"heartbeat (state {self._heartbeat_state}) within "
                           f"{self._heartbeat_timeout_s:g} s of the start command")
            self._heartbeat_seen.clear()
            self._heartbeat_seen.wait(remaining)

    def _on_heartbeat(self, state: int) -> None:
        self._last_heartbeat = time.monotonic()
        self._heartbeat_state = state
        self._heartbeat_seen.set()

    def on_activate(self) -> CallbackReturn:
        self._require_node()
        try:
            state = cod.decode_state(self._get(cod.STATUSWORD))
            if state is cod.State.FAULT:
                self._set(cod.CONTROLWORD, cod.Control.DISABLE_VOLTAGE)
                self._set(cod.CONTROLWORD, cod.Control.FAULT_RESET)
                if cod.decode_state(self._get(cod.STATUSWORD)) is cod.State.FAULT:
                    code = self._get(cod.ERROR_CODE)
                    self._fail(f"the drive keeps its fault after a fault reset: "
                               f"{cod.error_code_meaning(code)} (0x603F = 0x{code:04x})")
            for command, wanted in ((cod.Control.SHUTDOWN, cod.State.READY_TO_SWITCH_ON),
                                    (cod.Control.SWITCH_ON, cod.State.SWITCHED_ON),
                                    (cod.Control.ENABLE_OPERATION,
                                     cod.State.OPERATION_ENABLED)):
                self._set(cod.CONTROLWORD, command)
                self._await_state(wanted, command)
            self._set(cod.MODES_OF_OPERATION, cod.MODE_INTERPOLATED_POSITION)
            self._set(cod.IP_SUB_MODE, cod.SUB_MODE_PVT)
            shown = self._get(cod.MODES_OF_OPERATION_DISPLAY)
        except CanLinkError as exc:
            self._disable_quietly()
            self._fail(f"enabling the drive failed: {exc}")
        if shown != cod.MODE_INTERPOLATED_POSITION:
            self._disable_quietly()
            self._fail(f"the drive shows mode {shown} (0x6061) after selecting 7, "
                       f"interpolated position")
        self._stopped = ""
        self._reset_motion()
        return CallbackReturn.SUCCESS

    def _await_state(self, wanted: cod.State, command: cod.Control) -> None:
        word = 0
        for _ in range(STATE_POLLS):
            word = self._get(cod.STATUSWORD)
            if cod.decode_state(word) is wanted:
                return
            time.sleep(STATE_POLL_S)
        self._disable_quietly()
        self._fail(f"the drive did not reach {wanted.name} after {command.name} "
                   f"(controlword 0x{int(command):04x}): statusword 0x{word:04x} shows "
                   f"{cod.decode_state(word).name}")

    def on_deactivate(self) -> CallbackReturn:
        self._require_node()
        try:
            self._set(cod.CONTROLWORD, cod.Control.ENABLE_OPERATION)  # bit 4 off: halt
            self._set(cod.CONTROLWORD, cod.Control.SHUTDOWN)  # power off
        except CanLinkError as exc:
            try:  # a faulted drive takes no ENABLE_OPERATION: powering off is what counts
                self._set(cod.CONTROLWORD, cod.Control.DISABLE_VOLTAGE)
            except CanLinkError:
                self.last_message = f"could not disable the drive: {exc}"
                return CallbackReturn.ERROR
        self._reset_motion()
        return CallbackReturn.SUCCESS

    def on_cleanup(self) -> CallbackReturn:
        self._close()
        return CallbackReturn.SUCCESS

    def on_shutdown(self) -> CallbackReturn:
        self._disable_quietly()
        self._close()
        return CallbackReturn.SUCCESS

    def on_error(self) -> CallbackReturn:
        self._disable_quietly()
        self._close()
        return CallbackReturn.SUCCESS

    def _disable_quietly(self) -> None:
        if self._node is None:
            return
        try:
            self._set(cod.CONTROLWORD, cod.Control.DISABLE_VOLTAGE)
        except CanLinkError:
            pass

    def _close(self) -> None:
        network, self._network, self._node = self._network, None, None
        if network is not None:
            try:
                network.disconnect()
            except (can.CanError, OSError):
                pass

    # --- state -----------------------------------------------------------------------

    def _heartbeat_problem(self) -> str:
        """Why the heartbeat says the drive is not there ("" : it is)."""
        last = self._last_heartbeat
        age = math.inf if last is None else time.monotonic() - last
        if age > self._heartbeat_timeout_s:
            return (f"no heartbeat from CANopen node {self._node_id} for "
                    f"{'ever' if last is None else f'{age:.3f} s'} (consumer timeout "
                    f"{self._heartbeat_timeout_s:g} s): the drive is treated as faulted")
        if self._heartbeat_state is not None and self._heartbeat_state != NMT_OPERATIONAL:
            return (f"CANopen node {self._node_id} left NMT OPERATIONAL (heartbeat state "
                    f"{self._heartbeat_state}): it reset or was stopped")
        return ""

    def _fault_text(self, statusword: int) -> str:
        code = self._get(cod.ERROR_CODE)
        return (f"drive fault: {cod.error_code_meaning(code)} (0x603F = 0x{code:04x}, "
                f"statusword 0x{statusword:04x})")

    def read(self) -> ReadResult:
        try:
            word = self._get(cod.STATUSWORD)
            position = self._get(cod.POSITION_ACTUAL)
            commanded = self._get(cod.POSITION_DEMAND)
            velocity = self._get(cod.VELOCITY_ACTUAL)
            faulted = cod.decode_state(word) is cod.State.FAULT
            fault = self._fault_text(word) if faulted else self._heartbeat_problem()
        except CanLinkError as exc:
            return ReadResult(ReturnType.ERROR, str(exc))
        now = time.monotonic()
        self._last_read = (now, position)
        state = ActuatorState(
            time_s=0.0 if self._started_at is None else now - self._started_at,
            position_m=self._to_m(position), velocity_m_per_s=velocity / self._counts_per_m,
            commanded_position_m=self._to_m(commanded),
            in_motion=bool(word & cod.STATUS_IP_MODE_ACTIVE), fault=fault)
        if fault:
            return ReadResult(ReturnType.ERROR, fault, state)
        return ReadResult(ReturnType.OK, "", state)

    def _to_m(self, counts: int) -> float:
        z0 = 0.0 if self._z0_m is None else self._z0_m
        return float(z0 + (counts - self._start_counts) / self._counts_per_m)

    # --- motion ----------------------------------------------------------------------------

    def segment_timing(self) -> SegmentTiming:
        return SegmentTiming(default_s=self._segment_ms * 1e-3, min_s=1e-3,
                             max_s=cod.MAX_SEGMENT_MS * 1e-3, quantum_s=1e-3)

    def link_budget(self) -> CanLinkBudget:
        """What a point and a pass of the loop cost on the bus at the configured rate."""
        seg_s = cod.SEGMENT_FRAME_BITS / self._bitrate
        return CanLinkBudget(self._bitrate, self._depth, max(1, int(self._max_write_s / seg_s)),
                             sdo_turnaround_s=self._sdo_turnaround_s,
                             heartbeat_ms=self._heartbeat_ms, bus_load=self._bus_load)

    def check_link(self, schedule: SegmentSchedule) -> LinkCheck:
        ms = schedule.segment_duration_s * 1e3
        if not self.segment_timing().accepts(schedule.segment_duration_s):
            return LinkCheck(False, f"a Copley PVT segment lasts a whole 1-{cod.MAX_SEGMENT_MS}"
                             f" ms, the plan asks for {ms:g} ms",
                             required_segments_per_s=schedule.segments_per_s)
        return check_can_link(schedule, self.link_budget())

    def buffer_status(self) -> BufferStatus:
        """Free slots and errors (0x2012) and the statusword: raises
        :class:`.errors.DriveFaultError` on a fault or a lost heartbeat, and
        :class:`.errors.CanLinkError` on a buffer error or a missing reply."""
        if not self._stopped and self._schedule is not None:
            problem = self._heartbeat_problem()
            if problem:
                raise DriveFaultError(problem)
            buffer = cod.BufferState.decode(self._get(cod.IP_BUFFER_STATUS))
            word = self._get(cod.STATUSWORD)
            if cod.decode_state(word) is cod.State.FAULT:
                raise DriveFaultError(self._fault_text(word))
            hard = buffer.flags & (cod.BufferFlag.SEQUENCE_ERROR | cod.BufferFlag.OVERFLOW)
            if hard:
                raise CanLinkError(f"the drive's PVT buffer reports "
                                   f"{cod.BufferState(0, 0, hard, 0).describe_errors()} "
                                   f"(0x2012 = 0x{buffer.encode():08x}) after {self._sent} "
                                   f"points sent")
            self._free = buffer.free_slots
            self._executed = buffer.executed
            moving = bool(word & cod.STATUS_IP_MODE_ACTIVE)
            if self._started_at is not None and not moving and not self._motion_done:
                if self._ended and self._free == self._depth and not (
                        buffer.flags & cod.BufferFlag.UNDERFLOW):
                    self._motion_done = True
                else:  # it stopped with points still to execute: its buffer ran dry
                    self._underruns = max(self._underruns, 1)
        fill = self._depth - self._free
        return BufferStatus(depth=self._depth, free_slots=self._free,
                            executed=max(0, self._sent - fill), underruns=self._underruns,
                            motion_done=self._motion_done)

    def prepare_motion(self, schedule: SegmentSchedule) -> Result:
        if self._stopped:
            return Result.error(f"stopped ({self._stopped}): deactivate first")
        check = self.check_link(schedule)
        if not check.ok:
            return Result.error(check.message)
        problem = self._heartbeat_problem()
        if problem:
            return Result.error(problem)
        self._reset_motion()
        try:
            self._set(cod.IP_SEGMENT, bytes([cod.BufferCommand.CLEAR]))
            self._start_counts = self._get(cod.POSITION_DEMAND)
            self._free = cod.BufferState.decode(self._get(cod.IP_BUFFER_STATUS)).free_slots
        except CanLinkError as exc:
            return Result.error(str(exc))
        self._last_counts = self._start_counts
        self._schedule = schedule
        self._motion_ms = round(schedule.segment_duration_s * 1e3)
        return Result.success()

    def _send_segment(self, segment: cod.CanSegment) -> None:
        network, node = self._network, self._require_node()
        if network is None:
            raise CanLinkError("not on a CAN bus")
        try:
            network.send_message(cod.RPDO1_BASE + node.id, segment.encode())
        except can.CanError as exc:
            raise CanLinkError(f"CAN bus error on {self._where} sending a segment: {exc}") \
                from None

    def write(self, segments: Sequence[Segment]) -> WriteResult:
        if self._stopped:
            return WriteResult(ReturnType.ERROR, f"stopped ({self._stopped})")
        if self._schedule is None:
            return WriteResult(ReturnType.ERROR, "write before prepare_motion")
        take = min(len(segments), self._free, self.link_budget().max_batch)
        last_index = self._schedule.segment_count - 1
        accepted = 0
        for segment in segments[:take]:
            if self._stopped:
                return WriteResult(ReturnType.ERROR, f"stopped ({self._stopped})", accepted)
            if self._z0_m is None:
                if segment.index != 0:
                    return WriteResult(ReturnType.ERROR, f"the first segment written must be "
                                       f"point 0, got point {segment.index}", accepted)
                self._z0_m = float(segment.position_m)
            final = segment.index >= last_index
            counts = self._start_counts + round((segment.position_m - self._z0_m)
                                                * self._counts_per_m)
            frame = cod.CanSegment(self._sequence, 0 if final else self._motion_ms,
                                   counts - self._last_counts,
                                   round(segment.velocity_m_per_s * self._counts_per_m))
            try:
                self._send_segment(frame)
            except (cod.SegmentFormatError, CanLinkError) as exc:
                return WriteResult(ReturnType.ERROR, f"point {segment.index}: {exc}", accepted)
            self._sequence = (self._sequence + 1) % cod.SEQUENCE_MODULO
            self._last_counts = counts
            self._last_final = final
            accepted += 1
            self._sent += 1
            self._free -= 1
        return WriteResult(ReturnType.OK, "", accepted)

    def start_motion(self) -> Result:
        if self._stopped:
            return Result.error(f"stopped ({self._stopped})")
        try:
            self._set(cod.CONTROLWORD, cod.Control.ENABLE_OPERATION | cod.Control.ENABLE_IP_MOVE)
        except CanLinkError as exc:
            return Result.error(f"starting the move: {exc}")
        self._started_at = time.monotonic()
        return Result.success()

    def end_motion(self) -> Result:
        if self._sent and not self._last_final:
            # The move ends on a point with T = 0: repeat the last one so marked.
            try:
                self._send_segment(cod.CanSegment(self._sequence, 0, 0, 0))
            except CanLinkError as exc:
                return Result.error(f"ending the move: {exc}")
            self._sequence = (self._sequence + 1) % cod.SEQUENCE_MODULO
            self._sent += 1
            self._last_final = True
        self._ended = True
        return Result.success()

    def emergency_stop(self, reason: str) -> Result:
        self._stopped = reason or "emergency stop"
        node, network = self._node, self._network
        if node is None or network is None:
            return Result.success()
        if self._sdo_lock.acquire(timeout=0.02):
            try:
                self._sdo_locked("the emergency stop (controlword quick stop)",
                                 lambda: setattr(node.sdo[cod.CONTROLWORD], "raw",
                                                 int(cod.Control.QUICK_STOP)))
                return Result.success()
            except CanLinkError as exc:
                return Result.error(f"emergency stop sent, the drive did not confirm: {exc}")
            finally:
                self._sdo_lock.release()
        # Another call holds the SDO channel: send the controlword write without waiting
        # (an expedited SDO download of 2 bytes, CiA 301), as the serial link writes blind.
        frame = bytes([0x2B, cod.CONTROLWORD & 0xFF, cod.CONTROLWORD >> 8, 0x00,
                       int(cod.Control.QUICK_STOP), 0x00, 0x00, 0x00])
        try:
            network.send_message(0x600 + node.id, frame)
        except can.CanError as exc:
            return Result.error(f"emergency stop not sent: {exc}")
        return Result.success()
