"""The Copley drive's CANopen objects (CiA 301 / CiA 402 and Copley's IP-move objects).

Both sides of the bus use this module, as both sides of the serial link use
:mod:`.protocol`: the driver reads and writes these objects through a
``canopen.RemoteNode`` built on :func:`object_dictionary`, the simulated drive
serves them from a ``canopen.LocalNode`` on the same dictionary, so a change of
an index, a type or a bit cannot make them disagree silently.

CiA 402 (drive profile): controlword 0x6040, statusword 0x6041, modes of
operation 0x6060 / display 0x6061 (7: interpolated position), interpolation
sub-mode 0x60C0 (-2: PVT), position demand 0x6062 and actual 0x6064 [counts],
velocity actual 0x606C [counts/s], error code 0x603F.

Copley's interpolated-position objects: 0x2010 IP move segment command (a
buffer command written by SDO, or an 8-byte PVT segment received on RPDO1, the
PDO it is mapped to) and 0x2012 IP move buffer status. The byte layout of the
segment and the bit layout of the status below are this driver's reading of
Copley's CANopen programmer's manual: check them against the manual of the
exact drive model before trusting a real axis to them (the README says so).

Segment (8 bytes, RPDO1 mapped to 0x2010): byte 0 the header, bits 0-2 a
sequence number (consecutive modulo 8; a gap is a sequence error), bits 3-6 the
format (0: PVT with a relative position), bit 7 clear; byte 1 the segment time
in ms (0 ends the move); bytes 2-4 the position increment since the previous
point in counts (signed 24 bits; point 0's is relative to the position demand
when the move starts); bytes 5-7 the velocity at the point in counts/s (signed
24 bits). A buffer command is one byte with bit 7 set: 0x80 clear the buffer,
0x81 pop, 0x82 clear the buffer's error bits.

Buffer status 0x2012 (UNSIGNED32): bits 0-15 segments executed since the
buffer was cleared (modulo 2**16), bits 16-23 free slots, bit 24 sequence
error, bit 25 overflow, bit 26 underflow, bits 28-30 the next sequence
number expected.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

import canopen
from canopen import objectdictionary as od

from terrain_jump.hardware.interface import HardwareError

DEVICE_TYPE = 0x1000
ERROR_REGISTER = 0x1001
HEARTBEAT_PRODUCER = 0x1017  # [ms] the drive's heartbeat period (0: none)
RPDO1_COMMUNICATION = 0x1400  # sub 1: COB-ID, sub 2: transmission type
RPDO1_MAPPING = 0x1600  # sub 0: entries, sub 1: the mapped object
IP_SEGMENT = 0x2010
IP_BUFFER_STATUS = 0x2012
ERROR_CODE = 0x603F
CONTROLWORD = 0x6040
STATUSWORD = 0x6041
MODES_OF_OPERATION = 0x6060
MODES_OF_OPERATION_DISPLAY = 0x6061
POSITION_DEMAND = 0x6062
POSITION_ACTUAL = 0x6064
VELOCITY_ACTUAL = 0x606C
IP_SUB_MODE = 0x60C0

DEVICE_TYPE_SERVO = 0x00020192  # CiA 402, servo drive
MODE_INTERPOLATED_POSITION = 7
SUB_MODE_PVT = -2
RPDO1_BASE = 0x200
RPDO_NOT_VALID = 1 << 31  # COB-ID bit 31: the PDO is switched off
ASYNCHRONOUS = 255  # transmission type: acted on when received
SEGMENT_MAPPING = (IP_SEGMENT << 16) | 64  # 0x2010:00, 64 bits
SEQUENCE_MODULO = 8
MAX_SEGMENT_MS = 255
INT24_MAX = (1 << 23) - 1

# Error codes (0x603F) of the faults the simulated drive can latch (CiA 402 / 301).
ERROR_CODE_MEANINGS: dict[int, str] = {
    0x0000: "no error",
    0x5000: "device hardware",
    0x7300: "sensor (feedback) fault",
    0x8130: "heartbeat or node guarding error",
    0x8611: "following error",
    0x2310: "continuous over current",
    0x3210: "DC link over voltage",
    0x4310: "drive over temperature",
}
FOLLOWING_ERROR = 0x8611


def error_code_meaning(code: int) -> str:
    """The meaning of a 0x603F error code (or says it is not one this driver knows)."""
    return ERROR_CODE_MEANINGS.get(code, f"error code 0x{code:04x}")


class Control(enum.IntEnum):
    """Controlword commands (CiA 402 device control); bit 4 starts an IP move."""

    DISABLE_VOLTAGE = 0x0000
    QUICK_STOP = 0x0002
    SHUTDOWN = 0x0006
    SWITCH_ON = 0x0007
    ENABLE_OPERATION = 0x000F
    FAULT_RESET = 0x0080  # its rising edge clears a fault
    ENABLE_IP_MOVE = 0x0010  # with ENABLE_OPERATION: consume the IP buffer


class State(enum.Enum):
    """CiA 402 power states as the statusword shows them (value, mask)."""

    NOT_READY_TO_SWITCH_ON = (0x0000, 0x4F)
    SWITCH_ON_DISABLED = (0x0040, 0x4F)
    READY_TO_SWITCH_ON = (0x0021, 0x6F)
    SWITCHED_ON = (0x0023, 0x6F)
    OPERATION_ENABLED = (0x0027, 0x6F)
    QUICK_STOP_ACTIVE = (0x0007, 0x6F)
    FAULT = (0x0008, 0x4F)

    @property
    def bits(self) -> int:
        return self.value[0]


STATUS_VOLTAGE_ENABLED = 1 << 4
STATUS_QUICK_STOP = 1 << 5  # set: not quick-stopping
STATUS_TARGET_REACHED = 1 << 10
STATUS_IP_MODE_ACTIVE = 1 << 12


def decode_state(statusword: int) -> State:
    """The power state a statusword shows (a drive's own bits beyond CiA 402 ignored)."""
    for state in State:
        value, mask = state.value
        if statusword & mask == value:
            return state
    return State.NOT_READY_TO_SWITCH_ON


class BufferCommand(enum.IntEnum):
    """One-byte commands written to 0x2010 by SDO."""

    CLEAR = 0x80
    POP = 0x81
    CLEAR_ERRORS = 0x82


class BufferFlag(enum.IntFlag):
    SEQUENCE_ERROR = 1 << 24
    OVERFLOW = 1 << 25
    UNDERFLOW = 1 << 26


@dataclass(frozen=True)
class BufferState:
    """0x2012 decoded."""

    executed: int  # modulo 2**16
    free_slots: int
    flags: BufferFlag
    next_sequence: int

    def encode(self) -> int:
        return ((self.executed & 0xFFFF) | (self.free_slots & 0xFF) << 16 | int(self.flags)
                | (self.next_sequence % SEQUENCE_MODULO) << 28)

    @classmethod
    def decode(cls, raw: int) -> BufferState:
        return cls(raw & 0xFFFF, raw >> 16 & 0xFF, BufferFlag(raw & 0x07000000),
                   raw >> 28 & 0x7)

    def describe_errors(self) -> str:
        """The error bits in words ("" : none)."""
        words = {BufferFlag.SEQUENCE_ERROR: "sequence error", BufferFlag.OVERFLOW: "overflow",
                 BufferFlag.UNDERFLOW: "underflow (the buffer ran dry)"}
        return ", ".join(text for flag, text in words.items() if self.flags & flag)


class SegmentFormatError(HardwareError):
    """A PVT segment that does not fit the 8-byte format (the message says which field)."""


@dataclass(frozen=True)
class CanSegment:
    """One PVT segment as it crosses the bus (see the module docstring)."""

    sequence: int  # 0..7
    time_ms: int  # of the segment that starts at this point (0: the last point)
    delta_counts: int  # position increment since the previous point
    velocity_counts_per_s: int

    def encode(self) -> bytes:
        if not 0 <= self.time_ms <= MAX_SEGMENT_MS:
            raise SegmentFormatError(f"segment time must be 0..{MAX_SEGMENT_MS} ms, got "
                                     f"{self.time_ms}")
        for name, value in (("position increment", self.delta_counts),
                            ("velocity", self.velocity_counts_per_s)):
            if abs(value) > INT24_MAX:
                raise SegmentFormatError(f"the {name} {value} does not fit the segment's 24 "
                                         f"bits (|value| <= {INT24_MAX}): lower counts_per_m "
                                         f"or segment_ms")
        header = self.sequence % SEQUENCE_MODULO
        return (bytes((header, self.time_ms)) + self.delta_counts.to_bytes(3, "little",
                                                                            signed=True)
                + self.velocity_counts_per_s.to_bytes(3, "little", signed=True))

    @classmethod
    def decode(cls, data: bytes) -> CanSegment:
        if len(data) != 8 or data[0] & 0x80 or data[0] >> 3 & 0x0F:
            raise SegmentFormatError(f"not a PVT segment: {bytes(data).hex()}")
        return cls(data[0] & 0x07, data[1], int.from_bytes(data[2:5], "little", signed=True),
                   int.from_bytes(data[5:8], "little", signed=True))


# --- frames on the bus, for the link budget ---------------------------------------------


def frame_bits(data_bytes: int) -> int:
    """Bits a classic CAN frame with an 11-bit identifier takes on the bus at worst:
    47 bits of framing (inter-frame space included) and 8 per data byte, plus the stuff
    bits, one per 4 of the 34 + 8 n bits from start of frame to CRC at worst
    (ISO 11898-1)."""
    return 47 + 8 * data_bytes + (34 + 8 * data_bytes - 1) // 4


SDO_FRAME_BITS = frame_bits(8)  # SDO frames are always 8 bytes
SEGMENT_FRAME_BITS = frame_bits(8)
HEARTBEAT_FRAME_BITS = frame_bits(1)


def _variable(index: int, name: str, data_type: int, access: str = "rw", *,
              subindex: int = 0, default: int | None = None) -> od.ODVariable:
    var = od.ODVariable(name, index, subindex)
    var.data_type = data_type
    var.access_type = access
    var.default = default
    var.pdo_mappable = index >= 0x2000
    return var


def object_dictionary(node_id: int) -> od.ObjectDictionary:
    """The objects of a Copley drive this driver uses (for both the driver and the sim)."""
    dictionary = od.ObjectDictionary()
    dictionary.node_id = node_id
    for var in (
        _variable(DEVICE_TYPE, "Device type", od.UNSIGNED32, "ro", default=DEVICE_TYPE_SERVO),
        _variable(ERROR_REGISTER, "Error register", od.UNSIGNED8, "ro", default=0),
        _variable(HEARTBEAT_PRODUCER, "Producer heartbeat time", od.UNSIGNED16, default=0),
        _variable(IP_SEGMENT, "IP move segment command", od.DOMAIN, "wo"),
        _variable(IP_BUFFER_STATUS, "IP move buffer status", od.UNSIGNED32, "ro", default=0),
        _variable(ERROR_CODE, "Error code", od.UNSIGNED16, "ro", default=0),
        _variable(CONTROLWORD, "Controlword", od.UNSIGNED16, default=0),
        _variable(STATUSWORD, "Statusword", od.UNSIGNED16, "ro", default=0),
        _variable(MODES_OF_OPERATION, "Modes of operation", od.INTEGER8, default=0),
        _variable(MODES_OF_OPERATION_DISPLAY, "Modes of operation display", od.INTEGER8,
                  "ro", default=0),
        _variable(POSITION_DEMAND, "Position demand value", od.INTEGER32, "ro", default=0),
        _variable(POSITION_ACTUAL, "Position actual value", od.INTEGER32, "ro", default=0),
        _variable(VELOCITY_ACTUAL, "Velocity actual value", od.INTEGER32, "ro", default=0),
        _variable(IP_SUB_MODE, "Interpolation sub-mode select", od.INTEGER16, default=0),
    ):
        dictionary.add_object(var)
    communication = od.ODRecord("RPDO1 communication parameter", RPDO1_COMMUNICATION)
    for sub, name, data_type, default in (
            (0, "Highest sub-index", od.UNSIGNED8, 2),
            (1, "COB-ID", od.UNSIGNED32, RPDO1_BASE + node_id),
            (2, "Transmission type", od.UNSIGNED8, ASYNCHRONOUS)):
        communication.add_member(_variable(RPDO1_COMMUNICATION, name, data_type,
                                           "ro" if sub == 0 else "rw", subindex=sub,
                                           default=default))
    dictionary.add_object(communication)
    mapping = od.ODRecord("RPDO1 mapping parameter", RPDO1_MAPPING)
    for sub, name, data_type, default in ((0, "Number of entries", od.UNSIGNED8, 1),
                                          (1, "Mapped object 1", od.UNSIGNED32,
                                           SEGMENT_MAPPING)):
        mapping.add_member(_variable(RPDO1_MAPPING, name, data_type, subindex=sub,
                                     default=default))
    dictionary.add_object(mapping)
    return dictionary


def connect_bus(interface: str, channel: str, bitrate: int) -> canopen.Network:
    """A connected canopen Network on a python-can bus (errors as python-can raises them)."""
    network = canopen.Network()
    network.NOTIFIER_CYCLE = 0.1  # a disconnect waits at most this for the reader thread
    options: dict[str, Any] = {"interface": interface, "channel": channel}
    if interface not in ("virtual", "udp_multicast"):  # those have no bitrate to set
        options["bitrate"] = bitrate
    if interface == "virtual":
        options["receive_own_messages"] = False
    network.connect(**options)
    return network
