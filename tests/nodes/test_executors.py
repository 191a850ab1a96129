"""terrain_jump.ros.executors: a handler waiting for a busy worker is queued once.

The only worker of the pool is held by a callback; meanwhile a timer's handler waits
in the pool's queue and the spin loop goes on. rclpy's MultiThreadedExecutor queues
that handler again at every pass of its wait loop (the defect the suite's executor
mends; should rclpy fix it, the first case says so); the suite's queues it once, and
every callback still runs once the worker is free.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from typing import Any

import pytest

pytest.importorskip("rclpy")

from rclpy.callback_groups import (  # noqa: E402
    MutuallyExclusiveCallbackGroup,
    ReentrantCallbackGroup,
)
from rclpy.executors import MultiThreadedExecutor  # noqa: E402

from terrain_jump.ros.executors import SuiteMultiThreadedExecutor  # noqa: E402

pytestmark = pytest.mark.ros

SPINS = 40
SPIN_TIMEOUT_S = 0.005


def _count_submissions(executor: Any) -> Counter[int]:
    """Count what goes into the executor's thread pool, by the task handed over."""
    counts: Counter[int] = Counter()
    pool = executor._executor
    submit = pool.submit

    def counting(fn: Any, *args: Any) -> Any:
        counts[id(args[0] if args else fn)] += 1  # the suite's wraps the task, rclpy's not
        return submit(fn, *args)

    pool.submit = counting
    return counts


@pytest.mark.filterwarnings("ignore:MultiThreadedExecutor is used with a single thread")
@pytest.mark.parametrize(("executor_class", "copies_expected"),
                         [(MultiThreadedExecutor, True), (SuiteMultiThreadedExecutor, False)])
def test_a_handler_waiting_for_the_only_worker_is_queued_once(
    ros_context: Any, executor_class: type, copies_expected: bool
) -> None:
    import rclpy

    node = rclpy.create_node("queued_once", context=ros_context)
    executor = executor_class(num_threads=1, context=ros_context)
    held, release = threading.Event(), threading.Event()
    ticks: list[float] = []

    def hold_the_worker() -> None:  # the first call keeps the only worker busy
        if not held.is_set():
            held.set()
            release.wait(5.0)

    holder = node.create_timer(0.001, hold_the_worker, callback_group=ReentrantCallbackGroup())
    node.create_timer(0.001, lambda: ticks.append(time.monotonic()),
                      callback_group=MutuallyExclusiveCallbackGroup())
    executor.add_node(node)
    try:
        deadline = time.monotonic() + 5.0
        while not held.is_set() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        assert held.is_set()
        holder.cancel()
        counts = _count_submissions(executor)
        ticks_before = len(ticks)
        for _ in range(SPINS):  # the worker is held: handlers wait in the queue
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        assert counts, "nothing became ready while the worker was held"
        if copies_expected:
            assert max(counts.values()) > 1, counts
        else:
            assert max(counts.values()) == 1, counts
        release.set()
        deadline = time.monotonic() + 5.0
        while len(ticks) < ticks_before + 3 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        assert len(ticks) >= ticks_before + 3  # the timer's callbacks run once it is free
    finally:
        release.set()
        executor.shutdown(timeout_sec=5.0)
        node.destroy_node()


def test_a_callbacks_exception_reaches_the_spinning_thread(ros_context: Any) -> None:
    """As rclpy's: an exception of a callback is raised from a later spin_once."""
    import rclpy

    node = rclpy.create_node("raises", context=ros_context)
    executor = SuiteMultiThreadedExecutor(num_threads=2, context=ros_context)

    def fail() -> None:
        raise RuntimeError("the callback failed")

    node.create_timer(0.001, fail)
    executor.add_node(node)
    try:
        with pytest.raises(RuntimeError, match="the callback failed"):
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline:
                executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
    finally:
        executor.shutdown(timeout_sec=5.0)
        node.destroy_node()
