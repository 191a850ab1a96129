"""Execution: a plan's checks before motion, and the streaming of its command (ROS-free).

Modules:

* :mod:`~terrain_jump.execution.schedule`: the plan's whole command (through landing
  to rest) sampled uniformly in time into PVT segments;
* :mod:`~terrain_jump.execution.checks`: the checks a plan passes before anything
  moves (finite, increasing times, made for the rig's terrain and parameter set,
  stroke, speed and force limits, the plugin's link budget);
* :mod:`~terrain_jump.execution.streamer`: the loop that keeps a drive's buffer
  ahead of the motion, with its late/missed counts and host lateness;
* :mod:`~terrain_jump.execution.executor`: :class:`Executor`, one jump at a time
  through a :class:`~terrain_jump.hardware.component.HardwareComponent`, a safe
  state after any stop;
* :mod:`~terrain_jump.execution.outcome`: :class:`ExecutionStatus`,
  :class:`StreamResult`, :class:`Feedback` and the errors;
* :mod:`~terrain_jump.execution.bench`: the streaming benchmark
  (``terrain-jump bench stream``).

The ``executor_node`` package is its ROS face. Errors: :class:`ExecutionError`,
:class:`PlanRejectedError`, :class:`ExecutorBusyError`.
"""

from terrain_jump.execution.checks import DEFAULT_MAX_SPEED_M_PER_S, check_plan
from terrain_jump.execution.executor import Executor, PreparedJump
from terrain_jump.execution.outcome import (
    ExecutionError,
    ExecutionStatus,
    ExecutorBusyError,
    Feedback,
    PlanRejectedError,
    StreamResult,
)
from terrain_jump.execution.schedule import build_segments
from terrain_jump.execution.streamer import Streamer, poll_period

__all__ = [
    "DEFAULT_MAX_SPEED_M_PER_S",
    "ExecutionError",
    "ExecutionStatus",
    "Executor",
    "ExecutorBusyError",
    "Feedback",
    "PlanRejectedError",
    "PreparedJump",
    "StreamResult",
    "Streamer",
    "build_segments",
    "check_plan",
    "poll_period",
]
