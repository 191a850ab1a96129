"""What a hardware plugin implements: the drive side of the executor (ROS-free).

Shaped like ros2_control's hardware component. A plugin is a class with the
methods of :class:`HardwarePlugin`; the executor never calls them directly but
through :class:`terrain_jump.hardware.component.HardwareComponent`, which owns
the lifecycle state machine, serialises calls with a lock, keeps timing
statistics and runs the watchdog. A plugin therefore only has to do each step
right; it never checks which state it is in.

Lifecycle (ros2_control's states and transitions)::

    UNCONFIGURED --on_configure--> INACTIVE --on_activate--> ACTIVE
    ACTIVE --on_deactivate--> INACTIVE --on_cleanup--> UNCONFIGURED
    any --on_shutdown--> FINALIZED;  a transition returning ERROR -> on_error

* UNCONFIGURED: nothing open. ``on_configure`` reads the plugin's parameters,
  opens the link (port, bus, socket) and checks the drive answers; no power.
* INACTIVE: the link is up, :meth:`HardwarePlugin.read` works, no command is
  accepted. ``on_activate`` enables the drive (power on, holding position).
* ACTIVE: commands are accepted. One jump at a time:
  :meth:`~HardwarePlugin.prepare_motion` (clear the buffer, select the mode,
  latch the start position), :meth:`~HardwarePlugin.write` (segments, while
  the buffer has free slots), :meth:`~HardwarePlugin.start_motion` (the drive
  starts consuming its buffer), more writes, :meth:`~HardwarePlugin.end_motion`
  (no more segments: hold the last one). ``on_deactivate`` disables the drive.
* :meth:`~HardwarePlugin.emergency_stop` may come at any time, from any thread,
  also while another call blocks (the watchdog calls it on a stalled write):
  it must not wait for the plugin's own locks, must stop motion, and leaves
  the plugin needing ``on_deactivate`` (and possibly ``on_error``).

Transitions return :class:`CallbackReturn`; ``read`` / ``write`` and the
motion calls return :class:`ReturnType` inside a small result (a status, never
a bare boolean), with a message saying what happened when it is not OK.
Plugins raise nothing on purpose: an exception from a plugin is caught by the
component and treated as ERROR with the exception's text.

Segments are PVT points, as a Copley drive's PVT buffer takes them: each says
where the actuator must be (``position_m``, the plan's z_d, in the model's
metres) and how fast (``velocity_m_per_s``, zdot_d) at ``time_s`` (since the
start of motion), reached ``duration_s`` after the previous point (whole
milliseconds on a Copley drive: :class:`SegmentTiming`). The drive
interpolates between points by cubic Hermite at its own servo rate. Point 0
is the start of motion (``time_s`` 0, ``duration_s`` 0).
"""

from __future__ import annotations

import abc
import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import ClassVar, Protocol, runtime_checkable

from terrain_jump.errors import TerrainJumpError
from terrain_jump.parameter_spec import ParameterDefault, ParameterSpec
from terrain_jump.params import ModelParams


class HardwareError(TerrainJumpError):
    """Base class of the hardware layer's errors."""


class CallbackReturn(enum.StrEnum):
    """What a lifecycle transition did (ros2_control's CallbackReturn)."""

    SUCCESS = "success"  # the transition happened
    FAILURE = "failure"  # it did not, nothing changed: stay in the state before
    ERROR = "error"  # it failed half-way: the component goes through on_error


class ReturnType(enum.StrEnum):
    """What a read, write or motion call did (ros2_control's return_type)."""

    OK = "ok"
    ERROR = "error"  # it failed: the executor stops the motion (emergency stop)
    DEACTIVATE = "deactivate"  # the drive asks to be deactivated (e.g. it faulted)


class LifecycleState(enum.StrEnum):
    """The component's state (ros2_control's primary states)."""

    UNCONFIGURED = "unconfigured"
    INACTIVE = "inactive"
    ACTIVE = "active"
    FINALIZED = "finalized"


@dataclass(frozen=True)
class Result:
    """The status of one call and, when it is not OK, why."""

    status: ReturnType
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status is ReturnType.OK

    @classmethod
    def success(cls) -> Result:
        return cls(ReturnType.OK)

    @classmethod
    def error(cls, message: str) -> Result:
        return cls(ReturnType.ERROR, message)


@dataclass(frozen=True)
class Segment:
    """One PVT point of the command (see the module docstring)."""

    index: int  # 0 is the start of motion
    time_s: float  # [s] since the start of motion
    duration_s: float  # [s] since the previous point (0 for point 0)
    position_m: float  # [m] z_d at time_s
    velocity_m_per_s: float  # [m/s] zdot_d at time_s


@dataclass(frozen=True)
class WriteResult(Result):
    """A write's status and how many of the given segments the plugin took (in order)."""

    accepted: int = 0


@dataclass(frozen=True)
class ActuatorState:
    """What the drive reports (``read``). Positions in the model's metres."""

    time_s: float  # [s] since the start of motion, on the drive's (or sim's) clock
    position_m: float  # [m] measured actuator extension z_m - z_r
    velocity_m_per_s: float  # [m/s] measured zdot_m - zdot_r
    commanded_position_m: float  # [m] the position the drive is servoing to now
    current_a: float = 0.0  # [A] commanded motor current
    in_motion: bool = False  # consuming its segment buffer
    fault: str = ""  # a latched drive fault in words ("" : none)


@dataclass(frozen=True)
class ReadResult(Result):
    """A read's status and the state it read (None when it could not read)."""

    state: ActuatorState | None = None


@dataclass(frozen=True)
class BufferStatus:
    """The drive's segment buffer as the plugin knows it now."""

    depth: int  # slots in all
    free_slots: int  # slots free for new segments
    executed: int  # segments the drive has finished since prepare_motion
    underruns: int = 0  # times the drive found its buffer empty while moving
    motion_done: bool = False  # the last segment has been executed (after end_motion)

    @property
    def fill(self) -> int:
        """Segments waiting in the buffer."""
        return self.depth - self.free_slots


@dataclass(frozen=True)
class SegmentTiming:
    """Which segment durations the drive takes, and the one it prefers."""

    default_s: float  # [s] what the executor uses unless told otherwise
    min_s: float  # [s]
    max_s: float  # [s]
    quantum_s: float = 0.0  # [s] durations are whole multiples of this (0: any)

    def accepts(self, duration_s: float) -> bool:
        """True when the drive takes a segment of this duration."""
        if not (self.min_s - 1e-12 <= duration_s <= self.max_s + 1e-12):
            return False
        if self.quantum_s > 0.0:
            ratio = duration_s / self.quantum_s
            return math.isclose(ratio, round(ratio), abs_tol=1e-9)
        return True


@dataclass(frozen=True)
class SegmentSchedule:
    """The segments of one jump, as the executor will send them (for a link-budget check)."""

    segment_duration_s: float  # [s] uniform duration of every segment after point 0
    segment_count: int  # points, including point 0
    duration_s: float  # [s] the motion's whole duration

    @property
    def segments_per_s(self) -> float:
        return 1.0 / self.segment_duration_s


@dataclass(frozen=True)
class LinkCheck:
    """Whether the link can keep the buffer from running dry for a whole jump.

    ``ok`` False comes with a message naming the limit and by how much it is
    missed (``"115200 baud carries 340 segments/s, the plan needs 500 (1 ms
    segments): use segment_ms >= 3"``).
    """

    ok: bool
    message: str = ""
    link_segments_per_s: float = math.inf  # what the link carries
    required_segments_per_s: float = 0.0  # what the plan needs
    predicted_min_fill: int | None = None  # the buffer's lowest fill during the jump
    utilisation: float = 0.0  # required / carried (0..1 when ok)


@dataclass(frozen=True)
class PluginConfig:
    """What a plugin is configured with.

    ``parameters`` holds the plugin's own parameters (names without the
    ``<plugin>.`` prefix of the executor's parameter file), every one declared
    in :attr:`HardwarePlugin.PARAMETERS`, already checked against its spec and
    completed with defaults. ``model`` is the rig's parameter set (the drive's
    gains and limits, the terrain): a sim rig integrates it, a real driver may
    check it against the drive's own settings.
    """

    model: ModelParams
    terrain: str
    parameters: Mapping[str, ParameterDefault] = field(default_factory=dict)


@dataclass(frozen=True)
class CameraSamples:
    """Tracked heights of the ball on the rod, as a high-speed camera's tracker gives them."""

    time_s: Sequence[float]  # [s] since the start of motion
    rod_height_m: Sequence[float]  # [m] above its rest height


@runtime_checkable
class CameraSource(Protocol):
    """A plugin that also acts as the rig's camera (the ``sim`` rig does)."""

    def take_camera_samples(self) -> CameraSamples:
        """Samples taken since the last call (possibly none)."""
        ...


class HardwarePlugin(abc.ABC):
    """What a drive implements (see the module docstring for the lifecycle contract).

    Register a plugin class under the ``terrain_jump.hardware`` entry-point group::

        [project.entry-points."terrain_jump.hardware"]
        my_drive = "my_lab_drivers.drive:MyDrive"

    and check it with :mod:`terrain_jump.hardware.conformance`.
    """

    #: The plugin's parameters, declared under ``<entry-point name>.`` in the
    #: executor's parameter file. Every name must be declared here.
    PARAMETERS: ClassVar[tuple[ParameterSpec, ...]] = ()

    # --- lifecycle transitions (called by the component only) ---------------------

    @abc.abstractmethod
    def on_configure(self, config: PluginConfig) -> CallbackReturn:
        """Read parameters, open the link, check the drive answers. No power."""

    @abc.abstractmethod
    def on_activate(self) -> CallbackReturn:
        """Enable the drive (power on, holding its position)."""

    @abc.abstractmethod
    def on_deactivate(self) -> CallbackReturn:
        """Stop any motion and disable the drive (power off). Must work after a fault."""

    def on_cleanup(self) -> CallbackReturn:
        """Close the link (back to UNCONFIGURED)."""
        return CallbackReturn.SUCCESS

    def on_shutdown(self) -> CallbackReturn:
        """Last call: stop, disable and close whatever is still open."""
        return CallbackReturn.SUCCESS

    def on_error(self) -> CallbackReturn:
        """After a transition or call returned ERROR: bring the drive to a safe state.

        SUCCESS puts the component back in UNCONFIGURED, anything else in FINALIZED.
        """
        return CallbackReturn.SUCCESS

    # --- state ---------------------------------------------------------------------

    @abc.abstractmethod
    def read(self) -> ReadResult:
        """The drive's state now (INACTIVE and ACTIVE)."""

    # --- motion (ACTIVE only) ----------------------------------------------------------

    @abc.abstractmethod
    def segment_timing(self) -> SegmentTiming:
        """The segment durations the drive takes (known once configured)."""

    @abc.abstractmethod
    def buffer_status(self) -> BufferStatus:
        """The segment buffer now: depth, free slots, executed, underruns."""

    def check_link(self, schedule: SegmentSchedule) -> LinkCheck:
        """Whether the link keeps the buffer ahead of this schedule for the whole jump.

        The default says yes: right for a plugin whose link is not a bottleneck
        (a simulated rig in the same process). Drivers over serial or CAN must
        compute it from their link rate, reply sizes and buffer depth.
        """
        return LinkCheck(ok=True, required_segments_per_s=schedule.segments_per_s)

    @abc.abstractmethod
    def prepare_motion(self, schedule: SegmentSchedule) -> Result:
        """Before a jump: clear the buffer, select the trajectory mode, latch the start
        position (commands are relative to z_d at point 0). Nothing moves yet."""

    @abc.abstractmethod
    def write(self, segments: Sequence[Segment]) -> WriteResult:
        """Queue these segments (consecutive, in order) in the drive's buffer.

        Takes as many as there are free slots and says how many it took; the
        executor sends the rest later. Nothing moves before :meth:`start_motion`.
        """

    @abc.abstractmethod
    def start_motion(self) -> Result:
        """The drive starts executing its buffer (point 0 is at this instant)."""

    @abc.abstractmethod
    def end_motion(self) -> Result:
        """No more segments will come: the drive ends on the last one and holds it."""

    @abc.abstractmethod
    def emergency_stop(self, reason: str) -> Result:
        """Stop now, from any thread, without waiting for the plugin's locks: abort the
        trajectory and hold (or disable) the drive. Must not raise."""


def declared_parameters(plugin_class: type[HardwarePlugin]) -> dict[str, ParameterSpec]:
    """A plugin class's parameter table by name."""
    return {spec.name: spec for spec in plugin_class.PARAMETERS}
