"""A simulated ros2_control joint_trajectory_controller on the stepped plant.

The counterpart of the ``ros2_control`` bridge: the tests run it as its own
process (``python -m terrain_jump.ros.sim_controller --joints ...``), as a lab's
controller_manager is, and the ``sim-ros2-control`` launch profile runs it as
the node ``sim_controller`` (its ROS parameters: :data:`SIM_CONTROLLER_PARAMETERS`,
node name = the controller's name).

What it does as JTC does (ros2_controllers, Jazzy): a node named after the
controller subscribes to ``/<controller>/joint_trajectory``; a trajectory is
checked as ``validate_trajectory_msg`` checks it (joint names against the
controller's joints, times strictly increasing, zero end velocity) and,
when refused, only logged (its words, on the controller's logger) while the
joint holds; a taken one replaces the running one and is sampled at the update
rate by the same spline (:class:`terrain_jump.hardware.ros2_control.SplineTrajectory`);
an empty trajectory holds the current position. Each update's sample (position
and velocity) is the command of the hardware: here the drive and hopper of
:class:`terrain_jump.simulation.plant.Plant`, advanced to the wall clock. A
joint_state_broadcaster's ``/joint_states`` carries the state joints: the first
is the plant's actuator extension (metres), the others stand still at 0 (another
joint of the robot, which a controller without it refuses).

It is also the rig's camera (:meth:`SimulatedController.take_camera_samples`): at
each update while a trajectory runs and for :data:`CAMERA_AFTER_S` after it, the
ball's height above its height when the trajectory arrived, timed from then;
:class:`terrain_jump.ros.rig_sim.RodTrackPublisher` puts them on /rod_track.

With the command line, on SIGTERM (or after ``--duration-s``) it writes
``--record-file``: every taken trajectory's samples (time since it arrived, the
reference, the measured position), the refusals in JTC's words, the empty
trajectories (stops) received, and the plant's hop height.
"""


from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from terrain_jump.hardware.interface import CameraSamples
from terrain_jump.hardware.ros2_control import (
    SplineTrajectory,
    TrajectoryPoint,
    validate_trajectory,
)
from terrain_jump.params import load_model_params
from terrain_jump.ros.node import SINGLE_THREADED, StartupError, SuiteNode, run_node
from terrain_jump.ros.parameters import SIM_CONTROLLER_PARAMETERS
from terrain_jump.simulation.plant import Plant, SimulationError

__all__ = ["CAMERA_AFTER_S", "ControllerSettings", "SimControllerNode", "SimulatedController",
           "main", "node_main", "points_of", "run_updates"]

#: [s] How long after a trajectory's end the camera goes on (the rig lands and settles).
CAMERA_AFTER_S = 1.5
CAMERA_KEEP = 60_000  # samples kept when nobody takes them


@dataclass(frozen=True)
class ControllerSettings:
    """What the simulated controller is (the command line's or the node's parameters)."""

    joints: tuple[str, ...] = ("hop_joint",)
    state_joints: tuple[str, ...] = ()  # () : the controller's joints
    terrain: str = "rigid"
    params_dir: str = ""
    start_position_m: float = 0.0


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
    """The controller on ``node`` (named after the controller) and its plant (module
    docstring); :meth:`update` is one controller update, :meth:`publish_state` one
    joint_state_broadcaster message."""

    def __init__(self, node: Node, settings: ControllerSettings) -> None:
        self.joints = list(settings.joints)
        self.state_joints = list(settings.state_joints or settings.joints)
        self.node = node
        self.plant = Plant(load_model_params(settings.terrain, settings.params_dir or None),
                           start_position_m=settings.start_position_m)
        self.lock = threading.Lock()
        self.trajectory: SplineTrajectory | None = None
        self.received_at = 0.0
        self.hold = (settings.start_position_m, 0.0)
        self.records: list[dict[str, Any]] = []
        self.refused: list[str] = []
        self.stops = 0  # empty trajectories received
        self.halted = ""
        self._rod_rest_m = float(self.plant.state[2])  # the camera's zero, reset per trajectory
        self._camera_until = -1.0  # monotonic end of the camera's recording
        self._camera: deque[tuple[float, float]] = deque(maxlen=CAMERA_KEEP)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(JointTrajectory,
                                      f"/{node.get_name()}/joint_trajectory",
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
            self._rod_rest_m = float(self.plant.state[2])
            self._camera_until = now + self.trajectory.end_time_s + CAMERA_AFTER_S

    def take_camera_samples(self) -> CameraSamples:
        """The ball's heights since the last call: [m] above its height when the trajectory
        arrived, [s] since then (the CameraSource protocol)."""
        samples = []
        while self._camera:
            samples.append(self._camera.popleft())
        return CameraSamples(time_s=[s[0] for s in samples],
                             rod_height_m=[s[1] for s in samples])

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
            if now <= self._camera_until:
                self._camera.append((now - self.received_at,
                                     float(self.plant.state[2]) - self._rod_rest_m))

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


def run_updates(controller: SimulatedController, update_rate_hz: float, state_every: int,
                stop: threading.Event, deadline_s: float = math.inf) -> None:
    """The controller's update loop at ``update_rate_hz`` on the wall clock until ``stop``
    is set or ``deadline_s`` (monotonic) passes."""
    period = 1.0 / update_rate_hz
    t0 = time.monotonic()
    tick = 0
    next_at = t0
    while not stop.is_set() and time.monotonic() < deadline_s:
        now = time.monotonic()
        controller.update(t0, now)
        if tick % state_every == 0:
            controller.publish_state()
        tick += 1
        next_at = max(next_at + period, time.monotonic() - period)
        stop.wait(max(next_at - time.monotonic(), 0.0))


class SimControllerNode(SuiteNode):
    """The controller as a node of the ``sim-ros2-control`` profile: its parameters are
    :data:`SIM_CONTROLLER_PARAMETERS`, its name the controller's; also the rig's camera
    on /rod_track."""

    PARAMETERS = SIM_CONTROLLER_PARAMETERS

    def __init__(self, argv: list[str]) -> None:
        from terrain_jump.ros.rig_sim import RodTrackPublisher, write_ready_file

        super().__init__("joint_trajectory_controller", argv=argv)
        p = {s.name: self.get_parameter(s.name).value for s in self.PARAMETERS}
        joints = tuple(j.strip() for j in str(p["joints"]).split(",") if j.strip())
        if not joints:
            raise StartupError("joints is empty: name the controller's joints")
        state = tuple(j.strip() for j in str(p["state_joints"]).split(",") if j.strip())
        settings = ControllerSettings(joints, state, str(p["terrain"]), str(p["params_dir"]),
                                      float(p["start_position_m"]))
        try:
            self.controller = SimulatedController(self, settings)
        except Exception as exc:  # a missing terrain or parameter file: say which
            raise StartupError(f"cannot load the rig's parameters: {exc}") from exc
        self.camera = RodTrackPublisher(self, self.controller, float(p["camera_batch_rate_hz"]))
        self._stop = threading.Event()
        self._loop = threading.Thread(
            target=run_updates, name="sim-controller-updates", daemon=True,
            args=(self.controller, float(p["update_rate_hz"]), int(p["state_every"]),
                  self._stop))
        self._loop.start()
        write_ready_file(str(p["ready_file"]), self.get_name())
        self.log_info(f"ready: simulated joint_trajectory_controller /{self.get_name()} of "
                      f"{', '.join(joints)} on terrain {p['terrain']}, camera on /rod_track")

    def stop(self) -> None:
        """End the update loop."""
        self._stop.set()
        self._loop.join(timeout=2.0)


def node_main(args: list[str] | None = None) -> int:
    """Entry point of the ``sim_controller`` node (launch profile ``sim-ros2-control``)."""
    # Short callbacks in the default group: single-threaded (ros.node.SINGLE_THREADED says why).
    return run_node(SimControllerNode, "joint_trajectory_controller", args,
                    num_threads=SINGLE_THREADED)


def main(argv: list[str] | None = None) -> int:
    """The command-line controller of the tests (see the module docstring)."""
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
    settings = ControllerSettings(
        tuple(args.joints.split(",")),
        tuple(args.state_joints.split(",")) if args.state_joints else (),
        args.terrain, "", args.start_position_m)
    controller = SimulatedController(Node(args.controller_name), settings)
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
    print("ready", flush=True)
    run_updates(controller, args.update_rate_hz, args.state_every, stop,
                time.monotonic() + args.duration_s)
    if args.record_file is not None:
        args.record_file.write_text(json.dumps(controller.record()), encoding="utf-8")
    rclpy.shutdown()  # ends the spin (ExternalShutdownException) before anything is freed
    spinner.join(timeout=5.0)
    executor.shutdown(timeout_sec=1.0)
    controller.node.destroy_node()
    return 0


if __name__ == "__main__":
    sys.exit(main())
