"""A small real rclpy node for the launcher tests (not part of the suite).

It takes its parameters from the params file the launcher passes
(automatically declared), logs them, and spins until SIGINT/SIGTERM. Test
switches, as parameters:
  exit_after_s (float, 0 = never): exit by itself after this long,
  exit_code (int): with this exit code,
  ignore_sigint (bool): ignore SIGINT (so the launcher must escalate).
"""

from __future__ import annotations

import signal
import sys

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
    node.destroy_node()
    rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
