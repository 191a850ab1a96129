"""``ros2_control``: the plan as one JointTrajectory for a joint_trajectory_controller.

The plugin's ROS half (the ROS-free half is :mod:`terrain_jump.hardware.ros2_control`).
For labs whose actuator already runs under ros2_control: the executor's PVT
segments are buffered by :meth:`Ros2ControlBridge.write` (the "buffer" holds the
whole plan, since the controller takes the whole trajectory at once: the depth
is the plan's point count), :meth:`~Ros2ControlBridge.start_motion` publishes
them as one ``trajectory_msgs/JointTrajectory`` on
``/<controller_name>/joint_trajectory`` (or sends it as a
``FollowJointTrajectory`` goal with ``use_action``, where control_msgs is
installed), and ``sensor_msgs/JointState`` on ``joint_states_topic`` gives the
measured position and velocity. Points are relative to the joint's position at
:meth:`~Ros2ControlBridge.prepare_motion`: ``q = q_start + (z_d - z_d(0)) *
units_per_m``.

The topic interface has no answer: a controller that refuses a trajectory (a
joint it does not have, say) only logs it and holds the joint. So the plugin
watches the joint (:class:`~terrain_jump.hardware.ros2_control.TrackingMonitor`):
no JointState for ``state_timeout_s``, the joint off the trajectory by more than
``path_tolerance_m`` for as long, or not within ``goal_tolerance_m`` of the last
point ``goal_time_tolerance_s`` after the end is an ERROR saying so; and it quotes
the controller's last warning or error on /rosout when there is one.
:meth:`~Ros2ControlBridge.emergency_stop` publishes an empty trajectory (JTC's
documented "stop and hold the current position") and then a one-point trajectory
at the last measured position, for controller versions that refuse empty ones.

Each plugin owns an rclpy Context (on ``ros_domain_id``, or the environment's
domain), a node and an executor thread, so it works in any process: the
executor node's, a CLI's, a test's.
"""

from __future__ import annotations

import importlib
import itertools
import math
import os
import threading
import time
from collections.abc import Sequence
from typing import Any, ClassVar, NoReturn

import rclpy
from rcl_interfaces.msg import Log
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from terrain_jump.hardware import ros2_control as rc
from terrain_jump.hardware.interface import (
    ActuatorState,
    BufferStatus,
    CallbackReturn,
    HardwarePlugin,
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
from terrain_jump.parameter_spec import ParameterSpec

__all__ = ["Ros2ControlBridge", "trajectory_message"]

_NAMES = itertools.count()
_POLL_S = 0.01
#: [s] At most this long the plugin, going away, waits for the controller to acknowledge
#: what it last sent (reliable QoS): a stop published just before the node is destroyed
#: is otherwise lost with it. A matched reader of a dead process (until its DDS lease
#: ends) never acknowledges, hence the bound.
CLOSE_ACK_TIMEOUT_S = 0.5
# A trajectory and a stop are sent reliably, as JTC subscribes (SystemDefaultsQoS).
_COMMAND_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE,
                          history=HistoryPolicy.KEEP_LAST, depth=10)
# Best effort matches a reliable or best-effort state publisher alike.
_STATE_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE,
                        history=HistoryPolicy.KEEP_LAST, depth=20)
_HOLD_TIME_S = 0.001  # the stop's one point: reached at once from where the joint is


def trajectory_message(joint_name: str, points: Sequence[rc.TrajectoryPoint]) -> JointTrajectory:
    """A JointTrajectory of one joint (header stamp 0: the controller starts it on receipt)."""
    message = JointTrajectory()
    message.joint_names = [joint_name]
    for point in points:
        item = JointTrajectoryPoint()
        item.positions = [float(point.position)]
        if point.velocity is not None:
            item.velocities = [float(point.velocity)]
        sec, nanosec = rc.duration_parts(point.time_from_start_s)
        item.time_from_start.sec, item.time_from_start.nanosec = sec, nanosec
        message.points.append(item)
    return message


class Ros2ControlBridge(HardwarePlugin):
    """A joint under a ros2_control joint_trajectory_controller (see the module docstring)."""

    PARAMETERS: ClassVar[tuple[ParameterSpec, ...]] = rc.PARAMETERS

    def __init__(self) -> None:
        self.last_message = ""
        self._params: dict[str, Any] = {s.name: s.default for s in rc.PARAMETERS}
        self._context: Context | None = None
        self._node: Node | None = None
        self._executor: SingleThreadedExecutor | None = None
        self._thread: threading.Thread | None = None
        self._publisher: Any = None
        self._action_client: Any = None
        self._action_type: Any = None
        self._goal_handle: Any = None
        self._state_lock = threading.Lock()  # the latest JointState only (never held long)
        self._joint_state: tuple[float, float, float] | None = None  # (arrival, q, qdot)
        self._other_joints: list[str] = []  # joints of JointState messages without ours
        self._controller_log = ""  # the controller's last warning or error on /rosout
        self._reset_motion()
        self._stopped = ""

    def _reset_motion(self) -> None:
        self._schedule: SegmentSchedule | None = None
        self._segments: list[Segment] = []
        self._depth = 0
        self._start_joint = 0.0
        self._z0_m = 0.0
        self._trajectory: rc.SplineTrajectory | None = None
        self._monitor: rc.TrackingMonitor | None = None
        self._started_at: float | None = None
        self._ended = False
        self._frozen: tuple[int, float] | None = None  # (executed, commanded) at a stop

    # --- parameters -------------------------------------------------------------------

    @property
    def controller(self) -> str:
        return str(self._params["controller_name"]).strip("/")

    @property
    def joint(self) -> str:
        return str(self._params["joint_name"])

    @property
    def trajectory_topic(self) -> str:
        return f"/{self.controller}/joint_trajectory"

    @property
    def action_name(self) -> str:
        return f"/{self.controller}/follow_joint_trajectory"

    def _fail(self, message: str) -> NoReturn:
        self.last_message = message
        raise rc.Ros2ControlError(message)

    # --- lifecycle -----------------------------------------------------------------

    def on_configure(self, config: PluginConfig) -> CallbackReturn:
        self._params = {s.name: s.default for s in rc.PARAMETERS}
        self._params.update(config.parameters)
        self._action_type = None
        if not self.controller or not self.joint:
            self._fail("ros2_control.controller_name and ros2_control.joint_name must not be "
                       "empty")
        if float(self._params["units_per_m"]) == 0.0:
            self._fail("ros2_control.units_per_m must not be 0")
        if bool(self._params["use_action"]):
            try:
                module = importlib.import_module("control_msgs.action")
            except ImportError as exc:
                self._fail(f"ros2_control.use_action is true, but control_msgs is not "
                           f"installed here ({exc}): install ros-jazzy-control-msgs (a lab's "
                           f"ROS install has it) or set use_action false to send on "
                           f"{self.trajectory_topic}")
            self._action_type = module.FollowJointTrajectory
        self._open()
        try:
            self._connect()
        except rc.Ros2ControlError:
            self._close()
            raise
        via = self.action_name if self._action_client else self.trajectory_topic
        self.last_message = f"joint {self.joint!r} of {self.controller} via {via}"

        return CallbackReturn.SUCCESS

    def _open(self) -> None:
        """Context, node, publishers and subscriptions, and the executor thread."""
        domain = int(self._params["ros_domain_id"])
        context = Context()
        rclpy.init(context=context, domain_id=domain or None,
                   signal_handler_options=SignalHandlerOptions.NO)
        node = Node(f"terrain_jump_ros2_control_{os.getpid()}_{next(_NAMES)}", context=context)
        self._context, self._node = context, node
        self._publisher = node.create_publisher(JointTrajectory, self.trajectory_topic,
                                                _COMMAND_QOS)
        node.create_subscription(JointState, str(self._params["joint_states_topic"]),
                                 self._on_joint_state, _STATE_QOS)
        node.create_subscription(Log, "/rosout", self._on_log, 100)
        if self._action_type is not None:
            from rclpy.action import ActionClient

            self._action_client = ActionClient(node, self._action_type, self.action_name)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        self._executor = executor
        self._thread = threading.Thread(target=self._spin, name="ros2_control-bridge",
                                        daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        executor = self._executor
        if executor is None:
            return
        try:
            executor.spin()
        except ExternalShutdownException:
            pass

    def _connect(self) -> None:
        """Wait for the controller's subscriber (or action server) and the joint's state."""
        timeout = float(self._params["connect_timeout_s"])
        deadline = time.monotonic() + timeout
        where = f"ROS_DOMAIN_ID {self._domain_text()}"
        if self._action_client is not None:
            if not self._action_client.wait_for_server(timeout_sec=timeout):
                self._fail(f"no FollowJointTrajectory action server {self.action_name} within "
                           f"{timeout:g} s ({where}): is {self.controller} loaded and active "
                           f"(ros2 control list_controllers)?")
        else:
            while self._publisher.get_subscription_count() == 0:
                if time.monotonic() > deadline:
                    self._fail(f"no subscriber on {self.trajectory_topic} within {timeout:g} s "
                               f"({where}): is {self.controller} loaded and active "
                               f"(ros2 control list_controllers), and controller_name right?")
                time.sleep(_POLL_S)
        while self._latest() is None:
            if time.monotonic() > deadline:
                topic = self._params["joint_states_topic"]
                with self._state_lock:
                    others = list(self._other_joints)
                if others:
                    self._fail(f"JointState on {topic} has the joints {others}, not "
                               f"{self.joint!r}: check ros2_control.joint_name")
                self._fail(f"no JointState on {topic} within {timeout:g} s ({where}): is the "
                           f"joint_state_broadcaster running?")
            time.sleep(_POLL_S)

    def _domain_text(self) -> str:
        domain = int(self._params["ros_domain_id"])
        return str(domain) if domain else os.environ.get("ROS_DOMAIN_ID", "0") + " (environment)"

    def _close(self) -> None:
        executor, self._executor = self._executor, None
        node, self._node = self._node, None
        context, self._context = self._context, None
        thread, self._thread = self._thread, None
        publisher = self._publisher
        self._publisher = self._action_client = self._goal_handle = None
        if publisher is not None:
            publisher.wait_for_all_acked(Duration(seconds=CLOSE_ACK_TIMEOUT_S))
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        if context is not None and context.ok():
            rclpy.shutdown(context=context)
        if thread is not None:
            thread.join(timeout=2.0)
        with self._state_lock:
            self._joint_state = None

    def on_activate(self) -> CallbackReturn:
        # The controller holds the joint while active: there is nothing to power on. The
        # joint must still be reported, fresh.
        self._require_fresh_state()
        self._stopped = ""
        self._reset_motion()
        return CallbackReturn.SUCCESS

    def on_deactivate(self) -> CallbackReturn:
        if self._in_motion():
            self._send_stop()
        self._reset_motion()
        return CallbackReturn.SUCCESS

    def on_cleanup(self) -> CallbackReturn:
        self._close()
        return CallbackReturn.SUCCESS

    def on_shutdown(self) -> CallbackReturn:
        if self._in_motion():
            self._send_stop()
        self._close()
        return CallbackReturn.SUCCESS

    def on_error(self) -> CallbackReturn:
        if self._publisher is not None and self._in_motion():
            self._send_stop()
        self._close()
        return CallbackReturn.SUCCESS

    # --- ROS callbacks (the executor thread) --------------------------------------------

    def _on_joint_state(self, message: JointState) -> None:
        names = list(message.name)
        try:
            k = names.index(self.joint)
        except ValueError:
            with self._state_lock:
                self._other_joints = names
            return
        position = float(message.position[k]) if k < len(message.position) else math.nan
        velocity = float(message.velocity[k]) if k < len(message.velocity) else 0.0
        with self._state_lock:
            self._joint_state = (time.monotonic(), position, velocity)

    def _on_log(self, message: Log) -> None:
        # JTC refuses a trajectory with an error in its own logger (the controller's name).
        if message.level >= Log.WARN and message.name.split(".")[-1] == self.controller:
            self._controller_log = str(message.msg)

    def _latest(self) -> tuple[float, float, float] | None:
        with self._state_lock:
            return self._joint_state

    def _require_fresh_state(self) -> tuple[float, float, float]:
        state = self._latest()
        timeout = float(self._params["state_timeout_s"])
        if state is None or time.monotonic() - state[0] > timeout:
            age = "never" if state is None else f"{time.monotonic() - state[0]:.3g} s ago"
            raise rc.Ros2ControlError(
                f"no fresh JointState of {self.joint!r} on {self._params['joint_states_topic']} "
                f"(last: {age}; state_timeout_s {timeout:g}): the controller or its state "
                f"broadcaster stopped")
        return state

    # --- state -----------------------------------------------------------------------

    def _in_motion(self) -> bool:
        return (self._started_at is not None and not self._stopped
                and not (self._monitor is not None and self._verdict().done))

    def _verdict(self) -> rc.TrackingVerdict:
        assert self._monitor is not None
        state = self._latest()
        verdict = self._monitor.update(time.monotonic(), None if state is None else state[0],
                                       None if state is None else state[1])
        if verdict.error and self._controller_log and "controller says" not in verdict.error:
            verdict = rc.TrackingVerdict(
                verdict.executed, verdict.done,
                f"{verdict.error}; {self.controller} says: {self._controller_log}")
        return verdict

    def _to_m(self, joint_value: float) -> float:
        return self._z0_m + (joint_value - self._start_joint) / float(self._params["units_per_m"])

    def read(self) -> ReadResult:
        if self._node is None:
            return ReadResult(ReturnType.ERROR, "the ros2_control bridge is not configured")
        state = self._latest()
        if state is None:
            return ReadResult(ReturnType.ERROR, f"no JointState of {self.joint!r} yet")
        now = time.monotonic()
        units = float(self._params["units_per_m"])
        fault = ""
        if self._frozen is not None:
            commanded = self._frozen[1]
        elif self._trajectory is not None and self._started_at is not None:
            commanded = self._to_m(self._trajectory.sample(now - self._started_at)[0])
        else:
            commanded = self._to_m(state[1])
        if self._monitor is not None and self._frozen is None:
            fault = self._verdict().error
        if self._stopped:
            fault = f"emergency stop: {self._stopped}"
        if not fault and now - state[0] > float(self._params["state_timeout_s"]):
            fault = f"JointState of {self.joint!r} is {now - state[0]:.3g} s old"
        actuator = ActuatorState(
            time_s=0.0 if self._started_at is None else now - self._started_at,
            position_m=self._to_m(state[1]), velocity_m_per_s=state[2] / units,
            commanded_position_m=commanded, in_motion=self._in_motion() and not fault,
            fault=fault)
        if fault and not self._stopped:
            return ReadResult(ReturnType.ERROR, fault, actuator)
        return ReadResult(ReturnType.OK, "", actuator)

    # --- motion --------------------------------------------------------------------------

    def segment_timing(self) -> SegmentTiming:
        # time_from_start has nanoseconds: any duration; long ones make a coarse spline.
        return SegmentTiming(default_s=int(self._params["segment_ms"]) * 1e-3, min_s=1e-3,
                             max_s=1.0)

    def buffer_status(self) -> BufferStatus:
        """The plan as the buffer: free slots until start_motion, then the points to go.

        Raises :class:`~terrain_jump.hardware.ros2_control.Ros2ControlError` when the
        joint does not follow (the streaming loop stops on it)."""
        if self._frozen is not None:
            executed = self._frozen[0]
            return BufferStatus(self._depth, self._depth - (len(self._segments) - executed),
                                executed)
        if self._monitor is None:
            return BufferStatus(self._depth, self._depth - len(self._segments), 0)
        verdict = self._verdict()
        if verdict.error:
            raise rc.Ros2ControlError(verdict.error)
        executed = min(verdict.executed, len(self._segments))
        return BufferStatus(self._depth, self._depth - (len(self._segments) - executed),
                            executed, motion_done=verdict.done and self._ended)

    def check_link(self, schedule: SegmentSchedule) -> LinkCheck:
        """The trajectory goes whole in one message: its size against max_message_kib."""
        size = rc.message_bytes(schedule.segment_count, [self.joint])
        limit = int(self._params["max_message_kib"]) * 1024
        if size > limit:
            return LinkCheck(False, f"the trajectory of {schedule.segment_count} points is "
                             f"{size / 1024:.1f} KiB, more than max_message_kib "
                             f"{limit // 1024} by {(size - limit) / 1024:.1f} KiB: use longer "
                             f"segments (segment_ms) or raise the limit",
                             required_segments_per_s=schedule.segments_per_s,
                             utilisation=size / limit)
        return LinkCheck(True, f"one {size / 1024:.1f} KiB message of {schedule.segment_count} "
                         f"points (the controller holds the whole trajectory: it cannot run "
                         f"dry)", required_segments_per_s=schedule.segments_per_s,
                         predicted_min_fill=0, utilisation=size / limit)

    def prepare_motion(self, schedule: SegmentSchedule) -> Result:
        if self._stopped:
            return Result.error(f"stopped ({self._stopped}): deactivate first")
        check = self.check_link(schedule)
        if not check.ok:
            return Result.error(check.message)
        try:
            state = self._require_fresh_state()
        except rc.Ros2ControlError as exc:
            return Result.error(str(exc))
        self._reset_motion()
        self._controller_log = ""
        self._schedule = schedule
        self._depth = schedule.segment_count
        self._start_joint = state[1]
        return Result.success()

    def write(self, segments: Sequence[Segment]) -> WriteResult:
        if self._stopped:
            return WriteResult(ReturnType.ERROR, f"stopped ({self._stopped})")
        if self._schedule is None:
            return WriteResult(ReturnType.ERROR, "write before prepare_motion")
        if self._started_at is not None:
            if not segments:
                return WriteResult(ReturnType.OK, "", 0)
            return WriteResult(ReturnType.ERROR, "the trajectory went whole to the controller "
                               "at start_motion: no points can follow it")
        take = min(len(segments), self._depth - len(self._segments))
        for accepted, segment in enumerate(segments[:take]):
            expected = len(self._segments)
            if segment.index != expected:
                return WriteResult(ReturnType.ERROR, f"point {segment.index} out of order "
                                   f"(expected {expected})", accepted)
            self._segments.append(segment)
        return WriteResult(ReturnType.OK, "", take)

    def start_motion(self) -> Result:
        if self._stopped:
            return Result.error(f"stopped ({self._stopped})")
        if not self._segments:
            return Result.error("start_motion with no points written")
        if len(self._segments) < self._depth:
            return Result.error(f"the controller takes the whole trajectory at once: "
                                f"{len(self._segments)} of {self._depth} points written")
        self._z0_m = float(self._segments[0].position_m)
        points = rc.trajectory_points(self._segments, start_position=self._start_joint,
                                      z0_m=self._z0_m,
                                      units_per_m=float(self._params["units_per_m"]))
        problem = rc.validate_trajectory([self.joint], points, [self.joint])
        if problem:
            return Result.error(f"the trajectory is not one a controller takes: {problem}")
        state = self._latest()
        trajectory = rc.SplineTrajectory(points, None if state is None else state[1:])
        message = trajectory_message(self.joint, points)
        try:
            if self._action_client is not None:
                self._send_goal(message)
            else:
                self._publisher.publish(message)
        except rc.Ros2ControlError as exc:
            return Result.error(str(exc))
        now = time.monotonic()
        self._trajectory, self._started_at = trajectory, now
        self._monitor = rc.TrackingMonitor(
            trajectory, now, state_timeout_s=float(self._params["state_timeout_s"]),
            path_tolerance=float(self._params["path_tolerance_m"]) * abs(
                float(self._params["units_per_m"])),
            goal_tolerance=float(self._params["goal_tolerance_m"]) * abs(
                float(self._params["units_per_m"])),
            goal_time_tolerance_s=float(self._params["goal_time_tolerance_s"]))
        return Result.success()

    def _send_goal(self, message: JointTrajectory) -> None:
        """The FollowJointTrajectory path (control_msgs installed): the goal must be accepted."""
        goal = self._action_type.Goal()
        goal.trajectory = message
        sec, nanosec = rc.duration_parts(float(self._params["goal_time_tolerance_s"]))
        goal.goal_time_tolerance.sec, goal.goal_time_tolerance.nanosec = sec, nanosec
        future = self._action_client.send_goal_async(goal)
        deadline = time.monotonic() + float(self._params["connect_timeout_s"])
        while not future.done():
            if time.monotonic() > deadline:
                raise rc.Ros2ControlError(f"{self.action_name} did not answer the goal")
            time.sleep(_POLL_S)
        handle = future.result()
        if handle is None or not handle.accepted:
            raise rc.Ros2ControlError(f"{self.controller} rejected the trajectory goal"
                                      + (f": {self._controller_log}" if self._controller_log
                                         else ""))
        self._goal_handle = handle

    def end_motion(self) -> Result:
        self._ended = True
        return Result.success()

    def emergency_stop(self, reason: str) -> Result:
        self._stopped = reason or "emergency stop"
        if self._frozen is None and self._started_at is not None:
            executed = 0
            commanded = self._to_m(self._start_joint)
            if self._trajectory is not None:
                t = time.monotonic() - self._started_at
                executed = min(self._trajectory.points_reached(t), len(self._segments))
                commanded = self._to_m(self._trajectory.sample(t)[0])
            self._frozen = (executed, commanded)
        if self._publisher is None:
            return Result.success()
        try:
            self._send_stop()
        except Exception as exc:  # must not raise (the contract)
            return Result.error(f"the stop could not be sent: {exc}")
        return Result.success()

    def _send_stop(self) -> None:
        """An empty trajectory (hold here), then one point at the joint's last position."""
        if self._goal_handle is not None:
            self._goal_handle.cancel_goal_async()
        publisher = self._publisher
        if publisher is None:
            return
        publisher.publish(trajectory_message(self.joint, []))
        state = self._latest()
        if state is not None:
            publisher.publish(trajectory_message(
                self.joint, [rc.TrajectoryPoint(_HOLD_TIME_S, state[1], 0.0)]))
