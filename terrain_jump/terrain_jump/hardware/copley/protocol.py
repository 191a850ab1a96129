"""Copley's ASCII serial protocol: commands, replies, registers and error codes.

A command is one line ending in ``\\r``: ``s rADDR VALUE...`` sets a parameter,
``g rADDR`` gets one, ``t N`` runs a trajectory command (``t 1`` start,
``t 0`` abort). The drive answers each with one line: ``ok``, ``v VALUE...``
or ``e CODE`` (Copley ASCII Programmer's Guide; the codes are those of
:data:`ERROR_CODES`). Both sides of the link use this module: the driver
formats commands and parses replies, the simulated drive parses commands and
formats replies, so a change of format cannot make them disagree silently.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from terrain_jump.hardware.interface import HardwareError

LINE_END = b"\r"
MAX_LINE_BYTES = 128  # no command or reply of this protocol is longer
BITS_PER_BYTE = 10  # 8N1: a start bit, 8 data bits, a stop bit
POWER_ON_BAUD = 9600
# The rates r0x90 takes (Copley's RS-232 port).
SUPPORTED_BAUDS: tuple[int, ...] = (9600, 14400, 19200, 38400, 57600, 115200)


class Register(enum.IntEnum):
    """The drive parameters (Copley's parameter dictionary) this driver uses."""

    COMMANDED_CURRENT = 0x0C  # [0.01 A]
    ACTUAL_POSITION = 0x17  # [counts]
    ACTUAL_VELOCITY = 0x18  # [0.1 counts/s]
    DESIRED_STATE = 0x24  # 0 disabled, 21 position mode driven by the trajectory generator
    COMMANDED_POSITION = 0x2D  # [counts] the trajectory generator's output
    BAUD_RATE = 0x90  # [bit/s] of the serial port
    EVENT_STATUS = 0xA0  # bit field, EventStatus
    LATCHED_FAULTS = 0xA4  # bit field, Fault; writing ones clears those bits
    TRAJECTORY_MODE = 0xC8  # profile type; PVT_MODE for PVT segments
    PVT_BUFFER = 0x115  # set: a segment "T P V" or a buffer command; get: free slots


DESIRED_STATE_DISABLED = 0
DESIRED_STATE_PROGRAMMED_POSITION = 21
PVT_MODE = 3
PVT_CLEAR_BUFFER = 0x8000  # ``s r0x115 0x8000``: empty the PVT buffer
ALL_FAULTS = 0xFFFF
MAX_SEGMENT_MS = 255  # T is bits 0-7 of the segment word
VELOCITY_UNIT_COUNTS_PER_S = 0.1  # V of a segment is in 0.1 counts/s


class EventStatus(enum.IntFlag):
    """Bits of r0xa0 (event status register) this driver reads."""

    SOFTWARE_DISABLED = 1 << 12
    LATCHED_FAULT = 1 << 22  # see r0xa4
    IN_MOTION = 1 << 27


#: r0xa4, latched fault bits, in words.
FAULT_BITS: dict[int, str] = {
    0: "data flash CRC failure",
    1: "drive internal error",
    2: "short circuit",
    3: "drive over temperature",
    4: "motor over temperature",
    5: "over voltage",
    6: "under voltage",
    7: "feedback fault",
    8: "phasing error",
    9: "following error",
    10: "over current",
}


def describe_faults(latched: int) -> str:
    """The latched fault bits of r0xa4 in words ("" for none)."""
    words = [FAULT_BITS.get(bit, f"fault bit {bit}") for bit in range(32) if latched >> bit & 1]
    return ", ".join(words)


#: Copley's ASCII/serial error codes (the ``e CODE`` reply), 1-48.
ERROR_CODES: dict[int, str] = {
    1: "too much data passed with command",
    2: "checksum error",
    3: "unknown command code",
    4: "not enough data was supplied with the command",
    5: "too much data was supplied with the command",
    6: "error erasing flash memory",
    7: "error writing to flash memory",
    8: "illegal memory page",
    9: "unknown variable ID",
    10: "data value out of range",
    11: "trying to modify a read-only variable",
    12: "invalid trace channel",
    13: "invalid trace variable",
    14: "illegal mode of operation",
    15: "variable not in this memory page",
    16: "not a CAN network master",
    17: "flash page CRC error",
    18: "attempt to start a move while moving",
    19: "illegal velocity limit for the move",
    20: "illegal acceleration limit for the move",
    21: "illegal deceleration limit for the move",
    22: "illegal jerk limit for the move",
    23: "trajectory buffer underflow",
    24: "trajectory buffer overflow",
    25: "invalid trajectory mode",
    26: "CVM program location unavailable",
    27: "not allowed while a CVM program is running",
    28: "CVM program exceeds the size limit",
    29: "file system error",
    30: "program does not exist",
    31: "invalid node ID",
    32: "CAN communication failure",
    33: "ASCII command parsing error",
    34: "internal error",
    35: "illegal file system modification",
    36: "illegal axis number",
    37: "invalid FPGA data",
    38: "initialising the FPGA failed",
    39: "configuring the FPGA failed",
    40: "file already exists",
    41: "no free file entries",
    42: "file does not exist",
    43: "out of file space",
    44: "invalid file format",
    45: "unexpected end of file",
    46: "error sending a command to the encoder",
    47: "illegal operation for this serial port",
    48: "cannot calculate the filter",
}

# The codes the simulated drive answers with (named, so both sides agree).
E_UNKNOWN_COMMAND = 3
E_NOT_ENOUGH_DATA = 4
E_TOO_MUCH_DATA = 5
E_UNKNOWN_VARIABLE = 9
E_OUT_OF_RANGE = 10
E_READ_ONLY = 11
E_ILLEGAL_MODE = 14
E_START_WHILE_MOVING = 18
E_BUFFER_UNDERFLOW = 23
E_BUFFER_OVERFLOW = 24
E_BAD_TRAJECTORY_MODE = 25
E_PARSE = 33


def error_meaning(code: int) -> str:
    """Copley's meaning of an error code (or says it is not one of Copley's)."""
    return ERROR_CODES.get(code, f"unknown error code (Copley's are 1-{max(ERROR_CODES)})")


class CopleyProtocolError(HardwareError):
    """Something on the ASCII link went wrong (base class)."""


class GarbledReplyError(CopleyProtocolError):
    """A reply that is not ``ok``, ``v VALUE...`` or ``e CODE``."""


class ReplyTimeoutError(CopleyProtocolError):
    """The drive did not answer a command in time (it stopped replying, or the link stalled)."""


class DriveErrorReply(CopleyProtocolError):
    """The drive answered ``e CODE``: it refused the command."""

    def __init__(self, command: str, code: int) -> None:
        self.command = command
        self.code = code
        super().__init__(f"the drive refused {command!r}: error {code} ({error_meaning(code)})")


class CommandParseError(CopleyProtocolError):
    """A command line that is not Copley ASCII (the drive answers ``e 33``)."""

    def __init__(self, message: str, code: int = E_PARSE) -> None:
        self.code = code
        super().__init__(message)


@dataclass(frozen=True)
class PvtPoint:
    """One point of the buffer: T [ms] of the segment that starts here, P [counts], V."""

    time_ms: int
    position_counts: int
    velocity_tenth_counts_per_s: int


# --- the host side: commands out, replies in ----------------------------------------


def set_command(register: int, *values: int) -> bytes:
    """``s rADDR V...\\r``."""
    if not values:
        raise ValueError("a set command needs at least one value")
    return f"s r0x{register:x} {' '.join(str(int(v)) for v in values)}".encode() + LINE_END


def get_command(register: int) -> bytes:
    """``g rADDR\\r``."""
    return f"g r0x{register:x}".encode() + LINE_END


def trajectory_command(code: int) -> bytes:
    """``t N\\r`` (1 start, 0 abort)."""
    return f"t {int(code)}".encode() + LINE_END


def segment_command(time_ms: int, position_counts: int, velocity_tenth_counts_per_s: int) -> bytes:
    """One PVT point: ``s r0x115 T P V`` (T the duration of the segment that starts at
    this point, 0 for the last point; P in counts; V in 0.1 counts/s)."""
    if not 0 <= time_ms <= MAX_SEGMENT_MS:
        raise ValueError(f"segment time must be 0..{MAX_SEGMENT_MS} ms, got {time_ms}")
    return set_command(Register.PVT_BUFFER, time_ms, position_counts,
                       velocity_tenth_counts_per_s)


@dataclass(frozen=True)
class Reply:
    """One parsed reply: ``ok`` (values empty) or ``v VALUE...``."""

    values: tuple[int, ...] = ()

    @property
    def value(self) -> int:
        """The first value of a ``v`` reply."""
        if not self.values:
            raise GarbledReplyError("expected a 'v VALUE' reply, got 'ok'")
        return self.values[0]


def parse_reply(line: bytes, command: str = "") -> Reply:
    """Parse one reply line (without its ``\\r``).

    Raises :class:`DriveErrorReply` for ``e CODE`` and :class:`GarbledReplyError`
    for anything that is not a reply, naming the command it answered.
    """
    about = f" to {command!r}" if command else ""
    try:
        text = line.decode("ascii").strip()
    except UnicodeDecodeError:
        raise GarbledReplyError(f"garbled reply{about}: {line!r} is not ASCII") from None
    if text == "ok":
        return Reply()
    parts = text.split()
    if len(parts) >= 2 and parts[0] in ("v", "e"):
        try:
            numbers = tuple(parse_number(p) for p in parts[1:])
        except ValueError:
            raise GarbledReplyError(f"garbled reply{about}: {line!r}") from None
        if parts[0] == "e":
            if len(numbers) != 1:
                raise GarbledReplyError(f"garbled error reply{about}: {line!r}")
            raise DriveErrorReply(command, numbers[0])
        return Reply(numbers)
    raise GarbledReplyError(f"garbled reply{about}: {line!r} (expected 'ok', 'v VALUE' or "
                            f"'e CODE')")


def parse_number(text: str) -> int:
    """A decimal or ``0x`` hexadecimal integer, as the drive writes and reads them."""
    low = text.lower()
    negative = low.startswith("-")
    digits = low[1:] if negative else low
    value = int(digits, 16) if digits.startswith("0x") else int(digits, 10)
    return -value if negative else value


# --- the drive side: commands in, replies out ---------------------------------------


@dataclass(frozen=True)
class Command:
    """One parsed command: kind ``s``/``g``/``t``, the register (s and g), the values."""

    kind: str
    register: int | None
    values: tuple[int, ...]


def parse_command(line: bytes) -> Command:
    """Parse a command line (without its ``\\r``); :class:`CommandParseError` if malformed."""
    try:
        text = line.decode("ascii").strip()
    except UnicodeDecodeError:
        raise CommandParseError(f"{line!r} is not ASCII") from None
    parts = text.split()
    if not parts:
        raise CommandParseError("empty command")
    kind = parts[0]
    try:
        if kind == "t":
            if len(parts) != 2:
                raise CommandParseError(f"{text!r}: 't' takes one number")
            return Command("t", None, (parse_number(parts[1]),))
        if kind in ("s", "g"):
            if len(parts) < 2 or not parts[1].lower().startswith("r"):
                raise CommandParseError(f"{text!r}: expected a register 'rADDR'")
            register = parse_number(parts[1][1:])
            values = tuple(parse_number(p) for p in parts[2:])
            if kind == "g" and values:
                raise CommandParseError(f"{text!r}: 'g' takes no value", E_TOO_MUCH_DATA)
            if kind == "s" and not values:
                raise CommandParseError(f"{text!r}: 's' needs a value", E_NOT_ENOUGH_DATA)
            return Command(kind, register, values)
    except ValueError:
        raise CommandParseError(f"{text!r}: not a number where one belongs") from None
    raise CommandParseError(f"{text!r}: unknown command {kind!r}", E_UNKNOWN_COMMAND)


def ok_reply() -> bytes:
    return b"ok" + LINE_END


def value_reply(*values: int) -> bytes:
    return ("v " + " ".join(str(int(v)) for v in values)).encode() + LINE_END


def error_reply(code: int) -> bytes:
    return f"e {int(code)}".encode() + LINE_END


def transmission_s(n_bytes: int, baud: int) -> float:
    """[s] time n bytes take on an 8N1 line at ``baud``."""
    return n_bytes * BITS_PER_BYTE / baud
