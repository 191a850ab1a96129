"""A simulated Copley drive on a CAN bus: CiA 402 over CANopen, a PVT buffer, the plant.

:class:`CanopenSimulatedDrive` is a ``canopen.LocalNode`` (the canopen
library's own slave side) serving the objects of :mod:`.canopen_od` on a
python-can bus: ``virtual`` (nodes in one process), ``udp_multicast`` (across
processes on this machine) or ``socketcan`` on ``vcan0``. Its PVT buffer, clock,
trajectory generator and plant are the serial drive's
(:class:`.drive_sim.PvtDriveCore`): only the transport differs.

The drive follows the CiA 402 state machine on its controlword (shutdown,
switch on, enable operation, quick stop, disable voltage, fault reset), takes
PVT segments on RPDO1 (as mapped in 0x1600) only while NMT OPERATIONAL, in
mode 7 with sub-mode -2 and in sequence, starts a move when controlword bit 4
rises in OPERATION ENABLED and reports its buffer in 0x2012. Refused SDO
writes get CiA 301 abort codes (0x08000022: not in this device state;
0x06090030: value out of range). It produces a heartbeat at the period the
host writes to 0x1017.

Faults to test a driver with (:meth:`inject`): ``fault`` (a following error
after N more points taken: FAULT state, 0x603F = 0x8611, an EMCY frame, motion
stops), ``drop_sdo_reply`` (the SDO reply after N more is never sent),
``stop_heartbeat`` (after N more SDO replies the heartbeat stops for good,
SDO still answers) and ``stall`` (after N more replies the drive goes silent:
no SDO replies, no heartbeat, RPDOs ignored).
"""

from __future__ import annotations

from typing import Any

import canopen
from canopen.sdo import SdoAbortedError, SdoServer

from terrain_jump.hardware.copley import canopen_od as cod
from terrain_jump.hardware.copley import protocol as p
from terrain_jump.hardware.copley.drive_sim import PvtDriveCore
from terrain_jump.params import ModelParams

CAN_FAULT_KINDS = ("fault", "drop_sdo_reply", "stop_heartbeat", "stall")
ABORT_DEVICE_STATE = 0x08000022
ABORT_VALUE_RANGE = 0x06090030
NMT_OPERATIONAL = "OPERATIONAL"


class _SimSdoServer(SdoServer):
    """The library's SDO server, whose replies the drive may drop (injected faults)."""

    def __init__(self, drive: CanopenSimulatedDrive, node: canopen.LocalNode) -> None:
        super().__init__(0x600 + node.id, 0x580 + node.id, node)
        self._drive = drive

    def send_response(self, response: bytes) -> None:
        if self._drive._reply_goes_out():
            super().send_response(response)


class CanopenSimulatedDrive(PvtDriveCore):
    """A Copley drive as a CANopen node (see the module docstring). Start with :meth:`start`."""

    FAULTS = CAN_FAULT_KINDS

    def __init__(
        self,
        params: ModelParams,
        *,
        node_id: int = 1,
        can_interface: str = "virtual",
        can_channel: str = "copley",
        bitrate: int = 1_000_000,
        counts_per_m: float = 1e6,
        buffer_depth: int = 32,
        servo_rate_hz: float = 1000.0,
        origin_counts: int = 0,
        start_position_m: float = 0.0,
        saturate_current: bool = True,
    ) -> None:
        if not 1 <= node_id <= 127:
            raise ValueError(f"node_id must be 1..127, got {node_id}")
        if buffer_depth > 255:
            raise ValueError(f"buffer_depth must be <= 255 (8 bits of 0x2012), got "
                             f"{buffer_depth}")
        super().__init__(params, counts_per_m=counts_per_m, buffer_depth=buffer_depth,
                         servo_rate_hz=servo_rate_hz, origin_counts=origin_counts,
                         start_position_m=start_position_m, saturate_current=saturate_current)
        self.node_id = node_id
        self.can_interface = can_interface
        self.can_channel = can_channel
        self.bitrate = bitrate
        self._state = cod.State.SWITCH_ON_DISABLED
        self._controlword = 0
        self._mode = 0
        self._sub_mode = 0
        self._error_code = 0
        self._flags = cod.BufferFlag(0)
        self._sequence = 0  # the next segment's expected sequence number
        self._executed_base = 0  # record.executed length when the buffer was cleared
        self._last_counts = origin_counts  # the position the next increment adds to
        self._heartbeat_dead = False
        self._network: canopen.Network | None = None
        self._node: canopen.LocalNode | None = None
        self._rpdo_cob: int | None = None

    # --- set-up ------------------------------------------------------------------

    def start(self) -> CanopenSimulatedDrive:
        """Join the bus (boot-up message, NMT PRE-OPERATIONAL) and start the servo loop."""
        network = cod.connect_bus(self.can_interface, self.can_channel, self.bitrate)
        node = canopen.LocalNode(self.node_id, cod.object_dictionary(self.node_id))
        node.sdo = _SimSdoServer(self, node)
        node.add_read_callback(self._on_read)
        node.add_write_callback(self._on_write)
        network.add_node(node)
        self._network, self._node = network, node
        self._subscribe_rpdo(cod.RPDO1_BASE + self.node_id)
        network.send_message(0x700 + self.node_id, bytes([0]))  # boot-up
        node.nmt.state = "PRE-OPERATIONAL"
        self._start_threads(self._servo)
        return self

    def close(self) -> None:
        """Leave the bus and stop the servo loop."""
        self._stop_threads()
        node, network = self._node, self._network
        if node is not None:
            node.nmt.stop_heartbeat()
        if network is not None:
            network.disconnect()
        self._node = self._network = None

    def __enter__(self) -> CanopenSimulatedDrive:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def summary(self, *, full: bool = False) -> dict[str, object]:
        """What the drive is and did, as JSON-able data (``full``: every executed point)."""
        with self._lock:
            out: dict[str, object] = {
                "interface": self.can_interface, "channel": self.can_channel,
                "node_id": self.node_id, "state": self._state.name,
                "error_code": self._error_code,
                "nmt": self._node.nmt.state if self._node is not None else "",
            }
        out.update(self._common_summary(full=full))
        return out

    # --- injected faults -----------------------------------------------------------

    def _reply_goes_out(self) -> bool:
        """Count one SDO reply; False when it must not be sent (a drop or a stall)."""
        with self._lock:
            if self._stalled:
                return False
            self.record.commands += 1
            n = self.record.commands
            for kind in ("stall", "stop_heartbeat", "drop_sdo_reply"):
                at = self._faults.get(kind)
                if at is None or n <= at:
                    continue
                del self._faults[kind]
                if kind == "drop_sdo_reply":
                    return False
                self._heartbeat_dead = True
                if self._node is not None:
                    self._node.nmt.stop_heartbeat()
                if kind == "stall":
                    self._stalled = True
                    return False
            return True

    def _latch_fault(self) -> None:
        self._state = cod.State.FAULT
        self._error_code = cod.FOLLOWING_ERROR
        if self._node is not None:
            self._node.emcy.send(cod.FOLLOWING_ERROR, 0x01)

    # --- objects -------------------------------------------------------------------

    def _statusword(self) -> int:
        bits = self._state.bits
        if self._state in (cod.State.READY_TO_SWITCH_ON, cod.State.SWITCHED_ON,
                           cod.State.OPERATION_ENABLED, cod.State.QUICK_STOP_ACTIVE):
            bits |= cod.STATUS_VOLTAGE_ENABLED
        if self._moving:
            bits |= cod.STATUS_IP_MODE_ACTIVE
        elif self._mode == cod.MODE_INTERPOLATED_POSITION:
            bits |= cod.STATUS_TARGET_REACHED
        return bits

    def _buffer_state(self) -> cod.BufferState:
        flags = self._flags
        if self._underflow:
            flags |= cod.BufferFlag.UNDERFLOW
        return cod.BufferState(len(self.record.executed) - self._executed_base,
                               self.buffer_depth - len(self._buffer), flags, self._sequence)

    def _on_read(self, *, index: int, subindex: int, od: object) -> int | None:
        with self._lock:
            if self._moving:
                self._drive_step(self._now())
            values = {
                cod.STATUSWORD: self._statusword,
                cod.MODES_OF_OPERATION_DISPLAY: lambda: self._mode,
                cod.POSITION_DEMAND: lambda: round(self._commanded_counts(self._now())),
                cod.POSITION_ACTUAL: lambda: self._actual[0],
                cod.VELOCITY_ACTUAL: lambda: round(self._actual[1] * self.counts_per_m),
                cod.IP_BUFFER_STATUS: lambda: self._buffer_state().encode(),
                cod.ERROR_CODE: lambda: self._error_code,
                cod.ERROR_REGISTER: lambda: 0x01 if self._error_code else 0,
            }
            getter = values.get(index)
            return None if getter is None else int(getter())

    def _on_write(self, *, index: int, subindex: int, od: Any, data: bytes) -> None:
        with self._lock:
            if self._moving:
                self._drive_step(self._now())
            if index == cod.CONTROLWORD:
                self._control(int(od.decode_raw(data)))
            elif index == cod.MODES_OF_OPERATION:
                if self._moving:
                    raise SdoAbortedError(ABORT_DEVICE_STATE)
                self._mode = int(od.decode_raw(data))
            elif index == cod.IP_SUB_MODE:
                value = int(od.decode_raw(data))
                if value != cod.SUB_MODE_PVT:  # this drive model takes PVT only
                    raise SdoAbortedError(ABORT_VALUE_RANGE)
                self._sub_mode = value
            elif index == cod.IP_SEGMENT:
                self._buffer_command(bytes(data))
            elif index == cod.RPDO1_COMMUNICATION and subindex == 1:
                cob = int(od.decode_raw(data))
                self._subscribe_rpdo(None if cob & cod.RPDO_NOT_VALID else cob & 0x7FF)
            elif index == cod.HEARTBEAT_PRODUCER and self._heartbeat_dead:
                # The library's NMT callback (run first) restarted it: a dead one stays dead.
                if self._node is not None:
                    self._node.nmt.stop_heartbeat()
                raise SdoAbortedError(ABORT_DEVICE_STATE)

    def _buffer_command(self, data: bytes) -> None:
        if len(data) != 1:  # segments come on RPDO1
            raise SdoAbortedError(ABORT_VALUE_RANGE)
        command = data[0]
        if command == cod.BufferCommand.CLEAR:
            if self._moving:
                raise SdoAbortedError(ABORT_DEVICE_STATE)
            self._buffer.clear()
            self._underflow = False
            self._flags = cod.BufferFlag(0)
            self._sequence = 0
            self._executed_base = len(self.record.executed)
            self._last_counts = round(self._held_counts)
        elif command == cod.BufferCommand.CLEAR_ERRORS:
            self._flags = cod.BufferFlag(0)
            self._underflow = False
        elif command == cod.BufferCommand.POP:
            if self._buffer:
                self._buffer.pop()
        else:
            raise SdoAbortedError(ABORT_VALUE_RANGE)

    def _control(self, word: int) -> None:
        """The CiA 402 state machine (device control) on one controlword write."""
        s = cod.State
        previous, self._controlword = self._controlword, word
        state = self._state
        if state is s.FAULT:
            if word & cod.Control.FAULT_RESET and not previous & cod.Control.FAULT_RESET:
                self._state, self._error_code = s.SWITCH_ON_DISABLED, 0
            return
        command = word & 0x8F
        if not word & 0x02:  # disable voltage
            new = s.SWITCH_ON_DISABLED
        elif not word & 0x04:  # quick stop
            new = s.SWITCH_ON_DISABLED if state is not s.OPERATION_ENABLED else \
                s.QUICK_STOP_ACTIVE
        elif command & 0x0F == cod.Control.SHUTDOWN:
            new = s.READY_TO_SWITCH_ON
        elif command & 0x0F == cod.Control.SWITCH_ON:
            if state is s.SWITCH_ON_DISABLED:
                raise SdoAbortedError(ABORT_DEVICE_STATE)
            new = s.SWITCHED_ON
        elif command & 0x0F == cod.Control.ENABLE_OPERATION:
            if state not in (s.SWITCHED_ON, s.OPERATION_ENABLED, s.QUICK_STOP_ACTIVE):
                raise SdoAbortedError(ABORT_DEVICE_STATE)
            new = s.OPERATION_ENABLED
        else:
            raise SdoAbortedError(ABORT_VALUE_RANGE)
        if new is s.QUICK_STOP_ACTIVE:
            new = s.SWITCH_ON_DISABLED  # this drive's quick stop ends disabled at once
        if new is not s.OPERATION_ENABLED and self._moving:
            self._finish_motion(self._now())
        self._state = new
        if new is not s.OPERATION_ENABLED:
            return
        starting = word & cod.Control.ENABLE_IP_MOVE and not previous & cod.Control.ENABLE_IP_MOVE
        stopping = previous & cod.Control.ENABLE_IP_MOVE and not word & cod.Control.ENABLE_IP_MOVE
        if stopping and self._moving:  # halt: hold where the command is now
            self._finish_motion(self._now())
            self._buffer.clear()
        if starting:
            self._start_move()

    def _start_move(self) -> None:
        if self._moving:
            raise SdoAbortedError(ABORT_DEVICE_STATE)
        if self._mode != cod.MODE_INTERPOLATED_POSITION or self._sub_mode != cod.SUB_MODE_PVT:
            raise SdoAbortedError(ABORT_DEVICE_STATE)
        if self._underflow or self._flags or len(self._buffer) < 2 and not (
                self._buffer and self._buffer[0].time_ms == 0):
            raise SdoAbortedError(ABORT_DEVICE_STATE)
        self._begin_motion()

    # --- segments on RPDO1 --------------------------------------------------------

    def _subscribe_rpdo(self, cob: int | None) -> None:
        network = self._network
        if network is None:
            return
        if self._rpdo_cob is not None:
            network.unsubscribe(self._rpdo_cob, self._on_rpdo)
        self._rpdo_cob = cob
        if cob is not None:
            network.subscribe(cob, self._on_rpdo)

    def _segment_mapped(self) -> bool:
        node = self._node
        if node is None:
            return False
        try:
            count = node.sdo[cod.RPDO1_MAPPING][0].raw
            entry = node.sdo[cod.RPDO1_MAPPING][1].raw
        except (SdoAbortedError, KeyError):
            return False
        return bool(count == 1 and entry == cod.SEGMENT_MAPPING)

    def _on_rpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self._lock:
            node = self._node
            if self._stalled or node is None or node.nmt.state != NMT_OPERATIONAL:
                return  # PDOs count only in OPERATIONAL (CiA 301)
            if not self._segment_mapped():
                return
            if self._moving:
                self._drive_step(self._now())
            if self._flags:
                return  # an error latched: nothing is taken until the errors are cleared
            try:
                segment = cod.CanSegment.decode(bytes(data))
            except cod.SegmentFormatError:
                self._flags |= cod.BufferFlag.SEQUENCE_ERROR
                return
            if (segment.sequence != self._sequence or self._underflow
                    or self._mode != cod.MODE_INTERPOLATED_POSITION
                    or self._sub_mode != cod.SUB_MODE_PVT):
                self._flags |= cod.BufferFlag.SEQUENCE_ERROR
                return
            if len(self._buffer) >= self.buffer_depth:
                self._flags |= cod.BufferFlag.OVERFLOW
                return
            self._sequence = (self._sequence + 1) % cod.SEQUENCE_MODULO
            self._last_counts += segment.delta_counts
            self._buffer.append(p.PvtPoint(
                segment.time_ms, self._last_counts,
                round(segment.velocity_counts_per_s / p.VELOCITY_UNIT_COUNTS_PER_S)))
