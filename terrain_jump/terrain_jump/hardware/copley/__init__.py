"""The Copley Accelnet driver (``copley`` plugin) and the simulated drive it is tested against.

* :mod:`.protocol`: the ASCII command/reply codec, registers, Copley's error codes;
* :mod:`.link`: the serial link budget (segments/s carried vs needed, the buffer's
  predicted minimum fill) behind :meth:`CopleyDrive.check_link`;
* :mod:`.serial_driver`: one command, one reply, with a deadline, over pyserial;
* :mod:`.plugin`: :class:`CopleyDrive`, the plugin (HardwarePlugin);
* :mod:`.drive_sim`: :class:`SimulatedCopleyDrive`, a drive on a pseudo-terminal
  that moves the simulated plant.
"""

from terrain_jump.hardware.copley.drive_sim import SimulatedCopleyDrive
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
    "CopleyConfigError",
    "CopleyDrive",
    "CopleyProtocolError",
    "DriveErrorReply",
    "DriveFaultError",
    "GarbledReplyError",
    "ReplyTimeoutError",
    "SerialLinkBudget",
    "SimulatedCopleyDrive",
    "check_serial_link",
    "shortest_segment_ms",
]
