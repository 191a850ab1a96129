"""The Copley Accelnet driver (``copley`` plugin) and the simulated drives it is tested against.

* :mod:`.protocol`: the ASCII command/reply codec, registers, Copley's error codes;
* :mod:`.link`: the serial link budget (segments/s carried vs needed, the buffer's
  predicted minimum fill) behind :meth:`CopleyDrive.check_link`;
* :mod:`.serial_driver`: one command, one reply, with a deadline, over pyserial;
* :mod:`.canopen_od`: the CANopen objects (CiA 402, Copley's 0x2010 / 0x2012), the
  segment and buffer-status formats, frame sizes;
* :mod:`.can_link`: the CAN bus budget (worst-case frame bits at the bitrate);
* :mod:`.canopen_driver`: :class:`CanopenCopley`, the CANopen transport;
* :mod:`.plugin`: :class:`CopleyDrive`, the plugin (HardwarePlugin), either transport;
* :mod:`.drive_sim`: :class:`PvtDriveCore` (buffer, clock, plant) and
  :class:`SimulatedCopleyDrive`, a drive on a pseudo-terminal;
* :mod:`.canopen_sim`: :class:`CanopenSimulatedDrive`, a drive on a CAN bus.
"""

from terrain_jump.hardware.copley.can_link import CanLinkBudget, check_can_link
from terrain_jump.hardware.copley.canopen_driver import CanopenCopley
from terrain_jump.hardware.copley.canopen_sim import CanopenSimulatedDrive
from terrain_jump.hardware.copley.drive_sim import PvtDriveCore, SimulatedCopleyDrive
from terrain_jump.hardware.copley.errors import CanLinkError
from terrain_jump.hardware.copley.link import (
    SerialLinkBudget,
    check_serial_link,
    shortest_segment_ms,
)
from terrain_jump.hardware.copley.plugin import CopleyConfigError, CopleyDrive, DriveFaultError
from terrain_jump.hardware.copley.protocol import (
    ERROR_CODES,
    CopleyProtocolError,
    DriveErrorReply,
    GarbledReplyError,
    ReplyTimeoutError,
)

__all__ = [
    "ERROR_CODES",
    "CanLinkBudget",
    "CanLinkError",
    "CanopenCopley",
    "CanopenSimulatedDrive",
    "CopleyConfigError",
    "CopleyDrive",
    "CopleyProtocolError",
    "DriveErrorReply",
    "DriveFaultError",
    "GarbledReplyError",
    "PvtDriveCore",
    "ReplyTimeoutError",
    "SerialLinkBudget",
    "SimulatedCopleyDrive",
    "check_can_link",
    "check_serial_link",
    "shortest_segment_ms",
]
