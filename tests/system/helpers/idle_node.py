"""A small real rclpy node for the launcher tests (not part of the suite).

It takes its parameters from the params file the launcher passes
(automatically declared), logs them, and spins until SIGINT/SIGTERM. Test
switches, as parameters:
  exit_after_s (float, 0 = never): exit by itself after this long,
  exit_code (int): with this exit code,
  ignore_sigint (bool): ignore SIGINT (so the launcher must escalate).
"""

from __future__ import annotations

import os
import signal
import sys
import threading

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions


def main() -> int:
    ignore = "ignore_sigint:=true" in sys.argv  # decided before rclpy.init
    if ignore:
        rclpy.init(args=sys.argv, signal_handler_options=SignalHandlerOptions.NO)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    else:
        rclpy.init(args=sys.argv)
    node = Node(
        "idle_node",
        allow_undeclared_parameters=True,
        automatically_declare_parameters_from_overrides=True,
    )
    params = {name: p.value for name, p in sorted(node._parameters.items())}
    node.get_logger().info(f"ready: {node.get_name()} parameters {params}")
    exit_after = float(params.get("exit_after_s", 0.0) or 0.0)
    code = int(params.get("exit_code", 0) or 0)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    done = []
    if exit_after > 0:
        node.create_timer(exit_after, lambda: done.append(True))
    try:
        while rclpy.ok() and not done:
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    node.get_logger().info(f"exiting with code {code}")
    # rclpy's teardown has been seen to hang for seconds on a loaded 2-core machine
    # after the context was shut down by a signal; this helper stands in for a node
    # in the launcher's tests, so it bounds the teardown instead of waiting on it.
    teardown = threading.Thread(target=_teardown, args=(node,), daemon=True)
    teardown.start()
    teardown.join(timeout=3.0)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _teardown(node: Node) -> None:
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
