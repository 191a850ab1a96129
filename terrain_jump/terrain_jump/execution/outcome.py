"""How a jump's execution ended: a status to branch on, the streaming figures, and errors."""

from __future__ import annotations

import enum
import math
from dataclasses import asdict, dataclass
from typing import Any

from terrain_jump.errors import TerrainJumpError


class ExecutionError(TerrainJumpError):
    """Base class of the execution layer's errors."""


class PlanRejectedError(ExecutionError, ValueError):
    """A plan refused before any motion (the message says which check and by how much)."""


class ExecutorBusyError(ExecutionError):
    """A jump was asked for while another one runs (one jump at a time)."""


class ExecutionStatus(enum.StrEnum):
    """How an execution ended."""

    SUCCEEDED = "succeeded"  # every segment delivered, the drive ended on the last one
    REJECTED = "rejected"  # a check refused the plan: nothing moved
    DRY_RUN = "dry_run"  # every check passed, nothing was sent (as asked)
    CANCELED = "canceled"  # canceled mid-jump: emergency stop, safe state
    PLUGIN_ERROR = "plugin_error"  # the plugin returned ERROR or raised: emergency stop
    WATCHDOG = "watchdog"  # a plugin call stalled: the watchdog stopped the motion
    DRIVE_TIMEOUT = "drive_timeout"  # the drive never reported the end of its motion
    NOT_READY = "not_ready"  # the hardware component is not ACTIVE


@dataclass(frozen=True)
class StreamResult:
    """What happened to one jump (figures are 0 when nothing was streamed)."""

    status: ExecutionStatus
    message: str
    plan_id: str = ""
    segments_total: int = 0  # points of the whole command (including point 0)
    segments_sent: int = 0  # points the drive took
    late_segments: int = 0  # points that reached the drive after it needed them
    missed_segments: int = 0  # points never delivered
    min_buffer_fill: int = 0  # the drive buffer's lowest fill while points remained to send
    buffer_depth: int = 0  # its slots in all
    underruns: int = 0  # times the drive reported its buffer empty while moving
    max_lateness_s: float = 0.0  # [s] worst host wake-up after its deadline
    lateness_p50_s: float = 0.0  # [s]
    lateness_p99_s: float = 0.0  # [s]
    duration_s: float = 0.0  # [s] from start_motion to the end (or the stop)
    segment_duration_s: float = 0.0  # [s]

    @property
    def success(self) -> bool:
        """True when the jump ran to its end as planned."""
        return self.status is ExecutionStatus.SUCCEEDED

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dictionary (status as its string, plus ``success``)."""
        data = asdict(self)
        data["status"] = self.status.value
        data["success"] = self.success
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in data.items()}


@dataclass(frozen=True)
class Feedback:
    """Progress of a running jump, for an action's feedback."""

    progress: float  # 0..1: points the drive has executed over all points
    elapsed_s: float  # [s] since start_motion
    commanded_position_m: float  # [m] what the drive servoes to now
    measured_position_m: float  # [m] the measured actuator extension
    segments_sent: int
