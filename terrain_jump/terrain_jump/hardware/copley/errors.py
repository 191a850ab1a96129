"""The Copley driver's errors shared by both transports (serial and CANopen)."""

from __future__ import annotations

from terrain_jump.hardware.copley.protocol import CopleyProtocolError
from terrain_jump.hardware.interface import HardwareError


class CopleyConfigError(HardwareError):
    """The drive cannot be configured or enabled (the message says why)."""


class DriveFaultError(CopleyProtocolError):
    """The drive reports a fault (serial: r0xa0 bit 22, which one in r0xa4; CANopen: the
    statusword's fault state, which one in 0x603F, or a heartbeat that stopped)."""


class CanLinkError(CopleyProtocolError):
    """Something on the CAN bus went wrong: no SDO reply, an SDO abort, a buffer error."""
