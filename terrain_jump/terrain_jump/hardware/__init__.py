"""Hardware plugins: the drive side of the executor (ROS-free).

Modules:

* :mod:`~terrain_jump.hardware.interface`: what a plugin implements
  (:class:`HardwarePlugin`, shaped like ros2_control's hardware component) and the
  values it returns (statuses, PVT :class:`Segment`, :class:`BufferStatus`, ...);
* :mod:`~terrain_jump.hardware.component`: :class:`HardwareComponent`, which owns a
  plugin's lifecycle state machine, serialises its calls, times them and runs the
  watchdog;
* :mod:`~terrain_jump.hardware.registry`: plugins found by name through the
  ``terrain_jump.hardware`` entry-point group;
* :mod:`~terrain_jump.hardware.loopback`: ``loopback``, the mock drive (a real-time
  PVT buffer, no physics);
* :mod:`~terrain_jump.hardware.sim`: ``sim``, the rig in simulation (the stepped plant
  at the servo rate, model mismatch, noise, the camera);
* :mod:`~terrain_jump.hardware.conformance`: ``PluginConformance``, the tests a
  lab's own plugin runs (a base test class; every shipped plugin passes it);
* :mod:`~terrain_jump.hardware.copley`: ``copley``, the Copley Accelnet driver (ASCII
  serial) and the simulated drive it is tested against.

* :mod:`~terrain_jump.hardware.ros2_control`: the ROS-free half of the
  ``ros2_control`` bridge (a plan's segments as joint trajectory points, the
  joint_trajectory_controller's spline and checks, the tracking monitor); the plugin
  itself, which talks ROS, is :mod:`terrain_jump.ros.ros2_control_bridge`.

Imported by name, not here (each loads its own libraries): ``sim``, ``conformance``,
``copley``, ``ros2_control``. Still to come: Copley over CANopen.

Errors: :class:`HardwareError` and its subclasses (:class:`UnknownPluginError`,
:class:`PluginLoadError`, :class:`PluginCallError`).
"""

from terrain_jump.hardware.component import (
    HardwareComponent,
    PluginCallError,
    TimingStats,
    TransitionResult,
)
from terrain_jump.hardware.interface import (
    ActuatorState,
    BufferStatus,
    CallbackReturn,
    CameraSamples,
    CameraSource,
    HardwareError,
    HardwarePlugin,
    LifecycleState,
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
from terrain_jump.hardware.registry import (
    ENTRY_POINT_GROUP,
    PluginLoadError,
    UnknownPluginError,
    installed_plugins,
    load_plugin_class,
)

__all__ = [
    "ENTRY_POINT_GROUP",
    "ActuatorState",
    "BufferStatus",
    "CallbackReturn",
    "CameraSamples",
    "CameraSource",
    "HardwareComponent",
    "HardwareError",
    "HardwarePlugin",
    "LifecycleState",
    "LinkCheck",
    "PluginCallError",
    "PluginConfig",
    "PluginLoadError",
    "ReadResult",
    "Result",
    "ReturnType",
    "Segment",
    "SegmentSchedule",
    "SegmentTiming",
    "TimingStats",
    "TransitionResult",
    "UnknownPluginError",
    "WriteResult",
    "installed_plugins",
    "load_plugin_class",
]
