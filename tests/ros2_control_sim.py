"""A simulated ros2_control joint_trajectory_controller on the stepped plant, for the tests
of the ``ros2_control`` bridge; run as its own process (``python tests/ros2_control_sim.py``),
as a lab's controller_manager is.

What it does as JTC does (ros2_controllers, Jazzy): a node named after the
controller subscribes to ``/<controller>/joint_trajectory``; a trajectory is
checked as ``validate_trajectory_msg`` checks it (joint names against the
controller's ``--joints``, times strictly increasing, zero end velocity) and,
when refused, only logged (its words, on the controller's logger) while the
joint holds; a taken one replaces the running one and is sampled at the update
rate by the same spline (:class:`terrain_jump.hardware.ros2_control.SplineTrajectory`);
an empty trajectory holds the current position. Each update's sample (position
and velocity) is the command of the hardware: here the drive and hopper of
:class:`terrain_jump.simulation.plant.Plant`, advanced to the wall clock. A
joint_state_broadcaster's ``/joint_states`` carries ``--state-joints``: the first
is the plant's actuator extension (metres), the others stand still at 0 (another
joint of the robot, which a controller without it refuses).

On SIGTERM (or after ``--duration-s``) it writes ``--record-file``: every taken
trajectory's samples (time since it arrived, the reference, the measured
position), the refusals in JTC's words, the empty trajectories (stops) received, and the
plant's hop height.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from terrain_jump.hardware.ros2_control import (
    SplineTrajectory,
    TrajectoryPoint,
    validate_trajectory,
)
from terrain_jump.params import load_model_params
from terrain_jump.simulation.plant import Plant, SimulationError


def points_of(message: JointTrajectory) -> list[TrajectoryPoint]:
    """The message's points as plain data (the first joint's values)."""
    points = []
    for item in message.points:
        t = item.time_from_start.sec + item.time_from_start.nanosec * 1e-9
        position = float(item.positions[0]) if len(item.positions) else math.nan
        velocity = float(item.velocities[0]) if len(item.velocities) else None
        points.append(TrajectoryPoint(t, position, velocity))
    return points


class SimulatedController:
    """The controller node and its plant (see the module docstring)."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.joints = args.joints.split(",")
        self.state_joints = args.state_joints.split(",") if args.state_joints else self.joints
        self.node = Node(args.controller_name)
        self.plant = Plant(load_model_params(args.terrain), start_position_m=args.start_position_m)
        self.lock = threading.Lock()
        self.trajectory: SplineTrajectory | None = None
        self.received_at = 0.0
        self.hold = (args.start_position_m, 0.0)
        self.records: list[dict[str, Any]] = []
        self.refused: list[str] = []
        self.stops = 0  # empty trajectories received
        self.halted = ""
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(JointTrajectory, f"/{args.controller_name}/joint_trajectory",
                                      self.on_trajectory, reliable)
        self.publisher = self.node.create_publisher(JointState, "/joint_states", reliable)

    def measured(self) -> tuple[float, float]:
        x = self.plant.state
        return float(x[0] - x[2]), float(x[1] - x[3])

    def on_trajectory(self, message: JointTrajectory) -> None:
        points = points_of(message)
        names = list(message.joint_names)
        problem = validate_trajectory(names, points, self.joints)
        if problem:
            self.node.get_logger().error(problem)
            with self.lock:
                self.refused.append(problem)
            return
        with self.lock:
            now = time.monotonic()
            if not points:  # JTC on an empty trajectory: stop, hold the current position
                self.trajectory = None
                self.hold = (self.measured()[0], 0.0)
                self.stops += 1
                return
            reference = self._reference_locked(now)
            self.trajectory = SplineTrajectory(points, reference)
            self.received_at = now
            self.records.append({"points": len(points), "samples": []})

    def _reference_locked(self, now: float) -> tuple[float, float]:
        if self.trajectory is None:
            return self.hold
        return self.trajectory.sample(now - self.received_at)

    def update(self, t0: float, now: float) -> None:
        """One controller update: sample the trajectory, command the plant, advance it."""
        with self.lock:
            position, velocity = self._reference_locked(now)
            active = self.trajectory is not None
            if self.trajectory is not None and now - self.received_at > \
                    self.trajectory.end_time_s:
                self.hold, self.trajectory = (self.trajectory.points[-1].position, 0.0), None
            t = now - t0
            if self.halted:
                return
            try:
                if t > self.plant.command_end_s:
                    self.plant.append(t, position, velocity)
                self.plant.advance_to(t)
            except SimulationError as exc:
                self.halted = str(exc)
                self.node.get_logger().error(f"plant stopped: {exc}")
                return
            if self.records and active:
                self.records[-1]["samples"].append(
                    [now - self.received_at, position, self.measured()[0]])

    def publish_state(self) -> None:
        with self.lock:
            position, velocity = self.measured()
        message = JointState()
        message.header.stamp = self.node.get_clock().now().to_msg()
        message.name = list(self.state_joints)
        message.position = [position] + [0.0] * (len(self.state_joints) - 1)
        message.velocity = [velocity] + [0.0] * (len(self.state_joints) - 1)
        self.publisher.publish(message)

    def record(self) -> dict[str, Any]:
        with self.lock:
            return {"trajectories": self.records, "refused": self.refused, "stops": self.stops,
                    "hop_height_m": self.plant.hop_height_m, "halted": self.halted}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller-name", default="joint_trajectory_controller")
    parser.add_argument("--joints", default="hop_joint", help="the controller's joints (comma)")
    parser.add_argument("--state-joints", default="", help="joints on /joint_states (comma; "
                        "default: the controller's)")
    parser.add_argument("--terrain", default="rigid")
    parser.add_argument("--start-position-m", type=float, default=0.0)
    parser.add_argument("--update-rate-hz", type=float, default=250.0)
    parser.add_argument("--state-every", type=int, default=2, help="updates per JointState")
    parser.add_argument("--record-file", type=Path, default=None)
    parser.add_argument("--duration-s", type=float, default=300.0)
    args = parser.parse_args(argv)

    rclpy.init()
    controller = SimulatedController(args)
    executor = SingleThreadedExecutor()
    executor.add_node(controller.node)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())

    def spin() -> None:
        try:
            executor.spin()
        except ExternalShutdownException:
            pass

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    period = 1.0 / args.update_rate_hz
    t0 = time.monotonic()
    deadline = t0 + args.duration_s
    print("ready", flush=True)
    tick = 0
    next_at = t0
    while not stop.is_set() and time.monotonic() < deadline:
        now = time.monotonic()
        controller.update(t0, now)
        if tick % args.state_every == 0:
            controller.publish_state()
        tick += 1
        next_at = max(next_at + period, time.monotonic() - period)
        stop.wait(max(next_at - time.monotonic(), 0.0))
    if args.record_file is not None:
        args.record_file.write_text(json.dumps(controller.record()), encoding="utf-8")
    rclpy.shutdown()  # ends the spin (ExternalShutdownException) before anything is freed
    spinner.join(timeout=5.0)
    executor.shutdown(timeout_sec=1.0)
    controller.node.destroy_node()
    return 0


if __name__ == "__main__":
    sys.exit(main())
