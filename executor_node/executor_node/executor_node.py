"""The executor node: serves the /execute_jump action on the rig's hardware plugin.

Thin rclpy glue around ``terrain_jump.execution.Executor`` (plan checks, the
time-indexed streamer, the statistics) and
``terrain_jump.hardware.component.HardwareComponent`` (the plugin's lifecycle,
locking, watchdog); no physics and no streaming logic here.

Lifecycle: a managed node (rclpy.lifecycle). ``configure`` loads the plugin
named by the parameter ``plugin`` and configures it with robot.yaml + the
rig's ``terrain`` and the plugin's own parameters ('<plugin>.<name>'),
``activate`` / ``deactivate`` / ``cleanup`` / ``shutdown`` are the component's.
With ``auto_activate`` (default true) the node configures and activates itself
at start-up, so the suite runs without a lifecycle manager; a failure there
stops the start (exit 1) with the component's message (an unknown plugin
names the installed ones).

Goals: a plan, or the id of the latest plan latched on /jump_plan. Every goal
is accepted and answered by its result (a refusal carries its reason, which a
rejected goal could not): not active, no such plan, busy with another jump
(one at a time: ``status: busy``), a plan the checks refuse (``rejected``, the
reason: NaN, times, stroke / force / speed limits, another terrain or
parameter set than the rig's unless ``allow_other_rig``, the link budget).
``dry_run`` runs every check and moves nothing. During a jump: feedback
(progress, elapsed, commanded and measured position), actuator states
published in batches on /actuator_state, and the camera's samples on
/rod_track when the plugin is a camera (the ``sim`` rig is). Cancel ends the
motion with an emergency stop and a safe state (``canceled``). After a fault
(the plugin's error, a stalled plugin caught by the watchdog) the goal is
aborted with the reason and the hardware deactivated and activated again (by
the Executor), so the node keeps serving.

Signals: SIGINT / SIGTERM cancel the jump in progress (the rig stops safely),
deactivate and shut the hardware down, exit code 0 (terrain_jump.ros.node.run_node).
A process killed outright takes its in-process sim rig with it; the next start
is a fresh configure.

Parameters: see params/executor_node.yaml and the ROS-free table
terrain_jump.ros.parameters.executor_parameters().
"""

from __future__ import annotations

import array
import sys
import threading
import time
import traceback
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.lifecycle import LifecycleNodeMixin, LifecycleState, TransitionCallbackReturn
from terrain_msgs.action import ExecuteJump
from terrain_msgs.msg import ActuatorStateBatch, JumpPlan, RodTrackBatch

from terrain_jump import topics
from terrain_jump.ros import conversions
from terrain_jump.ros.node import StartupError, SuiteNode, run_node
from terrain_jump.ros.parameters import executor_parameters, plugin_parameter_tables
from terrain_jump.ros.qos import qos_profile

NODE_NAME = "executor_node"
#: Feedback messages per second at most (the streamer reports every pass).
FEEDBACK_RATE_HZ = 20.0
#: How long stop() waits for a canceled jump to reach its safe state [s].
STOP_WAIT_S = 3.0


@dataclass
class _Job:
    """The goal being executed."""

    plan_id: str
    started: float  # time.monotonic()
    started_unix_s: float  # host time at the start (the batches' stamps)
    cancel: threading.Event = field(default_factory=threading.Event)
    last_feedback: float = 0.0


class ExecutorNode(LifecycleNodeMixin, SuiteNode):
    """ROS face of the core Executor on one hardware plugin. Raises StartupError."""

    def __init__(
        self,
        *,
        node_name: str = NODE_NAME,
        argv: list[str] | None = None,
        plugin_classes: Mapping[str, type] | None = None,
        **node_kwargs: Any,
    ) -> None:
        # Plugins given here (tests) are found by name before the installed ones.
        self._plugin_classes = dict(plugin_classes or {})
        tables = plugin_parameter_tables()
        tables.update({name: tuple(cls.PARAMETERS) for name, cls in self._plugin_classes.items()})
        self.PARAMETERS = executor_parameters(tables)  # declared by SuiteNode
        self._plugin_tables = tables
        SuiteNode.__init__(self, node_name, argv=argv, **node_kwargs)
        LifecycleNodeMixin.__init__(self, enable_communication_interface=True)

        self._lock = threading.Lock()  # guards _job
        self._job: _Job | None = None
        self._idle = threading.Event()
        self._idle.set()
        self._stopping = threading.Event()
        self._latest_plan: JumpPlan | None = None
        self._states: list[Any] = []  # ActuatorState, not yet published
        self._states_lock = threading.Lock()
        self._publish_lock = threading.Lock()

        self._plugin_name = str(self.get_parameter("plugin").value).strip()
        self._terrain = str(self.get_parameter("terrain").value).strip()
        self._model = self._load_model()
        self._component: Any = None
        self._executor: Any = None
        if self.get_parameter("auto_activate").value:
            # Before anything is served: a rig that cannot start must not look like one.
            try:
                self._auto_activate()
            except StartupError:
                self.destroy_node()
                raise

        self._state_pub = self.create_publisher(
            ActuatorStateBatch, topics.ACTUATOR_STATE_TOPIC,
            qos_profile(topics.ACTUATOR_STATE_QOS),
        )
        self._track_pub = self.create_publisher(
            RodTrackBatch, topics.ROD_TRACK_TOPIC, qos_profile(topics.ROD_TRACK_QOS)
        )
        self._frames: _Frames | None = None
        if self.get_parameter("camera_frames").value:
            self._frames = _Frames(self)
        self._plan_sub = self.create_subscription(
            JumpPlan, topics.JUMP_PLAN_TOPIC, self._on_jump_plan,
            qos_profile(topics.JUMP_PLAN_QOS),
        )
        rate_hz = float(self.get_parameter("state_batch_rate_hz").value)
        self._batch_timer = self.create_timer(
            1.0 / rate_hz, self._publish_batches, callback_group=MutuallyExclusiveCallbackGroup()
        )
        self._action = ActionServer(
            self, ExecuteJump, topics.EXECUTE_JUMP_ACTION,
            execute_callback=self._execute,
            goal_callback=lambda _goal: GoalResponse.ACCEPT,
            cancel_callback=self._on_cancel,
            callback_group=ReentrantCallbackGroup(),
        )
        self.get_logger().info(
            f"ready: serving {topics.EXECUTE_JUMP_ACTION} with plugin {self._plugin_name!r} "
            f"on {self._terrain} (hardware {self.hardware_state()}); publishing "
            f"{topics.ACTUATOR_STATE_TOPIC}"
            + (f" and {topics.ROD_TRACK_TOPIC}" if self._camera() is not None else "")
        )

    # -- start-up ------------------------------------------------------------
    def _load_model(self) -> Any:
        from terrain_jump.errors import TerrainJumpError
        from terrain_jump.params import load_model_params
        from terrain_jump.resources import default_params_dir

        text = str(self.get_parameter("params_dir").value).strip()
        params_dir = Path(text).expanduser() if text else default_params_dir()
        if not params_dir.is_dir():
            raise StartupError(f"params_dir {str(params_dir)!r} is not a directory")
        try:
            return load_model_params(self._terrain, params_dir)
        except (TerrainJumpError, OSError) as exc:
            raise StartupError(
                f"parameter terrain {self._terrain!r}: cannot load robot.yaml and the "
                f"terrain from {params_dir}: {exc}"
            ) from exc

    def _auto_activate(self) -> None:
        for step, trigger in (("configure", self.trigger_configure),
                              ("activate", self.trigger_activate)):
            if trigger() != TransitionCallbackReturn.SUCCESS:
                raise StartupError(
                    f"plugin {self._plugin_name!r}: {step} failed: {self._last_transition}"
                )

    def _plugin_parameters(self) -> dict[str, object]:
        """The plugin's own parameters, '<plugin>.' stripped (the component checks them)."""
        prefix = f"{self._plugin_name}."
        return {
            spec.name: self.get_parameter(f"{prefix}{spec.name}").value
            for spec in self._plugin_tables.get(self._plugin_name, ())
        }

    # -- lifecycle: the component's transitions ---------------------------------
    _last_transition = ""

    def _transition(self, name: str, result: Any) -> TransitionCallbackReturn:
        from terrain_jump.hardware.interface import CallbackReturn

        self._last_transition = result.message or str(result.status)
        if result.status is CallbackReturn.SUCCESS:
            self.log_info(f"hardware {name}: {result.state}")
            return TransitionCallbackReturn.SUCCESS
        self.get_logger().error(f"hardware {name} {result.status}: {result.message}")
        if result.status is CallbackReturn.ERROR:
            return TransitionCallbackReturn.ERROR
        return TransitionCallbackReturn.FAILURE

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        from terrain_jump.execution.executor import Executor
        from terrain_jump.hardware.component import HardwareComponent

        self._component = HardwareComponent(
            self._plugin_name,
            watchdog_timeout_s=float(self.get_parameter("watchdog_timeout_s").value),
            plugin_class=self._plugin_classes.get(self._plugin_name),
        )
        result = self._component.configure(self._model, self._terrain, self._plugin_parameters())
        code = self._transition("configure", result)
        if code == TransitionCallbackReturn.SUCCESS:
            self._executor = Executor(self._component)
        return code

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        code = self._transition("activate", self._component.activate())
        if code == TransitionCallbackReturn.SUCCESS:
            return super().on_activate(state)  # activates lifecycle publishers (none)
        return code

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._cancel_active_and_wait()
        return self._transition("deactivate", self._component.deactivate())

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        code = self._transition("cleanup", self._component.cleanup())
        self._executor = None
        return code

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._cancel_active_and_wait()
        if self._component is None:
            return TransitionCallbackReturn.SUCCESS
        return self._transition("shutdown", self._component.shutdown())

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.get_logger().error(f"lifecycle error in {state.label}: {self._last_transition}")
        return TransitionCallbackReturn.SUCCESS  # back to unconfigured

    def hardware_state(self) -> str:
        """The hardware component's lifecycle state in words ('unconfigured' before any)."""
        return "unconfigured" if self._component is None else str(self._component.state)

    def _camera(self) -> Any:
        return None if self._component is None else self._component.camera()

    # -- /jump_plan ----------------------------------------------------------------
    def _on_jump_plan(self, msg: JumpPlan) -> None:
        self._latest_plan = msg

    # -- /execute_jump -----------------------------------------------------------
    def _on_cancel(self, goal_handle: Any) -> CancelResponse:
        with self._lock:
            job = self._job
        if job is not None:
            job.cancel.set()  # the streamer stops at its next pass, in a safe state
        return CancelResponse.ACCEPT

    def _result(self, status: str, message: str, plan_id: str = "") -> Any:
        result = ExecuteJump.Result()
        result.success = status in ("succeeded", "dry_run")
        result.status = status
        result.message = message
        result.plan_id = plan_id
        return result

    def _plan_of(self, goal: Any) -> tuple[Any, str]:
        """The goal's core Plan, or (None, why not)."""
        msg = goal.plan
        if not msg.id and not msg.time:
            wanted = goal.plan_id.strip()
            latest = self._latest_plan
            if not wanted:
                return None, "give a plan or a plan_id (the id of the latest plan on /jump_plan)"
            if latest is None:
                return None, (f"no plan {wanted!r}: nothing has been published on "
                              f"{topics.JUMP_PLAN_TOPIC} yet (ask /plan_jump first)")
            if latest.id != wanted:
                return None, (f"no plan {wanted!r}: the latest plan on "
                              f"{topics.JUMP_PLAN_TOPIC} is {latest.id!r}")
            msg = latest
        try:
            # The executor's checks name what is wrong (NaN, times, limits...).
            return conversions.msg_to_plan(msg, validate=False), ""
        except Exception as exc:
            return None, f"not a usable plan: {type(exc).__name__}: {exc}"

    def _execute(self, goal_handle: Any) -> Any:
        goal = goal_handle.request
        what = goal.plan.id or goal.plan_id or "(no id)"
        with self._lock:
            busy = self._job
            if busy is None and not self._stopping.is_set():
                job = _Job(what, time.monotonic(), time.time())
                self._job = job
                self._idle.clear()
        if busy is not None or self._stopping.is_set():
            message = ("busy: the executor is shutting down" if busy is None else
                       f"busy: executing plan {busy.plan_id!r} (for "
                       f"{time.monotonic() - busy.started:.1f} s); one jump at a time, "
                       f"send the goal again when that one has ended")
            self.get_logger().warning(f"execute_jump {what}: {message}")
            goal_handle.abort()
            return self._result("busy", message, what)
        try:
            result, outcome = self._run(goal, goal_handle, job)
        except Exception as exc:  # never let a goal take the node down
            self.get_logger().error(f"execute_jump {what}: internal error:\n"
                                    f"{traceback.format_exc()}")
            result = self._result("internal_error", f"internal error in the executor node: "
                                  f"{type(exc).__name__}: {exc} (traceback in its log)", what)
            outcome = "abort"
            self._recover(str(exc))
        finally:
            self._publish_batches()
            with self._lock:
                self._job = None
                self._idle.set()
        if outcome == "canceled" and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif result.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result

    def _run(self, goal: Any, goal_handle: Any, job: _Job) -> tuple[Any, str]:
        """Check and (unless dry_run) stream the goal's plan; (result, outcome)."""
        from terrain_jump.hardware.interface import LifecycleState as HwState

        what = job.plan_id
        plan, why = self._plan_of(goal)
        if plan is None:
            self.get_logger().warning(f"execute_jump {what}: rejected: {why}")
            return self._result("rejected", why, what), "abort"
        job.plan_id = plan.id
        hw = self.hardware_state()
        if self._executor is None or hw != HwState.ACTIVE:
            why = (f"the hardware ({self._plugin_name}) is {hw}, not active: "
                   f"`ros2 lifecycle set /{self.get_name()} configure` and `activate` "
                   f"(or start with auto_activate true)")
            return self._result("rejected", why, plan.id), "abort"
        if goal.plugin.strip() and goal.plugin.strip() != self._plugin_name:
            why = (f"the goal asks for plugin {goal.plugin.strip()!r}, this executor runs "
                   f"{self._plugin_name!r} (start it with plugin:={goal.plugin.strip()})")
            self.get_logger().warning(f"execute_jump {plan.id}: rejected: {why}")
            return self._result("rejected", why, plan.id), "abort"
        self.log_info(f"execute_jump {plan.id}: checking the plan"
                      f"{' (dry run: nothing moves)' if goal.dry_run else ', then executing'}")
        from terrain_jump.execution.outcome import ExecutorBusyError, PlanRejectedError

        other_rig = bool(goal.allow_other_rig)
        try:
            # The Executor brings the drive to a safe state after any stop and re-arms it.
            stream = self._executor.execute(
                plan, dry_run=bool(goal.dry_run), cancel=job.cancel,
                on_feedback=lambda fb: self._feedback(goal_handle, job, fb),
                on_states=self._on_states, terrain_override=other_rig,
                parameters_override=other_rig,
            )
        except PlanRejectedError as exc:
            self.get_logger().warning(f"execute_jump {plan.id}: rejected: {exc}")
            return self._result("rejected", str(exc), plan.id), "abort"
        except ExecutorBusyError as exc:  # the node's own check comes first; kept for safety
            return self._result("busy", f"busy: {exc}", plan.id), "abort"
        result = conversions.execute_result(stream, plan.id)
        status = str(stream.status)
        line = f"execute_jump {plan.id}: {status}: {stream.message}"
        # rclpy wants one severity per call site: two calls, not one through a variable.
        if result.success:
            self.get_logger().info(line)
        else:
            self.get_logger().warning(line)
        return result, ("canceled" if status == "canceled" else "done")

    def _feedback(self, goal_handle: Any, job: _Job, fb: Any) -> None:
        now = time.monotonic()
        if now - job.last_feedback < 1.0 / FEEDBACK_RATE_HZ and fb.progress < 1.0:
            return
        job.last_feedback = now
        goal_handle.publish_feedback(conversions.execute_feedback(fb))

    def _on_states(self, states: Sequence[Any]) -> None:
        limit = int(self.get_parameter("state_batch_max_samples").value)
        with self._states_lock:
            self._states.extend(states)
            full = len(self._states) >= limit
        if full:
            self._publish_batches()

    def _publish_batches(self) -> None:
        """Publish the actuator states and camera samples gathered since the last batch."""
        with self._publish_lock:
            with self._lock:
                job = self._job
            plan_id = job.plan_id if job is not None else ""
            start = job.started_unix_s if job is not None else time.time()
            with self._states_lock:
                states, self._states = self._states, []
            if states:
                self._state_pub.publish(conversions.actuator_batch(states, plan_id, start))
            camera = self._camera()
            if camera is not None and self.context.ok():
                samples = camera.take_camera_samples()
                if len(samples.time_s):
                    self._track_pub.publish(conversions.rod_track_batch(samples, plan_id, start))
                    if self._frames is not None:
                        self._frames.publish(samples, start)

    def _recover(self, reason: str) -> None:
        """After an internal error: deactivate and activate the hardware again, so the next
        goal finds it ready (the Executor does this itself after a stop it saw)."""
        from terrain_jump.hardware.interface import LifecycleState as HwState

        component = self._component
        if component is None or (component.state is HwState.ACTIVE and not component.stalled):
            return
        self.get_logger().warning(f"recovering the hardware after: {reason}")
        for name, step in (("deactivate", component.deactivate),
                           ("activate", component.activate)):
            try:
                result = step()
            except Exception as exc:
                self.get_logger().error(f"recovery {name} raised {type(exc).__name__}: {exc}")
                return
            self.log_info(f"recovery {name}: {result.status} {result.message}".rstrip())

    # -- shutdown ------------------------------------------------------------------
    def _cancel_active_and_wait(self) -> None:
        with self._lock:
            job = self._job
        if job is not None:
            job.cancel.set()
            if not self._idle.wait(timeout=STOP_WAIT_S):
                self.log_info("the jump in progress did not end in time")

    def stop(self) -> None:
        """Cancel the jump in progress (safe state), then shut the hardware down."""
        self._stopping.set()
        self._cancel_active_and_wait()
        component = self._component
        if component is not None:
            try:
                component.deactivate()
                component.shutdown()
            except Exception as exc:  # the process ends anyway
                self.log_info(f"hardware shutdown: {type(exc).__name__}: {exc}")


class _Frames:
    """Rendered camera frames of the ball from the camera's samples (``camera_frames``):
    the sim rig's picture for the observer's image path. Stamps: the batches' clock
    (the jump's start + the sample's time)."""

    def __init__(self, node: ExecutorNode) -> None:
        from sensor_msgs.msg import Image

        from terrain_jump.observation.tracker import BallFrameRenderer

        def value(name: str) -> Any:
            return node.get_parameter(name).value

        self._image = Image
        self._shape = (int(value("camera_frame_rows")), int(value("camera_frame_columns")))
        self._mpp = float(value("camera_frame_metres_per_pixel"))
        self._zero_row = float(value("camera_frame_zero_row"))
        self._renderer = BallFrameRenderer(self._shape, radius_px=6.0)
        self._pub = node.create_publisher(Image, topics.CAMERA_IMAGE_TOPIC,
                                          qos_profile(topics.CAMERA_IMAGE_QOS))

    def publish(self, samples: Any, start_unix_s: float) -> None:
        rows, cols = self._shape
        for t_s, h_m in zip(samples.time_s, samples.rod_height_m, strict=True):
            frame = self._renderer.render(self._zero_row - float(h_m) / self._mpp, cols / 2.0)
            msg = self._image()
            msg.header.stamp = conversions.unix_to_time(max(start_unix_s + float(t_s), 0.0))
            msg.header.frame_id = "camera"
            msg.height, msg.width, msg.encoding, msg.step = rows, cols, "mono8", cols
            # An array.array('B') is taken as it is; bytes would be checked element by
            # element by the message's setter (32 k Python checks a frame).
            msg.data = array.array("B", frame.tobytes())
            self._pub.publish(msg)


def main(args: list[str] | None = None) -> int:
    """Console entry point ``executor_node``; returns the exit code."""
    return run_node(lambda argv: ExecutorNode(argv=argv), NODE_NAME, args)


if __name__ == "__main__":
    sys.exit(main())
