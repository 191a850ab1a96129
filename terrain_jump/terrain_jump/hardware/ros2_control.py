"""The ros2_control bridge's ROS-free half: a plan's segments as one joint trajectory.

A lab whose actuator already runs under ros2_control drives it through a
``joint_trajectory_controller`` (JTC). The bridge plugin
(:mod:`terrain_jump.ros.ros2_control_bridge`, the only half that talks ROS) sends
the whole plan as one ``trajectory_msgs/JointTrajectory`` and reads
``sensor_msgs/JointState`` back; this module holds what needs no ROS:

* :func:`trajectory_points`: the executor's PVT segments as trajectory points
  (position and velocity in the joint's units, ``time_from_start``), relative to
  the joint's position when the jump starts, as the Copley driver's counts are;
* :class:`SplineTrajectory`: what JTC does between points (ros2_controllers'
  ``Trajectory::sample`` with spline interpolation: a cubic through positions
  and velocities at both ends of each piece, linear when a point has no
  velocity), held at the last point after the end; the simulated controller of
  the tests uses it too;
* :func:`validate_trajectory`: the checks of JTC's ``validate_trajectory_msg``
  that decide whether it takes a trajectory (joint names, sizes, times strictly
  increasing, zero velocity at the end), each refusal in JTC's own words;
* :func:`message_bytes`: the size of the serialised message (the link check:
  JTC takes the whole trajectory at once, so the "buffer" is the message);
* :class:`TrackingMonitor`: judges from JointState samples whether the
  controller is executing the trajectory (points executed, done, or why not:
  JTC refuses a trajectory by logging, the topic interface gives no answer,
  so a controller that did not take it shows as a joint that does not follow).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

from terrain_jump.hardware.interface import HardwareError, Segment
from terrain_jump.parameter_spec import ParameterSpec

__all__ = [
    "PARAMETERS",
    "Ros2ControlError",
    "SplineTrajectory",
    "TrackingMonitor",
    "TrajectoryPoint",
    "duration_parts",
    "message_bytes",
    "trajectory_points",
    "validate_trajectory",
]

#: The bridge plugin's parameters (``ros2_control.<name>`` in the executor's file).
PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("controller_name", "joint_trajectory_controller", "Name of the "
                  "joint_trajectory_controller: its topic is /<name>/joint_trajectory, its "
                  "action /<name>/follow_joint_trajectory."),
    ParameterSpec("joint_name", "hop_joint", "The controller's joint that drives the "
                  "actuator (as in the URDF and the controller's joints list)."),
    ParameterSpec("joint_states_topic", "/joint_states", "sensor_msgs/JointState topic with "
                  "the joint's measured position and velocity (joint_state_broadcaster)."),
    ParameterSpec("use_action", False, "true: send through the FollowJointTrajectory action "
                  "(needs control_msgs); false: the joint_trajectory topic."),
    ParameterSpec("ros_domain_id", 0, "[-] DDS domain of the bridge's own ROS context (0: "
                  "ROS_DOMAIN_ID of the environment).", int_range=(0, 232)),
    ParameterSpec("units_per_m", 1.0, "[joint units/m] Joint position per metre of actuator "
                  "travel (1 for a prismatic joint in metres; rad/m for a motor joint).",
                  float_range=(-1e9, 1e9)),
    ParameterSpec("segment_ms", 10, "[ms] Time between trajectory points the executor uses "
                  "by default.", int_range=(1, 1000)),
    ParameterSpec("connect_timeout_s", 5.0, "[s] How long configure waits for the "
                  "controller's subscriber and the first JointState of the joint (DDS "
                  "discovery; the component's watchdog_timeout_s must be longer).",
                  float_range=(0.1, 120.0)),
    ParameterSpec("state_timeout_s", 0.5, "[s] Longest gap between JointState messages, and "
                  "longest time the joint may stay off the trajectory (path_tolerance_m).",
                  float_range=(0.01, 60.0)),
    ParameterSpec("path_tolerance_m", 0.01, "[m] Largest distance of the measured position "
                  "from the trajectory while it runs (longer than state_timeout_s: ERROR).",
                  float_range=(1e-6, 1.0)),
    ParameterSpec("goal_tolerance_m", 0.002, "[m] How close the joint must end to the last "
                  "point.", float_range=(1e-6, 1.0)),
    ParameterSpec("goal_time_tolerance_s", 1.0, "[s] How long after the trajectory's end the "
                  "joint may take to come within goal_tolerance_m.", float_range=(0.0, 60.0)),
    ParameterSpec("max_message_kib", 4096, "[KiB] Largest trajectory message the bridge "
                  "sends (the link check).", int_range=(1, 1 << 20)),
)

_ENCAPSULATION_BYTES = 4  # CDR's representation identifier and options

# JTC compares the last point's velocities with float epsilon.
_FLOAT_EPSILON = 1.1920929e-07


class Ros2ControlError(HardwareError):
    """The bridge cannot reach or use the controller (the message says why)."""


@dataclass(frozen=True)
class TrajectoryPoint:
    """One point of a single-joint trajectory (trajectory_msgs/JointTrajectoryPoint)."""

    time_from_start_s: float  # [s]
    position: float  # [joint units]
    velocity: float | None = None  # [joint units/s]; None: the point has no velocity


def duration_parts(seconds: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of a builtin_interfaces/Duration (nanoseconds rounded)."""
    total_ns = round(seconds * 1e9)
    return total_ns // 1_000_000_000, total_ns % 1_000_000_000


def trajectory_points(segments: Sequence[Segment], *, start_position: float, z0_m: float,
                      units_per_m: float) -> list[TrajectoryPoint]:
    """The segments as trajectory points: position ``start_position + (z_d - z0_m) *
    units_per_m`` at ``time_from_start`` = the segment's time, velocity scaled alike.

    The last point's velocity is 0: the motion ends held there (JTC refuses a trajectory
    ending in motion unless told to allow it).
    """
    points = []
    for k, seg in enumerate(segments):
        velocity = 0.0 if k == len(segments) - 1 else seg.velocity_m_per_s * units_per_m
        points.append(TrajectoryPoint(float(seg.time_s),
                                      start_position + (seg.position_m - z0_m) * units_per_m,
                                      velocity))
    return points


def message_bytes(point_count: int, joint_names: Sequence[str], *, frame_id: str = "") -> int:
    """Bytes of the serialised JointTrajectory (CDR, as rmw sends it): one position and
    velocity per joint and point, no accelerations or efforts.

    CDR aligns each value to its own size from the start of the data (after the 4-byte
    encapsulation header), so a point's doubles may need padding: walked, not multiplied.
    """
    offset = 0

    def put(size: int, count: int = 1) -> None:
        nonlocal offset
        offset += (-offset) % size  # align to the value's size
        offset += size * count

    def put_string(text: str) -> None:
        nonlocal offset
        put(4)  # length
        offset += len(text.encode()) + 1  # bytes and the NUL (chars: no alignment)

    put(4, 2)  # header.stamp: sec, nanosec
    put_string(frame_id)
    put(4)  # joint_names length
    for name in joint_names:
        put_string(name)
    put(4)  # points length
    joints = len(joint_names)
    for _ in range(point_count):
        for values in (joints, joints, 0, 0):  # positions, velocities, accelerations, effort
            put(4)
            if values:
                put(8, values)
        put(4, 2)  # time_from_start: sec, nanosec
    return _ENCAPSULATION_BYTES + offset


def validate_trajectory(joint_names: Sequence[str], points: Sequence[TrajectoryPoint],
                        controller_joints: Sequence[str], *,
                        allow_partial_joints_goal: bool = False,
                        allow_nonzero_velocity_at_trajectory_end: bool = False) -> str:
    """Why JTC refuses this trajectory (its log line), or "" when it takes it.

    An empty ``points`` is taken: on the topic interface it means "stop and hold".
    """
    if not points:
        return ""
    if not joint_names:
        return "Empty joint names on incoming trajectory."
    if len(joint_names) != len(controller_joints) and not allow_partial_joints_goal:
        return "Joints on incoming trajectory don't match the controller joints."
    for name in joint_names:
        if name not in controller_joints:
            return f"Incoming joint {name} doesn't match the controller's joints."
    last = points[-1]
    if (not allow_nonzero_velocity_at_trajectory_end and last.velocity is not None
            and abs(last.velocity) > _FLOAT_EPSILON):
        return (f"Velocity of last trajectory point of joint {joint_names[0]} is not zero: "
                f"{last.velocity:.15f}")
    for i in range(1, len(points)):
        before, now = points[i - 1].time_from_start_s, points[i].time_from_start_s
        if not now > before:
            return (f"Time between points {i - 1} and {i} is not strictly increasing, it is "
                    f"{before:f} and {now:f} respectively")
    for i, point in enumerate(points):
        values = [point.position] + ([] if point.velocity is None else [point.velocity])
        if not all(math.isfinite(v) for v in values):
            return f"Point {i} has a value that is not finite."
    return ""


def _cubic(p0: float, v0: float, p1: float, v1: float, h: float,
           s: float) -> tuple[float, float]:
    """Position and velocity at s in [0, h] of the cubic with p0, v0 at 0 and p1, v1 at h."""
    # Coefficients of p(s) = a0 + a1 s + a2 s^2 + a3 s^3 from the four end conditions.
    a0, a1 = p0, v0
    a2 = (3.0 * (p1 - p0) - (2.0 * v0 + v1) * h) / h**2
    a3 = (2.0 * (p0 - p1) + (v0 + v1) * h) / h**3
    return a0 + s * (a1 + s * (a2 + s * a3)), a1 + s * (2.0 * a2 + 3.0 * s * a3)


class SplineTrajectory:
    """A trajectory sampled as JTC samples it (see the module docstring).

    ``start`` is the joint's (position, velocity) when the trajectory arrives; before the
    first point's ``time_from_start`` the controller goes from there to the first point
    (JTC's state before the trajectory). After the last point: held there, velocity 0.
    """

    def __init__(self, points: Sequence[TrajectoryPoint],
                 start: tuple[float, float] | None = None) -> None:
        if not points:
            raise Ros2ControlError("a trajectory needs at least one point")
        self.points = list(points)
        self._times = [p.time_from_start_s for p in self.points]
        self._start = start if start is not None else (self.points[0].position, 0.0)

    @property
    def end_time_s(self) -> float:
        """[s] time_from_start of the last point."""
        return self._times[-1]

    def points_reached(self, t_s: float) -> int:
        """How many points have a time_from_start at or before t_s."""
        return bisect.bisect_right(self._times, t_s + 1e-12)

    def sample(self, t_s: float) -> tuple[float, float]:
        """(position, velocity) of the controller's reference at t_s since the start."""
        first = self.points[0]
        if t_s <= first.time_from_start_s:
            if first.time_from_start_s <= 0.0:
                return first.position, first.velocity or 0.0
            return self._piece(self._start[0], self._start[1], first, first.time_from_start_s,
                               max(t_s, 0.0))
        if t_s >= self.end_time_s:
            return self.points[-1].position, 0.0
        k = bisect.bisect_right(self._times, t_s) - 1
        a, b = self.points[k], self.points[k + 1]
        h = b.time_from_start_s - a.time_from_start_s
        return self._piece(a.position, a.velocity, b, h, t_s - a.time_from_start_s)

    @staticmethod
    def _piece(p0: float, v0: float | None, b: TrajectoryPoint, h: float,
               s: float) -> tuple[float, float]:
        if v0 is None or b.velocity is None:  # positions only: JTC interpolates linearly
            slope = (b.position - p0) / h
            return p0 + slope * s, slope
        return _cubic(p0, v0, b.position, b.velocity, h, s)


@dataclass(frozen=True)
class TrackingVerdict:
    """What the JointState samples say about the running trajectory."""

    executed: int  # points whose time has passed while the joint followed
    done: bool  # past the end, within goal_tolerance of the last point
    error: str  # "" : nothing wrong


class TrackingMonitor:
    """Whether the joint follows a trajectory sent at ``start_s`` (the bridge's clock).

    ERROR (a message) when JointState stops coming for ``state_timeout_s``; when the
    reference has gone more than ``path_tolerance`` from where the joint started and,
    ``state_timeout_s`` later, the joint has not moved half as far (a controller that
    refused the trajectory holds the joint where it was; a jump's stroke is shorter
    than any timeout, so this is checked apart from the path); when the measured
    position stays more than ``path_tolerance`` off the reference for longer than
    ``state_timeout_s``; or when the joint is not within ``goal_tolerance`` of the last
    point ``goal_time_tolerance_s`` after the end. Positions in joint units.
    """

    def __init__(self, trajectory: SplineTrajectory, start_s: float, *, state_timeout_s: float,
                 path_tolerance: float, goal_tolerance: float,
                 goal_time_tolerance_s: float) -> None:
        self.trajectory = trajectory
        self.start_s = start_s
        self.state_timeout_s = state_timeout_s
        self.path_tolerance = path_tolerance
        self.goal_tolerance = goal_tolerance
        self.goal_time_tolerance_s = goal_time_tolerance_s
        self._off_since: float | None = None
        self._worst = 0.0
        self._origin = trajectory.points[0].position
        self._away_since: float | None = None  # when the reference left the origin
        self._reference_excursion = 0.0
        self._joint_excursion = 0.0
        self._done = False
        self._error = ""

    def update(self, now_s: float, last_state_s: float | None,
               measured: float | None) -> TrackingVerdict:
        """The verdict at now_s, given the last JointState's arrival time and position."""
        t = now_s - self.start_s
        reached = self.trajectory.points_reached(t)
        if self._error or self._done:
            return TrackingVerdict(len(self.trajectory.points) if self._done else reached,
                                   self._done, self._error)
        if last_state_s is None or measured is None or now_s - last_state_s > \
                self.state_timeout_s:
            since = "none since the start" if last_state_s is None else \
                f"none for {now_s - last_state_s:.3g} s"
            self._error = (f"no JointState of the joint within state_timeout_s = "
                           f"{self.state_timeout_s:g} s ({since}): the controller or its "
                           f"state broadcaster stopped")
            return TrackingVerdict(reached, False, self._error)
        reference, _ = self.trajectory.sample(t)
        off = abs(measured - reference)
        self._reference_excursion = max(self._reference_excursion,
                                        abs(reference - self._origin))
        self._joint_excursion = max(self._joint_excursion, abs(measured - self._origin))
        if self._away_since is None and self._reference_excursion > self.path_tolerance:
            self._away_since = now_s
        still = self._joint_excursion < 0.5 * self.path_tolerance
        if still and self._away_since is not None:
            if now_s - self._away_since > self.state_timeout_s:
                self._error = (
                    f"the joint does not follow the trajectory: it moved "
                    f"{self._joint_excursion:.4g} from where it started while the reference went "
                    f"{self._reference_excursion:.4g} away ({now_s - self._away_since:.3g} s, "
                    f"state_timeout_s {self.state_timeout_s:g}): the controller did not take "
                    f"the trajectory (wrong joint name, not active?)")
                return TrackingVerdict(reached, False, self._error)
            return TrackingVerdict(reached, False, "")
        if t <= self.trajectory.end_time_s:
            if off > self.path_tolerance:
                self._off_since = now_s if self._off_since is None else self._off_since
                self._worst = max(self._worst, off)
                if now_s - self._off_since > self.state_timeout_s:
                    self._error = (
                        f"the joint does not follow the trajectory: {off:.4g} from the "
                        f"reference ({measured:.6g} measured, {reference:.6g} commanded) for "
                        f"{now_s - self._off_since:.3g} s, more than path_tolerance "
                        f"{self.path_tolerance:g} for longer than state_timeout_s "
                        f"{self.state_timeout_s:g} s: the controller did not take the "
                        f"trajectory (wrong joint name, not active?) or cannot track it")
            else:
                self._off_since = None
            return TrackingVerdict(reached, False, self._error)
        last = self.trajectory.points[-1].position
        if abs(measured - last) <= self.goal_tolerance:
            self._done = True
            return TrackingVerdict(len(self.trajectory.points), True, "")
        late = t - self.trajectory.end_time_s
        if late > self.goal_time_tolerance_s:
            self._error = (f"the joint did not reach the last point: {measured:.6g} measured, "
                           f"{last:.6g} commanded, {abs(measured - last):.4g} off (goal "
                           f"tolerance {self.goal_tolerance:g}) {late:.3g} s after the "
                           f"trajectory's end (goal_time_tolerance_s "
                           f"{self.goal_time_tolerance_s:g}): the controller did not take "
                           f"the trajectory or cannot track it")
        return TrackingVerdict(reached, False, self._error)
