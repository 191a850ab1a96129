"""``terrain-jump bag play --clock``: /clock over real DDS carries the bag's time as played.

A real jump bag (the suite's writer, camera batches every 20 ms of bag time) is played
by the CLI in a child process with a start offset and half speed; a subscriber in this
process (its own Context, this run's domain, localhost discovery) receives /clock and
/rod_track. Every clock time lies between the played start and the bag's end, the
times only move forward, and when a camera batch arrives the latest clock is the
batch's recorded time (within a bound on delivery), which holds only when the clock
follows the offset and the rate the messages are played with (a clock at full speed,
or from the bag's start, is off by 0.3 s or more by the end).
"""

from __future__ import annotations

import json
import subprocess
import threading
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("rosgraph_msgs.msg")
pytest.importorskip("terrain_msgs.msg")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from terrain_msgs.msg import RodTrackBatch  # noqa: E402

from core.bags.conftest import T0_NS, write_jump_bag  # noqa: E402
from suite_support import TERRAIN_JUMP, bare_env  # noqa: E402
from terrain_jump import topics  # noqa: E402
from terrain_jump.bags.reader import bag_info  # noqa: E402
from terrain_jump.ros.qos import qos_profile  # noqa: E402

#: timing: a bag played at a rate, /clock checked against the delivery;
#: tools/run_pytest.sh runs these alone.
pytestmark = [pytest.mark.ros, pytest.mark.timing]

N_BATCHES = 50  # camera batches at 20 ms of bag time: a bag of about 1 s
OFFSET_S = 0.3
RATE = 0.5
CLOCK_HZ = 50.0
#: Bag time a message may be late by when it arrives (0.2 s of wall time at half speed).
DELIVERY_TOL_NS = 100_000_000


def _ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def test_clock_follows_the_bag_time_as_played(ros_context: Any, spin_in_thread: Any,
                                              tmp_path: Path) -> None:
    bag = tmp_path / "jump"
    write_jump_bag(bag, n_batches=N_BATCHES)
    info = bag_info(bag)
    assert info.start_time_ns == T0_NS
    lock = threading.Lock()
    clocks: list[int] = []
    pairs: list[tuple[int, int]] = []  # (batch stamp, latest clock when it arrived)

    def on_clock(msg: Any) -> None:
        with lock:
            clocks.append(_ns(msg.clock))

    def on_track(msg: Any) -> None:
        with lock:
            if clocks:
                pairs.append((_ns(msg.stamp), clocks[-1]))

    import rclpy

    node = rclpy.create_node("clock_listener", context=ros_context)
    node.create_subscription(Clock, "/clock", on_clock,
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    node.create_subscription(RodTrackBatch, topics.ROD_TRACK_TOPIC, on_track,
                             qos_profile(topics.ROD_TRACK_QOS))
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    spin_in_thread(executor)
    played = subprocess.run(
        [str(TERRAIN_JUMP), "bag", "play", str(bag), "--start-offset", str(OFFSET_S),
         "--rate", str(RATE), "--clock", str(CLOCK_HZ), "--json",
         # the listener in this process has been seen to match the player's publishers
         # more than the default 1 s late (it then got 1-9 clock messages)
         "--delay", "3"],
        capture_output=True, text=True, env=bare_env(), timeout=120)
    assert played.returncode == 0, played.stderr
    result = json.loads(played.stdout)
    node.destroy_node()
    played_start_ns = T0_NS + int(OFFSET_S * 1e9)
    end_ns = T0_NS + info.duration_ns
    with lock:
        got, matched = list(clocks), list(pairs)
    # At least 1.4 s of wall time at 50 Hz. The listener may match the player's
    # publishers late on a loaded machine (best effort: what went before is gone), so
    # what it received is bounded loosely and checked against the bag's times.
    assert result["clock_published"] >= 40
    assert len(got) >= 10, (len(got), result)
    assert got == sorted(got), "the clock went backwards"
    assert min(got) >= played_start_ns  # nothing from before the offset
    # the player lingers 0.2 s wall (0.1 s bag) after the last message
    assert end_ns - DELIVERY_TOL_NS < max(got) <= end_ns + 150_000_000
    # the batches played: those from the offset on
    played_batches = sum(T0_NS + (k + 1) * 20_000_000 + 1000 >= played_start_ns
                         for k in range(N_BATCHES))
    assert result["published"][topics.ROD_TRACK_TOPIC] == played_batches
    assert len(matched) >= 5, matched
    for stamp_ns, clock_ns in matched:
        # the clock at arrival is the batch's time, give or take a tick and the delivery
        assert -20_000_000 <= clock_ns - stamp_ns < DELIVERY_TOL_NS, (stamp_ns, clock_ns)


def test_no_clock_unless_asked(tmp_path: Path) -> None:
    bag = tmp_path / "jump"
    write_jump_bag(bag, n_batches=3)
    played = subprocess.run([str(TERRAIN_JUMP), "bag", "play", str(bag), "--json"],
                            capture_output=True, text=True, env=bare_env(), timeout=120)
    assert played.returncode == 0, played.stderr
    assert json.loads(played.stdout)["clock_published"] == 0
