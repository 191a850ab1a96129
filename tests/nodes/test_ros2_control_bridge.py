"""The ``ros2_control`` bridge over real DDS against a simulated joint_trajectory_controller
(terrain_jump.ros.sim_controller, its own process, as a lab's controller_manager is): the
conformance suite, an executor jump whose executed positions follow the plan's z_d, a
controller that refuses the trajectory, a controller that is not there, use_action
without control_msgs. ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE come from
tests/conftest.py (a domain of this run, this machine only)."""

from __future__ import annotations

import importlib.util
import json
import signal
import subprocess
import sys
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytest.importorskip("trajectory_msgs.msg")
pytest.importorskip("sensor_msgs.msg")

from rclpy.impl.implementation_singleton import rclpy_implementation  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from suite_support import spare_domain  # noqa: E402
from terrain_jump.execution import Executor  # noqa: E402
from terrain_jump.execution.outcome import ExecutionStatus, Feedback  # noqa: E402
from terrain_jump.hardware.component import HardwareComponent  # noqa: E402
from terrain_jump.hardware.conformance import PluginConformance  # noqa: E402
from terrain_jump.hardware.interface import CallbackReturn, LifecycleState  # noqa: E402
from terrain_jump.hardware.ros2_control import TrajectoryPoint, message_bytes  # noqa: E402
from terrain_jump.params import ModelParams, load_model_params  # noqa: E402
from terrain_jump.plan import Plan  # noqa: E402
from terrain_jump.planning import PlanStatus, plan_jump  # noqa: E402
from terrain_jump.ros.ros2_control_bridge import trajectory_message  # noqa: E402

#: timing: trajectories streamed to the controller in real time, connect timeouts;
#: tools/run_pytest.sh runs these alone.
pytestmark = [pytest.mark.ros, pytest.mark.timing]

SIM = ("-m", "terrain_jump.ros.sim_controller")  # the controller's command line
# Configure waits for DDS discovery (seconds on a loaded machine): the component's
# watchdog must outlast it. Every other call of the bridge returns at once.
WATCHDOG_S = 20.0
CONNECT_S = 10.0


class ControllerProcess:
    """The simulated controller as its own process; :meth:`close` returns its record."""

    def __init__(self, directory: Path, *options: str) -> None:
        directory.mkdir(parents=True, exist_ok=True)
        self.record_path = directory / "controller-record.json"
        argv = [sys.executable, *SIM, "--record-file", str(self.record_path), *options]
        self.process = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        text=True)
        assert self.process.stdout is not None
        line = self.process.stdout.readline().strip()
        assert line == "ready", self.process.stderr.read() if self.process.stderr else line

    def close(self) -> dict[str, Any]:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
        self.process.wait(timeout=30)
        return dict(json.loads(self.record_path.read_text()))

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait(timeout=10)


@pytest.fixture(scope="module")
def rigid() -> ModelParams:
    return load_model_params("rigid")


@pytest.fixture(scope="module")
def plan(rigid: ModelParams) -> Plan:
    """A whole 5 cm jump on rigid ground, from the planner."""
    outcome = plan_jump(rigid, 0.05)
    assert outcome.status is PlanStatus.PLANNED, outcome.message
    assert outcome.plan is not None
    return outcome.plan


@pytest.fixture
def controller(tmp_path: Path) -> Iterator[Any]:
    """``controller(*options)``: a simulated controller process, killed at teardown."""
    started: list[ControllerProcess] = []

    def start(*options: str) -> ControllerProcess:
        process = ControllerProcess(tmp_path / f"controller{len(started)}", *options)
        started.append(process)
        return process

    yield start
    for process in started:
        process.kill()


def component(rigid: ModelParams, **parameters: object) -> tuple[HardwareComponent, str]:
    """A component of the bridge, configured (when it can be) and activated."""
    c = HardwareComponent("ros2_control", watchdog_timeout_s=WATCHDOG_S)
    result = c.configure(rigid, "rigid", {"connect_timeout_s": CONNECT_S, **parameters})
    if result.status is CallbackReturn.SUCCESS:
        assert c.activate().status is CallbackReturn.SUCCESS
    return c, result.message


class TestRos2ControlConformance(PluginConformance):
    """The plugin API's conformance suite on the bridge, one controller for the class."""

    plugin_name = "ros2_control"
    parameters = {"connect_timeout_s": CONNECT_S}
    watchdog_timeout_s = WATCHDOG_S
    _directory: tempfile.TemporaryDirectory[str]
    _controller: ControllerProcess

    @classmethod
    def setup_class(cls) -> None:
        cls._directory = tempfile.TemporaryDirectory(prefix="ros2-control-conformance-")
        cls._controller = ControllerProcess(Path(cls._directory.name))

    @classmethod
    def teardown_class(cls) -> None:
        cls._controller.kill()
        cls._directory.cleanup()


def test_the_size_check_is_the_serialised_size() -> None:
    """rmw's serialised buffer has slack after the data: the computed size is where the
    data ends (all of it reads back as the message, one byte less does not)."""
    points = [TrajectoryPoint(0.01 * k, 0.001 * k, 0.1) for k in range(57)]
    for names in (["hop_joint"], ["a"], ["a_longer_joint_name"]):
        message = trajectory_message(names[0], points)
        data = serialize_message(message)
        size = message_bytes(len(points), names)
        assert deserialize_message(data[:size], JointTrajectory) == message
        with pytest.raises(rclpy_implementation.RMWError):
            deserialize_message(data[:size - 1], JointTrajectory)


def test_an_executor_jump_follows_the_plans_z_d(rigid: ModelParams, plan: Plan,
                                                controller: Any) -> None:
    sim = controller()
    c, message = component(rigid)
    assert c.state is LifecycleState.ACTIVE, message
    executor = Executor(c)
    prepared = executor.prepare(plan)
    assert prepared.link is not None and prepared.link.ok, prepared.link
    result = executor.execute(plan)
    assert result.status is ExecutionStatus.SUCCEEDED, result.message
    assert result.segments_sent == len(prepared.segments)
    assert result.buffer_depth == len(prepared.segments)  # the whole plan in one message
    c.shutdown()
    record = sim.close()
    assert record["refused"] == [] and record["halted"] == ""
    [taken] = record["trajectories"]
    assert taken["points"] == len(prepared.segments)
    samples = np.array(taken["samples"])
    t, reference, measured = samples[:, 0], samples[:, 1], samples[:, 2]
    command = plan.command()
    z_d, _, _ = command.evaluate(np.minimum(command.start_time_s + t, command.end_time_s))
    z_start = float(command.evaluate(np.array([command.start_time_s]))[0][0])
    # The joint started at rest at the controller's 0, so the reference must be z_d - z_d(0)
    # to the spline's error between 10 ms points (the stroke is several cm).
    assert np.ptp(z_d) > 0.02
    assert np.max(np.abs(reference - (z_d - z_start))) < 2e-4
    # and the plant under it tracked that reference
    assert np.max(np.abs(measured - reference)) < 0.01
    assert record["hop_height_m"] == pytest.approx(plan.predicted_apex_height_m, abs=2e-3)


def test_a_canceled_jump_stops_the_controller_with_an_empty_trajectory(
        rigid: ModelParams, plan: Plan, controller: Any) -> None:
    sim = controller()
    c, message = component(rigid)
    assert c.state is LifecycleState.ACTIVE, message
    cancel = threading.Event()

    def on_feedback(feedback: Feedback) -> None:
        if feedback.progress > 0.02:  # a few points into the stroke
            cancel.set()

    result = Executor(c).execute(plan, cancel=cancel, on_feedback=on_feedback)
    assert result.status is ExecutionStatus.CANCELED, result.message
    c.shutdown()
    record = sim.close()
    assert record["stops"] == 1  # JTC's "stop and hold"
    jump, hold = record["trajectories"]  # then the one-point hold where the joint was
    assert hold["points"] == 1
    # The jump's reference ended long before the plan's end (its samples stop at the stop).
    last_t = jump["samples"][-1][0]
    assert last_t < 0.5 * plan.command().end_time_s, last_t


def test_a_controller_that_dies_mid_jump_is_a_clear_error(
        rigid: ModelParams, plan: Plan, controller: Any) -> None:
    sim = controller()
    c, message = component(rigid)
    assert c.state is LifecycleState.ACTIVE, message

    def on_feedback(feedback: Feedback) -> None:
        if feedback.progress > 0.02:
            sim.kill()  # the controller_manager's process is gone: JointState stops

    result = Executor(c).execute(plan, on_feedback=on_feedback)
    assert result.status is ExecutionStatus.PLUGIN_ERROR
    assert "no JointState of the joint within state_timeout_s = 0.5 s" in result.message
    c.shutdown()


def test_a_controller_that_refuses_the_trajectory_is_a_clear_error(
        rigid: ModelParams, plan: Plan, controller: Any) -> None:
    # The controller drives hop_joint only; the robot also has other_joint on /joint_states.
    sim = controller("--joints", "hop_joint", "--state-joints", "hop_joint,other_joint")
    c, message = component(rigid, joint_name="other_joint")
    assert c.state is LifecycleState.ACTIVE, message
    executor = Executor(c)
    result = executor.execute(plan)
    assert result.status is ExecutionStatus.PLUGIN_ERROR
    assert "the joint does not follow the trajectory" in result.message
    assert "Incoming joint other_joint doesn't match the controller's joints." in result.message
    assert c.state is LifecycleState.ACTIVE  # made safe and re-armed: still serving
    c.shutdown()
    record = sim.close()
    assert record["trajectories"] == []
    assert record["refused"][0] == (
        "Incoming joint other_joint doesn't match the controller's joints.")


def test_a_controller_that_is_not_there_fails_configure(rigid: ModelParams,
                                                        controller: Any) -> None:
    controller("--controller-name", "another_controller")  # publishes /joint_states only
    c, message = component(rigid, connect_timeout_s=1.0)
    assert c.state is LifecycleState.UNCONFIGURED
    assert ("no subscriber on /joint_trajectory_controller/joint_trajectory within 1 s"
            in message), message
    # long enough to discover the controller's subscriber on a loaded machine first
    c, message = component(rigid, controller_name="another_controller", joint_name="knee",
                           connect_timeout_s=5.0)
    assert c.state is LifecycleState.UNCONFIGURED
    assert "JointState on /joint_states has the joints ['hop_joint'], not 'knee'" in message


def test_the_bridge_talks_on_its_own_domain(rigid: ModelParams, ros_domain_id: int,
                                            controller: Any) -> None:
    controller()  # on the run's domain (the environment's)
    elsewhere = spare_domain(7)  # no node of this run there
    c, message = component(rigid, ros_domain_id=elsewhere, connect_timeout_s=1.0)
    assert c.state is LifecycleState.UNCONFIGURED
    assert f"(ROS_DOMAIN_ID {elsewhere})" in message, message
    c, message = component(rigid, ros_domain_id=ros_domain_id)
    assert c.state is LifecycleState.ACTIVE, message
    c.shutdown()


@pytest.mark.skipif(importlib.util.find_spec("control_msgs") is not None,
                    reason="control_msgs is installed here")
def test_use_action_without_control_msgs_says_so(rigid: ModelParams) -> None:
    c, message = component(rigid, use_action=True)
    assert c.state is LifecycleState.UNCONFIGURED
    assert "use_action is true, but control_msgs is not installed here" in message
    assert "/joint_trajectory_controller/joint_trajectory" in message
