"""Bag replay: a bag's messages republished with their recorded timing and QoS.

As ``ros2 bag play`` does: each topic gets a publisher with the QoS its recorded
publisher offered (``offered_qos_profiles`` of metadata.yaml; transient-local
stays transient-local, so a late subscriber still gets the latched plan), and
each message goes out as its recorded CDR bytes (rclpy publishes bytes as they
are) when its log time, relative to the first played message, divided by
``rate`` has passed on the wall clock. ``start_offset_s`` skips the bag's first
seconds; ``loop`` plays it again from there until stopped.

``clock_rate_hz`` > 0 also publishes ``rosgraph_msgs/Clock`` on ``/clock`` at that
rate, as ``ros2 bag play --clock`` does: the bag's recorded time as played (its
start plus ``start_offset_s``, advancing ``rate`` times as fast as the wall clock,
back to the start on each loop), so nodes with ``use_sim_time`` follow the bag.
It is published best-effort, keep last 1 (rclcpp's ClockQoS, what a time source
subscribes with).

Message classes come from the installed interface packages by their type names
(``pkg/msg/Type``; an action part ``pkg/action/Name_Result`` is ``Name.Result``);
a topic whose type is not installed here is skipped and named in ``skipped``.
"""

from __future__ import annotations

import importlib
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from terrain_jump.bags.errors import BagError, MissingTopicError
from terrain_jump.bags.playback import DEFAULT_DISCOVERY_WAIT_S
from terrain_jump.bags.reader import bag_info, read_messages
from terrain_jump.ros.clients import domain_id


def message_class(msgtype: str) -> Any:
    """The rclpy message class of a type name (``sensor_msgs/msg/Image``); BagError when
    its package is not installed here."""
    parts = msgtype.split("/")
    if len(parts) != 3:
        raise BagError(f"{msgtype!r} is not a ROS 2 type name (pkg/msg/Type)")
    package, kind, name = parts
    try:
        module = importlib.import_module(f"{package}.{kind}")
        if kind == "action" and not hasattr(module, name):
            base, _, part = name.rpartition("_")
            return getattr(getattr(module, base), part)
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise BagError(f"the type {msgtype} is not installed here") from None


def qos_from_bag(profiles: Sequence[dict[str, Any]]) -> QoSProfile:
    """The QoS to republish with: the recorded publishers' when they all agreed, else
    rosbag2's default for playback (reliable, volatile, keep last 10)."""
    def word(value: Any, default: str) -> str:
        return str(value if value is not None else default).lower()

    picked = {(word(p.get("reliability"), "reliable"), word(p.get("durability"), "volatile"),
               word(p.get("history"), "keep_last"), int(p.get("depth") or 10))
              for p in profiles}
    if len(picked) != 1:
        return QoSProfile(depth=10)
    reliability, durability, history, depth = picked.pop()
    return QoSProfile(
        reliability=(ReliabilityPolicy.BEST_EFFORT if reliability in ("best_effort", "2")
                     else ReliabilityPolicy.RELIABLE),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL
                    if durability in ("transient_local", "1") else DurabilityPolicy.VOLATILE),
        history=(HistoryPolicy.KEEP_ALL if history in ("keep_all", "2")
                 else HistoryPolicy.KEEP_LAST),
        depth=max(depth, 1))


@dataclass
class PlayResult:
    """What a replay published."""

    published: dict[str, int] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)  # topic -> why
    loops: int = 0
    clock_published: int = 0  # /clock messages (with clock_rate_hz > 0)


CLOCK_TOPIC = "/clock"
#: What ``ros2 bag play --clock`` without a value publishes at (Jazzy).
DEFAULT_CLOCK_RATE_HZ = 40.0


class _ClockPublisher:
    """/clock at a fixed rate from a thread: the bag time mapped from the wall clock."""

    def __init__(self, node: Any, rate_hz: float, playback_rate: float) -> None:
        # by name: rosgraph_msgs has no type information (mypy.ini names the others)
        Clock = importlib.import_module("rosgraph_msgs.msg").Clock  # noqa: N806

        self._clock_cls = Clock
        self._pub = node.create_publisher(
            Clock, CLOCK_TOPIC, QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        self._period_s = 1.0 / rate_hz
        self._rate = playback_rate
        self._lock = threading.Lock()
        self._origin: tuple[float, int] | None = None  # (wall monotonic s, bag ns)
        self._stop = threading.Event()
        self.published = 0
        self._thread = threading.Thread(target=self._run, name="bag_clock", daemon=True)
        self._thread.start()

    def restart(self, wall_s: float, bag_ns: int) -> None:
        """Bag time ``bag_ns`` is at ``wall_s`` (time.monotonic) from now on."""
        with self._lock:
            self._origin = (wall_s, bag_ns)

    def _run(self) -> None:
        next_s = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                origin = self._origin
            if origin is not None:
                now_ns = origin[1] + int((time.monotonic() - origin[0]) * self._rate * 1e9)
                msg = self._clock_cls()
                msg.clock.sec, msg.clock.nanosec = divmod(now_ns, 1_000_000_000)
                self._pub.publish(msg)
                self.published += 1
            next_s += self._period_s
            # a late tick is skipped rather than caught up in a burst
            next_s = max(next_s, time.monotonic())
            self._stop.wait(next_s - time.monotonic())

    def close(self) -> None:
        """Stop publishing."""
        self._stop.set()
        self._thread.join(timeout=5.0)


def play_bag(bag: str | Path, *, rate: float = 1.0, topic_names: Sequence[str] | None = None,
             start_offset_s: float = 0.0, loop: bool = False,
             should_stop: Callable[[], bool] = lambda: False,
             discovery_wait_s: float = DEFAULT_DISCOVERY_WAIT_S, domain: int | None = None,
             clock_rate_hz: float = 0.0) -> PlayResult:
    """Republish ``bag`` (see the module). BagError for a bag that cannot be read or a
    topic that is not in it; returns when the bag (each loop) is played or on
    ``should_stop()``. ``clock_rate_hz`` > 0 publishes /clock at that rate (0: none)."""
    if not rate > 0.0:
        raise BagError(f"--rate must be > 0, got {rate}")
    if not start_offset_s >= 0.0:
        raise BagError(f"--start-offset must be >= 0, got {start_offset_s}")
    if not (clock_rate_hz >= 0.0 and clock_rate_hz != float("inf")):
        raise BagError(f"--clock must be a finite rate > 0 Hz, got {clock_rate_hz}")
    info = bag_info(bag)
    present = {t.name: t for t in info.topics}
    wanted = list(topic_names) if topic_names else list(present)
    missing = [t for t in wanted if t not in present]
    if missing:
        raise MissingTopicError(f"{bag} has no topic {', '.join(missing)} (it has: "
                                f"{', '.join(sorted(present))})")
    result = PlayResult()
    clock: _ClockPublisher | None = None
    context = Context()
    rclpy.init(context=context, domain_id=domain_id() if domain is None else domain,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node("terrain_jump_bag_player", context=context)
        publishers: dict[str, Any] = {}
        for name in wanted:
            topic = present[name]
            try:
                cls = message_class(topic.msgtype)
            except BagError as exc:
                result.skipped[name] = str(exc)
                continue
            publishers[name] = node.create_publisher(
                cls, name, qos_from_bag(topic.offered_qos_profiles))
            result.published[name] = 0
        if clock_rate_hz > 0.0:  # silent until the playback starts
            clock = _ClockPublisher(node, clock_rate_hz, rate)
        # Subscribers must match before the first message, or volatile topics lose it.
        time.sleep(discovery_wait_s)
        start_ns = info.start_time_ns + int(start_offset_s * 1e9)
        while True:
            wall0 = time.monotonic()
            if clock is not None:
                clock.restart(wall0, start_ns)
            for item in read_messages(bag, list(publishers), decode=False):
                if item.log_time_ns < start_ns:
                    continue
                due = wall0 + (item.log_time_ns - start_ns) / 1e9 / rate
                while (left := due - time.monotonic()) > 0:
                    if should_stop():
                        return result
                    time.sleep(min(left, 0.05))
                publishers[item.topic].publish(item.data)
                result.published[item.topic] += 1
            result.loops += 1
            if not loop or should_stop():
                break
        time.sleep(0.2)  # let the last messages leave before the node goes
        if clock is not None:
            clock.close()
            result.clock_published = clock.published
            clock = None
        node.destroy_node()
        return result
    finally:
        if clock is not None:
            clock.close()
            result.clock_published = clock.published
        rclpy.shutdown(context=context)
