"""rclpy executors (what spins a node's callbacks; not the jump executor): one defect mended.

rclpy (Jazzy) keeps every handler it makes for a ready entity in ``Executor._tasks``
until the handler has run, and every pass of ``Executor._wait_for_ready_callbacks``
yields again the tasks that are neither executing nor done ("tasks in progress").
``MultiThreadedExecutor._spin_once_impl`` submits whatever it is given to its thread
pool, so a handler still waiting in the pool's queue is queued once more at every
pass, and ``_futures``, scanned at every spin, grows with the copies. Once the workers
lag (a CPU-bound thread in the process, a loaded machine), this feeds itself: the spin
loop takes the GIL from the workers it waits for. Measured on the simulated Copley
drive during a jump (its servo thread steps the plant at 1 kHz): 4400-5500 spins a
second and up to 5300 queued copies, for about 100 messages a second, and its pty
replies came 0.4 s late, past the driver's timeout.

:class:`SuiteMultiThreadedExecutor` queues a handler once: while a task waits in the
pool's queue, it is not submitted again. A coroutine task that has run and is
suspended (it awaits a future) is submitted again when rclpy yields it, as before.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from rclpy.context import Context
from rclpy.executors import (
    ConditionReachedException,
    ExternalShutdownException,
    MultiThreadedExecutor,
    ShutdownException,
    TimeoutException,
)
from rclpy.task import Task

__all__ = ["SuiteMultiThreadedExecutor"]


class SuiteMultiThreadedExecutor(MultiThreadedExecutor):
    """rclpy's MultiThreadedExecutor that queues each ready handler once (module docstring)."""

    def __init__(self, num_threads: int | None = None, *,
                 context: Context | None = None) -> None:
        super().__init__(num_threads, context=context)
        self._queued: dict[int, Task] = {}  # id -> task: in the pool's queue, not started
        self._queued_lock = threading.Lock()

    def _run_queued(self, task: Task) -> None:
        with self._queued_lock:
            self._queued.pop(id(task), None)
        task()

    def _spin_once_impl(
        self,
        timeout_sec: float | None = None,
        wait_condition: Callable[[], bool] = lambda: False,
    ) -> None:
        try:
            handler, _entity, _node = self.wait_for_ready_callbacks(
                timeout_sec, None, wait_condition)
        except (ExternalShutdownException, ShutdownException, TimeoutException,
                ConditionReachedException):
            return  # as rclpy: the caller's loop looks at the context and its condition
        with self._queued_lock:
            if id(handler) in self._queued:
                return  # yielded again while it waits for a worker: it is queued already
            self._queued[id(handler)] = handler
        self._executor.submit(self._run_queued, handler)
        self._futures.append(handler)
        for future in self._futures[:]:  # a copy: the list changes in the loop
            if future.done():
                self._futures.remove(future)
                future.result()  # raise a callback's exception here, as rclpy does
