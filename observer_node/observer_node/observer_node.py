"""The observer node: the apex of every jump on /apex, and one MCAP bag per jump.

Thin rclpy glue around the core: ``terrain_jump.bags.recorder.JumpRecorder``
(pre-roll ring buffer, one rosbag2 bag per jump, write errors caught),
``terrain_jump.observation.apex.detect_apex`` and, for camera frames,
``terrain_jump.observation.tracker.BallTracker``.

Following the executor's jumps: the goal status topic
(``/execute_jump/_action/status``) says when a goal starts and when it ends,
including goals that end without a single sample (a refused plan, a fault
before motion) and a jump whose last batches trail its result; it is latched,
so an observer started mid-jump still learns of the running goal. The bag
itself opens with the first stream message (/actuator_state, /rod_track)
carrying the goal's plan id, because the status carries no plan id and the
bag's name does; a goal that never streams gets no bag. A new plan id on the
stream with no status seen (a lost status, an executor of another version)
starts a jump too, closed after ``idle_timeout_s`` of silence: the stream
alone would be a workable trigger, but only the status says a jump is over.
At the end the executor's result is fetched from the action's get_result
service and recorded on /execute_jump/result.

Recording: every subscription is ``raw=True``: the CDR bytes go into the bag
as received (log time = receive time); only the plan's id, the batches' plan
id and the camera samples are deserialized, for naming and the apex. A bag
holds the jump's own plan (kept by id from /jump_plan: the latest plan there
need not be the one executed), the pre-roll (``preroll_s``: the rest before
motion), /actuator_state (commanded z_d and the measured state),
/rod_track, the goal status, the camera frames (``track_frames``), the
observer's /apex and the executor's result, with the plan's parameter set
(``parameters_yaml``) and the observer's parameters in metadata custom_data.

Crash safety: SIGINT / SIGTERM finish the jump in progress (apex if it can be
found, bag closed with its metadata) before the node exits
(``terrain_jump.ros.node.run_node`` calls :meth:`ObserverNode.stop`). SIGKILL
leaves a bag flushed up to ``flush_interval_s`` ago, which ``terrain-jump bag
repair`` makes readable. A bag directory that cannot be written (read-only,
full) is an ERROR line per jump naming the directory and the reason; the node
goes on observing and publishing /apex, and the rest of the suite is not
affected.

Parameters: params/observer_node.yaml and
``terrain_jump.ros.parameters.OBSERVER_PARAMETERS``.
"""

from __future__ import annotations

import collections
import json
import math
import os
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from action_msgs.msg import GoalStatus, GoalStatusArray
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Image
from std_msgs.msg import String
from terrain_msgs.action import ExecuteJump
from terrain_msgs.msg import ActuatorStateBatch, ApexObservation, JumpPlan, RodTrackBatch

from terrain_jump import topics
from terrain_jump.bags.recorder import JumpRecorder
from terrain_jump.bags.writer import TopicSpec, suite_topics
from terrain_jump.observation.apex import ObservationError, detect_apex
from terrain_jump.observation.tracker import BallTracker
from terrain_jump.ros.node import SINGLE_THREADED, StartupError, SuiteNode, run_node
from terrain_jump.ros.parameters import OBSERVER_PARAMETERS
from terrain_jump.ros.qos import qos_profile

NODE_NAME = "observer_node"
DEFAULT_BAG_DIR = "~/terrain_jump_bags"
#: How long the end of a jump waits for the executor's result at most [s].
RESULT_WAIT_S = 2.0
#: The result is asked for again this often until it comes [s]: get_result is
#: idempotent, and a request or its response can be lost to DDS discovery.
RESULT_ASK_AGAIN_S = 0.5
#: Plans remembered by id (for the bag's name and metadata).
PLANS_KEPT = 20
#: Frames' heights kept for the image path (a minute at 1000 frames/s).
FRAMES_KEPT = 60_000
_ACTIVE = (GoalStatus.STATUS_ACCEPTED, GoalStatus.STATUS_EXECUTING)
_TERMINAL = (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_CANCELED, GoalStatus.STATUS_ABORTED)
#: A stream batch of a plan whose jump has ended belongs to that jump (a late one: the
#: last batches trail the goal's end) when it arrives within this long [s] of the end, or
#: when its samples go on past the last one that jump had on the same topic, however
#: late it comes (the camera's batches have been seen 3 s behind the actuator's). Any
#: other batch of the plan starts a jump of its own: a replay of its bag (`bag play`,
#: which begins later than this) or the plan executed again, both from the start of the
#: plan's time axis.
LATE_MESSAGE_WINDOW_S = 1.0
#: Ended jumps remembered for their late batches.
ENDED_KEPT = 100


def _belongs_to_ended(topic: str, times: Any, ended_monotonic_s: float,
                      last_time_s: dict[str, float]) -> bool:
    """True when a stream batch on ``topic`` of an ended jump's plan is a late one of that
    jump (see LATE_MESSAGE_WINDOW_S), False when it starts a new jump of the plan. A
    topic the jump had no samples on has nothing to go by: late (a replay brings the
    topics its jump had)."""
    if time.monotonic() - ended_monotonic_s < LATE_MESSAGE_WINDOW_S or len(times) == 0:
        return True
    last = last_time_s.get(topic)
    return last is None or float(times[0]) > last


@dataclass
class _Jump:
    """The jump being observed."""

    goal_id: bytes | None  # None: started from the stream alone
    plan_id: str = ""
    bag: Path | None = None
    bag_failed: bool = False
    ended_at: float | None = None  # time.monotonic() of the goal's end
    last_message: float = field(default_factory=time.monotonic)
    # The latest sample time of its stream batches, per topic.
    last_time_s: dict[str, float] = field(default_factory=dict)
    result: Any = None  # ExecuteJump.Result
    result_done: bool = False
    result_asked_at: float | None = None  # time.monotonic() of the latest get_result
    result_goal_id: Any = None  # the goal's unique_identifier_msgs/UUID, to ask again
    track_t: list[np.ndarray] = field(default_factory=list)
    track_h: list[np.ndarray] = field(default_factory=list)
    created_unix_s: float = field(default_factory=time.time)
    # Samples of /rod_track batches without a plan id (a lab tracker at rest) from the
    # pre-roll: the rest height, when the plan's own batches start with the motion.
    pre_t: list[np.ndarray] = field(default_factory=list)
    pre_h: list[np.ndarray] = field(default_factory=list)


class ObserverNode(SuiteNode):
    """The observer (see the module). Raises StartupError."""

    PARAMETERS = OBSERVER_PARAMETERS

    def __init__(self, *, node_name: str = NODE_NAME, argv: list[str] | None = None,
                 **node_kwargs: Any) -> None:
        super().__init__(node_name, argv=argv, **node_kwargs)
        p = {spec.name: self.get_parameter(spec.name).value for spec in self.PARAMETERS}
        self._params = p
        self._lock = threading.RLock()
        self._jump: _Jump | None = None
        self._stopped = False  # set by stop(): callbacks still queued record nothing
        self._seen_goals: set[bytes] = set()
        self._plans: dict[str, tuple[JumpPlan, int, bytes]] = {}  # id -> (plan, t_ns, CDR)
        self._track_frames = bool(p["track_frames"])
        self._image_topic = str(p["image_topic"]).strip() or topics.CAMERA_IMAGE_TOPIC
        self._tracker: BallTracker | None = None
        # (camera stamp [s], height [m]) of recent frames: a jump takes those from its
        # pre-roll on, whichever topic's first message started it.
        self._frame_track: collections.deque[tuple[float, float]] = collections.deque(
            maxlen=FRAMES_KEPT)
        # (receive time [s], times, heights) of recent /rod_track batches with no plan id.
        # Each ended jump's plan: (time.monotonic() of its end, its last sample time per
        # topic): its late batches open no new bag.
        self._ended: dict[str, tuple[float, dict[str, float]]] = {}
        self._idle_track: collections.deque[tuple[float, np.ndarray, np.ndarray]] = (
            collections.deque())
        if self._track_frames:
            try:
                self._tracker = BallTracker(metres_per_pixel=float(p["metres_per_pixel"]),
                                            zero_height_row=float(p["zero_height_row"]),
                                            threshold=int(p["threshold"]))
            except ValueError as exc:
                raise StartupError(f"frames path: {exc}") from exc
        self._bag_dir = Path(str(p["bag_dir"]).strip() or DEFAULT_BAG_DIR).expanduser()
        extra = [TopicSpec(name, topics.endpoint(name).type, topics.qos_for(name))
                 for name in topics.OBSERVER_EXTRA_TOPICS]
        if self._track_frames:
            extra.append(TopicSpec(self._image_topic, topics.CAMERA_IMAGE_TYPE,
                                   topics.qos_for(topics.CAMERA_IMAGE_TOPIC)))
        self._recorder: JumpRecorder | None = None
        if p["record"]:
            self._recorder = JumpRecorder(
                self._bag_dir, suite_topics(extra), preroll_s=float(p["preroll_s"]),
                flush_interval_s=float(p["flush_interval_s"]))
            problem = _directory_problem(self._bag_dir)
            if problem:
                self.get_logger().error(f"bag_dir {str(self._bag_dir)!r}: {problem}: jumps will "
                                        "not be recorded (observing goes on)")

        group = MutuallyExclusiveCallbackGroup()  # one callback at a time: simple state
        self._apex_pub = self.create_publisher(ApexObservation, topics.APEX_TOPIC,
                                               qos_profile(topics.APEX_QOS))
        self._bag_pub = self.create_publisher(String, topics.JUMP_BAG_TOPIC,
                                              qos_profile(topics.JUMP_BAG_QOS))
        self._subs = [
            self.create_subscription(JumpPlan, topics.JUMP_PLAN_TOPIC, self._on_plan,
                                     qos_profile(topics.JUMP_PLAN_QOS), raw=True,
                                     callback_group=group),
            self.create_subscription(
                ActuatorStateBatch, topics.ACTUATOR_STATE_TOPIC,
                lambda raw: self._on_stream(topics.ACTUATOR_STATE_TOPIC, ActuatorStateBatch, raw),
                qos_profile(topics.ACTUATOR_STATE_QOS), raw=True, callback_group=group),
            self.create_subscription(
                RodTrackBatch, topics.ROD_TRACK_TOPIC,
                lambda raw: self._on_stream(topics.ROD_TRACK_TOPIC, RodTrackBatch, raw),
                qos_profile(topics.ROD_TRACK_QOS), raw=True, callback_group=group),
            self.create_subscription(GoalStatusArray, topics.EXECUTE_JUMP_STATUS_TOPIC,
                                     self._on_status, qos_profile(topics.EXECUTE_JUMP_STATUS_QOS),
                                     raw=True, callback_group=group),
        ]
        if self._track_frames:
            self._subs.append(self.create_subscription(
                Image, self._image_topic, self._on_image,
                qos_profile(topics.CAMERA_IMAGE_QOS), raw=True, callback_group=group))
        self._result_client = self.create_client(
            ExecuteJump.Impl.GetResultService, f"{topics.EXECUTE_JUMP_ACTION}/_action/get_result",
            callback_group=group)
        self._timer = self.create_timer(0.05, self._housekeeping, callback_group=group)
        where = f"bags in {self._bag_dir}" if self._recorder else "recording off"
        frames = f", tracking frames on {self._image_topic}" if self._track_frames else ""
        self.get_logger().info(
            f"ready: following {topics.EXECUTE_JUMP_ACTION}, apex on {topics.APEX_TOPIC} from "
            f"{self._image_topic if self._track_frames else topics.ROD_TRACK_TOPIC}; {where}"
            f"{frames}")

    # -- subscriptions -------------------------------------------------------------
    def _record(self, topic: str, raw: bytes) -> None:
        if self._recorder is not None and not self._stopped:
            self._recorder.record(topic, raw, time.time_ns())

    def _on_plan(self, raw: bytes) -> None:
        msg = deserialize_message(raw, JumpPlan)
        with self._lock:
            self._plans[msg.id] = (msg, time.time_ns(), bytes(raw))
            while len(self._plans) > PLANS_KEPT:
                self._plans.pop(next(iter(self._plans)))
            # Into an open bag only: a jump's bag gets its own plan when it opens (the
            # latest plan on /jump_plan need not be the one executed).
            if self._recorder is not None and self._recorder.recording is not None:
                self._record(topics.JUMP_PLAN_TOPIC, raw)

    def _on_status(self, raw: bytes) -> None:
        msg = deserialize_message(raw, GoalStatusArray)
        with self._lock:
            if self._stopped:
                return
            self._record(topics.EXECUTE_JUMP_STATUS_TOPIC, raw)
            for status in msg.status_list:
                gid = bytes(status.goal_info.goal_id.uuid)
                jump = self._jump
                if status.status in _ACTIVE and gid not in self._seen_goals:
                    self._seen_goals.add(gid)
                    if jump is not None and jump.goal_id is None and jump.ended_at is None:
                        jump.goal_id = gid  # its stream came first
                    elif jump is None or jump.ended_at is not None:
                        if jump is not None:
                            self._finish("a new goal started")
                        self._jump = _Jump(goal_id=gid)
                    # else: a goal sent during a jump; the executor answers it "busy"
                elif status.status in _TERMINAL:
                    if jump is not None and jump.goal_id == gid and jump.ended_at is None:
                        jump.ended_at = time.monotonic()
                        self._ask_result(jump, status.goal_info.goal_id)
                    self._seen_goals.add(gid)  # an old goal (before this node started)

    def _on_stream(self, topic: str, msgtype: Any, raw: bytes) -> None:
        msg = deserialize_message(raw, msgtype)
        plan_id = str(msg.plan_id)
        with self._lock:
            if self._stopped:
                return
            jump = self._jump
            ended = self._ended.get(plan_id)
            if jump is None and ended is not None and _belongs_to_ended(topic, msg.time,
                                                                        *ended):
                return  # a late batch of a jump already ended: no second bag for it
            if plan_id:
                if jump is None or (jump.plan_id and jump.plan_id != plan_id):
                    if jump is not None:
                        self._finish(f"plan {plan_id!r} started streaming")
                    jump = self._jump = _Jump(goal_id=None)
                if not jump.plan_id:
                    jump.plan_id = plan_id
                    horizon = time.monotonic() - float(self._params["preroll_s"])
                    for received, t_s, h_m in self._idle_track:
                        if received >= horizon:
                            jump.pre_t.append(t_s)
                            jump.pre_h.append(h_m)
                    self._idle_track.clear()
                    self._open_bag(jump)
                jump.last_message = time.monotonic()
                if len(msg.time) and plan_id == jump.plan_id:
                    last = float(msg.time[-1])
                    if last > jump.last_time_s.get(topic, -math.inf):
                        jump.last_time_s[topic] = last
            self._record(topic, raw)
            if topic != topics.ROD_TRACK_TOPIC:
                return
            if jump is not None and plan_id and plan_id == jump.plan_id:
                jump.track_t.append(np.asarray(msg.time, dtype=float))
                jump.track_h.append(np.asarray(msg.rod_height, dtype=float))
            elif not plan_id:
                now = time.monotonic()
                self._idle_track.append((now, np.asarray(msg.time, dtype=float),
                                         np.asarray(msg.rod_height, dtype=float)))
                horizon = now - float(self._params["preroll_s"])
                while self._idle_track and self._idle_track[0][0] < horizon:
                    self._idle_track.popleft()

    def _on_image(self, raw: bytes) -> None:
        msg = deserialize_message(raw, Image)
        with self._lock:
            self._record(self._image_topic, raw)
            assert self._tracker is not None
            found = self._tracker.track_image(msg.height, msg.width, msg.encoding, msg.step,
                                              bytes(msg.data))
            if found is not None:
                self._frame_track.append(
                    (msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, found.height_m))

    # -- a jump's bag --------------------------------------------------------------
    def _open_bag(self, jump: _Jump) -> None:
        if self._recorder is None:
            return
        kept = self._plans.get(jump.plan_id)
        plan = kept[0] if kept is not None else None
        custom = {"plan_id": jump.plan_id,
                  "observer_parameters": json.dumps(self._params, sort_keys=True)}
        if plan is not None:
            custom.update(terrain=plan.terrain,
                          target_apex_height_m=repr(float(plan.target_apex_height)),
                          predicted_apex_height_m=repr(float(plan.predicted_apex_height)),
                          parameters_yaml=plan.parameters_yaml)
        jump.bag = self._recorder.start(
            jump.plan_id, plan.terrain if plan is not None else "unknown",
            float(plan.target_apex_height) if plan is not None else 0.0, custom_data=custom,
            head=[] if kept is None else [(topics.JUMP_PLAN_TOPIC, kept[1], kept[2])])
        if jump.bag is None:
            jump.bag_failed = True
            self.get_logger().error(f"jump {jump.plan_id}: cannot record it: "
                                    f"{self._recorder.last_error} (observing goes on)")
        else:
            self.get_logger().info(f"jump {jump.plan_id}: recording {jump.bag}")

    def _ask_result(self, jump: _Jump, goal_id: Any) -> None:
        """Ask the executor for the ended goal's result (again, when asked before and
        nothing came: the first answer to arrive is kept). A service that does not look
        ready is asked at the next try: the graph can blink under load, and giving up at
        once left bags without the result; the jump's end waits RESULT_WAIT_S at most."""
        jump.result_goal_id = goal_id
        jump.result_asked_at = time.monotonic()
        if not self._result_client.service_is_ready():
            return
        request = ExecuteJump.Impl.GetResultService.Request()
        request.goal_id = goal_id

        def done(future: Any) -> None:
            response = future.result() if not future.cancelled() else None
            with self._lock:
                if jump.result_done:
                    return  # an answer to an earlier request came first
                jump.result = None if response is None else response.result
                jump.result_done = True

        self._result_client.call_async(request).add_done_callback(done)

    def _housekeeping(self) -> None:
        with self._lock:
            jump = self._jump
            if jump is None:
                return
            now = time.monotonic()
            linger = float(self.get_parameter("end_linger_s").value)
            if jump.ended_at is not None:
                waited = now - jump.ended_at
                if waited >= linger and (jump.result_done or waited >= linger + RESULT_WAIT_S):
                    self._finish("the goal ended")
                elif (not jump.result_done and jump.result_asked_at is not None
                      and now - jump.result_asked_at >= RESULT_ASK_AGAIN_S):
                    self._ask_result(jump, jump.result_goal_id)
            elif (jump.plan_id and now - jump.last_message
                  >= float(self.get_parameter("idle_timeout_s").value)):
                self._finish("no message of the plan for idle_timeout_s (goal end not seen)")

    def _apex(self, jump: _Jump) -> Any:
        """The jump's ApexObservation message, or None with the reason logged."""
        top = float(self.get_parameter("apex_top_fraction").value)
        fit_g = bool(self.get_parameter("apex_fit_gravity").value)
        if self._track_frames:
            since = jump.created_unix_s - float(self._params["preroll_s"])
            pairs = [(t_s, h_m) for t_s, h_m in self._frame_track if t_s >= since]
            t = np.asarray([p[0] for p in pairs], dtype=float)
            h = np.asarray([p[1] for p in pairs], dtype=float)
        else:
            t = np.concatenate(jump.track_t) if jump.track_t else np.zeros(0)
            h = np.concatenate(jump.track_h) if jump.track_h else np.zeros(0)
            if jump.pre_t and t.size:
                # The pre-roll's samples that come before the plan's own, on its time axis.
                pre_t, pre_h = np.concatenate(jump.pre_t), np.concatenate(jump.pre_h)
                before = pre_t < t[0]
                t, h = np.concatenate([pre_t[before], t]), np.concatenate([pre_h[before], h])
        keep = _increasing(t)
        try:
            obs = detect_apex(t[keep], h[keep], plan_id=jump.plan_id, top_fraction=top,
                              fit_gravity=fit_g)
        except ObservationError as exc:
            self.get_logger().warning(f"jump {jump.plan_id}: no apex: {exc}")
            return None
        if int(t.size - keep.sum()):
            self.get_logger().warning(f"jump {jump.plan_id}: {int(t.size - keep.sum())} camera "
                                      "samples out of order, skipped")
        msg = ApexObservation()
        now_ns = time.time_ns()
        msg.stamp.sec, msg.stamp.nanosec = divmod(now_ns, 1_000_000_000)
        msg.plan_id = jump.plan_id
        msg.apex_height = float(obs.apex_height_m)
        # The frames' times are camera stamps: counted from the motion the fit found.
        msg.apex_time = float(obs.apex_time_s - (obs.motion_start_time_s
                                                 if self._track_frames else 0.0))
        kept = self._plans.get(jump.plan_id)
        msg.target_apex_height = float(kept[0].target_apex_height) if kept is not None else 0.0
        msg.fit_rms_residual = float(obs.fit_rms_residual_m)
        msg.samples_used = int(obs.samples_used)
        return msg

    def _finish(self, why: str) -> None:
        """End the jump: its apex on /apex and in the bag, the result, the bag closed."""
        jump, self._jump = self._jump, None
        if jump is None:
            return
        if jump.plan_id:
            self._ended.pop(jump.plan_id, None)  # re-inserted last: the newest
            self._ended[jump.plan_id] = (time.monotonic(), jump.last_time_s)
            while len(self._ended) > ENDED_KEPT:
                self._ended.pop(next(iter(self._ended)))
        apex = self._apex(jump) if jump.plan_id else None
        if apex is not None and self.context.ok():
            self._apex_pub.publish(apex)
        recorder = self._recorder
        if recorder is None or jump.bag is None:
            if apex is not None:
                self.log_info(f"jump {jump.plan_id}: apex {apex.apex_height * 1e3:.2f} mm "
                              f"({why}; not recorded)")
            return
        now_ns = time.time_ns()
        if apex is not None:
            recorder.record(topics.APEX_TOPIC, serialize_message(apex), now_ns)
        if jump.result is not None:
            recorder.record(topics.EXECUTE_JUMP_RESULT_TOPIC, serialize_message(jump.result),
                            now_ns + 1)
        counts = recorder.counts()
        path = recorder.finish()
        if path is None:
            self.get_logger().error(f"jump {jump.plan_id}: the bag {jump.bag} could not be "
                                    f"finished: {recorder.last_error}")
            return
        apex_text = "no apex" if apex is None else f"apex {apex.apex_height * 1e3:.2f} mm"
        self.log_info(f"jump {jump.plan_id}: {apex_text}; bag {path} ({sum(counts.values())} "
                      f"messages; {why})")
        if self.context.ok():
            self._bag_pub.publish(String(data=str(path)))

    # -- shutdown ------------------------------------------------------------------
    def stop(self) -> None:
        """Finish the jump in progress (SIGINT / SIGTERM): its bag is closed whole."""
        with self._lock:
            self._stopped = True
            if self._jump is not None:
                self._finish("the observer is stopping")
            if self._recorder is not None:
                self._recorder.finish()


def _increasing(t: np.ndarray) -> np.ndarray:
    """Keep each sample only when it is later than every sample kept before it."""
    keep = np.zeros(t.size, dtype=bool)
    latest = -np.inf
    for i, value in enumerate(t):
        if value > latest:
            keep[i], latest = True, value
    return keep


def _directory_problem(path: Path) -> str:
    """Why bags cannot be written under ``path`` (empty: they can, as far as we can tell)."""
    probe = path
    while not probe.exists():
        if probe.parent == probe:
            return "no existing parent directory"
        probe = probe.parent
    if not probe.is_dir():
        return f"{probe} is not a directory"
    if not os.access(probe, os.W_OK | os.X_OK):
        return f"{probe} is not writable"
    return ""


def main(args: list[str] | None = None) -> int:
    """Console entry point ``observer_node``; returns the exit code."""
    # One mutually exclusive group: single-threaded (ros.node.SINGLE_THREADED says why).
    return run_node(lambda argv: ObserverNode(argv=argv), NODE_NAME, args,
                    num_threads=SINGLE_THREADED)


if __name__ == "__main__":
    sys.exit(main())
