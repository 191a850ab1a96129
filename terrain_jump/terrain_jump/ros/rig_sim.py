"""The simulated rig behind a lab driver, as ROS nodes of the ``sim-*`` launch profiles.

A lab driver (``copley``, ``ros2_control``) talks to a drive or a controller;
in the ``sim-copley-serial``, ``sim-copley-can`` and ``sim-ros2-control``
profiles that counterpart is simulated, in its own process, and moves the
stepped plant. Being the rig, it is also the rig's camera: it publishes the
ball's height above rest on ``/rod_track`` (RodTrackBatch, name and QoS from
:mod:`terrain_jump.topics`), as the ``sim`` plugin's camera does through the
executor, so ``terrain-jump jump`` reports the rig's hop height with every driver.

* :class:`RodTrackPublisher`: a :class:`~terrain_jump.hardware.interface.CameraSource`'s
  samples as RodTrackBatch messages. A batch names the plan being executed, which
  only the executor knows: it is the plan id of the latest ``/actuator_state``
  batch, and a camera batch waits (up to :data:`PLAN_ID_WAIT_S`) for a state batch
  that arrived after its first sample, so a new jump's first frames are not
  published under the previous jump's id.
* :class:`CopleyDriveSimNode` (executable ``copley_drive_sim``): the simulated
  Copley drive of :mod:`terrain_jump.hardware.copley.drive_sim` on a pty (a
  symlink at ``port_link`` points at it) or of :mod:`~terrain_jump.hardware.copley.canopen_sim`
  on a python-can bus; writes ``ready_file`` once the drive answers.

The simulated joint_trajectory_controller is :mod:`terrain_jump.ros.sim_controller`.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from pathlib import Path
from typing import Any

from rclpy.node import Node
from terrain_msgs.msg import ActuatorStateBatch, RodTrackBatch

from terrain_jump import topics
from terrain_jump.hardware.copley.canopen_sim import CanopenSimulatedDrive
from terrain_jump.hardware.copley.drive_sim import PvtDriveCore, SimulatedCopleyDrive
from terrain_jump.hardware.interface import CameraSamples, CameraSource
from terrain_jump.params import load_model_params
from terrain_jump.ros.conversions import rod_track_batch
from terrain_jump.ros.node import SINGLE_THREADED, StartupError, SuiteNode, run_node
from terrain_jump.ros.parameters import COPLEY_DRIVE_SIM_PARAMETERS
from terrain_jump.ros.qos import qos_profile

__all__ = ["PLAN_ID_WAIT_S", "CopleyDriveSimNode", "RodTrackPublisher", "copley_drive_sim_main",
           "write_ready_file"]

#: [s] Longest a camera batch waits for the executor's /actuator_state to name its plan.
PLAN_ID_WAIT_S = 1.0


class RodTrackPublisher:
    """Publishes a camera source's samples on /rod_track (see the module docstring)."""

    def __init__(self, node: Node, source: CameraSource, batch_rate_hz: float) -> None:
        self._source = source
        self._plan_id = ""
        self._state_seen_at = -1.0  # monotonic arrival of the latest /actuator_state batch
        self._pending: list[tuple[float, float]] = []
        self._pending_since = 0.0  # monotonic time the oldest pending sample was taken
        self._publisher = node.create_publisher(
            RodTrackBatch, topics.ROD_TRACK_TOPIC, qos_profile(topics.ROD_TRACK_QOS))
        node.create_subscription(ActuatorStateBatch, topics.ACTUATOR_STATE_TOPIC,
                                 self._on_state, qos_profile(topics.ACTUATOR_STATE_QOS))
        self.published_samples = 0
        node.create_timer(1.0 / batch_rate_hz, self.publish)

    def _on_state(self, message: ActuatorStateBatch) -> None:
        if message.plan_id:
            self._plan_id = str(message.plan_id)
            self._state_seen_at = time.monotonic()

    def publish(self) -> None:
        """Take the source's new samples; publish what waits once its plan is known."""
        now = time.monotonic()
        taken = self._source.take_camera_samples()
        if taken.time_s:
            if not self._pending:
                self._pending_since = now
            self._pending.extend(zip(taken.time_s, taken.rod_height_m, strict=True))
        if not self._pending:
            return
        if self._state_seen_at < self._pending_since and now - self._pending_since < \
                PLAN_ID_WAIT_S:
            return  # the executor has not yet said which plan this motion is
        samples, self._pending = self._pending, []
        # The stamp: host time at the start of motion, the newest sample being about now.
        start_unix_s = time.time() - samples[-1][0]
        message = rod_track_batch(CameraSamples([s[0] for s in samples],
                                                [s[1] for s in samples]),
                                  self._plan_id, start_unix_s)
        self._publisher.publish(message)
        self.published_samples += len(samples)


def write_ready_file(path: str, text: str) -> None:
    """Write the file the launcher waits for (atomically: it never sees half of it)."""
    if not path:
        return
    target = Path(path)
    tmp = target.with_name(f".{target.name}.tmp")
    tmp.write_text(text + "\n", encoding="utf-8")
    os.replace(tmp, target)


class CopleyDriveSimNode(SuiteNode):
    """A simulated Copley drive (pty or CAN) and the rig's camera (module docstring)."""

    PARAMETERS = COPLEY_DRIVE_SIM_PARAMETERS

    def __init__(self, argv: list[str]) -> None:
        super().__init__("copley_drive_sim", argv=argv)
        p: dict[str, Any] = {s.name: self.get_parameter(s.name).value for s in self.PARAMETERS}
        transport = str(p["transport"])
        if transport not in ("serial", "canopen"):
            raise StartupError(f"transport must be serial or canopen, got {transport!r}")
        try:
            model = load_model_params(str(p["terrain"]), str(p["params_dir"]) or None)
        except Exception as exc:  # ParameterError, a missing file: say which
            raise StartupError(f"cannot load the rig's parameters: {exc}") from exc
        common: dict[str, Any] = dict(counts_per_m=float(p["counts_per_m"]),
                                      buffer_depth=int(p["buffer_depth"]),
                                      servo_rate_hz=float(p["servo_rate_hz"]))
        self._link = ""
        self.drive: PvtDriveCore
        if transport == "serial":
            serial_drive = SimulatedCopleyDrive(model, baud=int(p["baud"]), **common)
            pty = serial_drive.start()
            self.drive = serial_drive
            link = str(p["port_link"])
            if link:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(link)
                os.symlink(pty, link)
                self._link = link
            where = f"{pty} (link {link}) at {p['baud']} baud" if link else pty
        else:
            can_drive = CanopenSimulatedDrive(
                model, node_id=int(p["node_id"]), can_interface=str(p["can_interface"]),
                can_channel=str(p["can_channel"]), bitrate=int(p["bitrate"]), **common)
            try:
                can_drive.start()
            except (OSError, ValueError, ImportError) as exc:
                raise StartupError(f"cannot open CAN interface {p['can_interface']!r} channel "
                                   f"{p['can_channel']!r}: {exc}") from exc
            self.drive = can_drive
            where = (f"CANopen node {p['node_id']} on {p['can_interface']} channel "
                     f"{p['can_channel']}")
        self.camera = RodTrackPublisher(self, self.drive, float(p["camera_batch_rate_hz"]))
        write_ready_file(str(p["ready_file"]), where)
        self.log_info(f"ready: simulated Copley drive on {where}, terrain {p['terrain']}, "
                      f"camera on {topics.ROD_TRACK_TOPIC}")

    def stop(self) -> None:
        """Close the drive (its threads and its pty or bus) and remove the link."""
        self.drive.close()
        if self._link:
            with contextlib.suppress(OSError):
                os.unlink(self._link)


def copley_drive_sim_main(args: list[str] | None = None) -> int:
    """Entry point of the ``copley_drive_sim`` node."""
    # Short callbacks in the default group: single-threaded (ros.node.SINGLE_THREADED says why).
    return run_node(CopleyDriveSimNode, "copley_drive_sim", args, num_threads=SINGLE_THREADED)


if __name__ == "__main__":
    sys.exit(copley_drive_sim_main())
