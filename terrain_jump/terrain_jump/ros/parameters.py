"""The suite's nodes' parameter tables, as ROS-free data (nothing here imports rclpy).

The planner node declares :data:`PLANNER_PARAMETERS` and the executor node
:func:`executor_parameters` (through :mod:`terrain_jump.ros.node`), and
``terrain-jump launch`` / ``demo`` check ``--params`` overrides against
:data:`NODE_PARAMETERS` before any node starts
(:func:`terrain_jump.suite.launcher.resolve_nodes`). The planner's ranges and
defaults come from :mod:`terrain_jump.planning.request`, their one source; a
hardware plugin's come from its class's ``PARAMETERS``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping

from terrain_jump.parameter_spec import ParameterSpec, check_parameter_table
from terrain_jump.planning.request import (
    DEFAULT_NODES_PER_PHASE,
    DEFAULT_TIME_LIMIT_S,
    MAX_TIME_LIMIT_RANGE_S,
    MAX_TIME_LIMIT_S,
    NODES_PER_PHASE_RANGE,
    TIME_LIMIT_RANGE_S,
)

#: The planner node's parameters (planner_node/planner_node/planner_node.py declares
#: them; params/planner_node.yaml documents them). Ranges are enforced by rclpy.
PLANNER_PARAMETERS: tuple[ParameterSpec, ...] = check_parameter_table((
    ParameterSpec(
        "params_dir",
        "",
        "Directory with robot.yaml and terrains/*.yaml; empty: the repository's "
        "params/ (terrain_jump.params.default_params_dir()).",
        read_only=True,
    ),
    ParameterSpec(
        "default_terrain",
        "poppy_seeds",
        "Terrain profile (file name in <params_dir>/terrains/ without .yaml) used "
        "when a request leaves `terrain` empty.",
    ),
    ParameterSpec(
        "default_nodes_per_phase",
        DEFAULT_NODES_PER_PHASE,
        "[-] Collocation nodes per phase when a request leaves nodes_per_phase 0 "
        "(the paper uses 31).",
        int_range=NODES_PER_PHASE_RANGE,
    ),
    ParameterSpec(
        "default_time_limit_s",
        DEFAULT_TIME_LIMIT_S,
        "[s] IPOPT wall-clock limit per solve when a request leaves time_limit 0.",
        float_range=TIME_LIMIT_RANGE_S,
    ),
    ParameterSpec(
        "max_time_limit_s",
        MAX_TIME_LIMIT_S,
        "[s] Highest time_limit a request may ask for (the planner solves one request "
        "at a time: one client must not hold it for long); a request above is refused.",
        float_range=MAX_TIME_LIMIT_RANGE_S,
    ),
    ParameterSpec(
        "cache_dir",
        "",
        "Solution cache directory (warm starts); empty: ~/.cache/terrain_jump.",
        read_only=True,
    ),
    ParameterSpec(
        "prefill_cache",
        False,
        "true: fill the solution cache in a background thread at start-up; "
        "requests are served between its solves.",
        read_only=True,
    ),
    ParameterSpec(
        "discovery_wait_s",
        3.0,
        "[s] How long start-up looks for another /plan_jump server on the domain before "
        "serving (one that answers makes this node refuse to start); DDS discovery on a "
        "loaded machine or network may take seconds.",
        float_range=(0.1, 60.0),
        read_only=True,
    ),
))

#: The executor node's own parameters (executor_node/executor_node/executor_node.py
#: declares them with every installed plugin's, see executor_parameters();
#: params/executor_node.yaml documents them).
EXECUTOR_PARAMETERS: tuple[ParameterSpec, ...] = check_parameter_table((
    ParameterSpec(
        "plugin",
        "sim",
        "Hardware plugin driving the rig: an entry-point name of the "
        "terrain_jump.hardware group (`sim` is the simulated rig, `loopback` mock "
        "hardware). Its own parameters are '<plugin>.<name>'.",
        read_only=True,
    ),
    ParameterSpec(
        "params_dir",
        "",
        "Directory with robot.yaml and terrains/*.yaml; empty: the repository's "
        "params/ (terrain_jump.params.default_params_dir()).",
        read_only=True,
    ),
    ParameterSpec(
        "terrain",
        "poppy_seeds",
        "Terrain the rig stands on (a terrain profile name): a plan made for another "
        "terrain or parameter set is refused unless the goal sets allow_other_rig.",
        read_only=True,
    ),
    ParameterSpec(
        "auto_activate",
        True,
        "true: configure and activate the hardware at start-up, so the node serves "
        "without a lifecycle manager; false: wait for `ros2 lifecycle set`.",
        read_only=True,
    ),
    ParameterSpec(
        "watchdog_timeout_s",
        0.5,
        "[s] A plugin call that has not returned after this long marks the plugin "
        "stalled: the motion is stopped (emergency stop) and the goal aborted.",
        read_only=True,
        float_range=(0.01, 30.0),
    ),
    ParameterSpec(
        "state_batch_rate_hz",
        50.0,
        "[Hz] How often actuator states (and camera samples) are published as a batch "
        "on /actuator_state (/rod_track) while a jump runs.",
        float_range=(1.0, 1000.0),
    ),
    ParameterSpec(
        "state_batch_max_samples",
        2000,
        "[-] Largest batch: a batch is published early when it holds this many samples.",
        int_range=(1, 100_000),
    ),
    ParameterSpec(
        "camera_frames",
        False,
        "true: also publish a rendered camera frame of the ball (sensor_msgs/Image mono8 "
        "on /camera/image_raw) for each camera sample of the plugin, for the observer's "
        "image path (track_frames).",
        read_only=True,
    ),
    ParameterSpec(
        "camera_frame_rows",
        512,
        "[px] rows of a rendered frame (the vertical axis of the jump).",
        read_only=True,
        int_range=(16, 4096),
    ),
    ParameterSpec(
        "camera_frame_columns",
        64,
        "[px] columns of a rendered frame.",
        read_only=True,
        int_range=(16, 4096),
    ),
    ParameterSpec(
        "camera_frame_metres_per_pixel",
        2e-4,
        "[m] scale of the rendered frames at the ball.",
        read_only=True,
        float_range=(1e-7, 0.1),
    ),
    ParameterSpec(
        "camera_frame_zero_row",
        360.0,
        "[px] row of the ball's centre at its rest height in the rendered frames (rows "
        "grow downwards; 360 of 512 at 0.2 mm/px: 30 mm below rest to 70 mm above).",
        read_only=True,
        float_range=(-1e6, 1e6),
    ),
))


#: The observer node's parameters (observer_node/observer_node/observer_node.py declares
#: them; params/observer_node.yaml documents them).
OBSERVER_PARAMETERS: tuple[ParameterSpec, ...] = check_parameter_table((
    ParameterSpec(
        "bag_dir",
        "",
        "Directory the jump bags go into (one rosbag2 bag per jump, named by time, plan, "
        "terrain and target); empty: ~/terrain_jump_bags.",
        read_only=True,
    ),
    ParameterSpec(
        "record",
        True,
        "true: record one bag per jump; false: observe (publish /apex) only.",
        read_only=True,
    ),
    ParameterSpec(
        "preroll_s",
        0.5,
        "[s] messages kept from before each jump's start and written at the head of its "
        "bag (the rest height before motion, the latched plan).",
        read_only=True,
        float_range=(0.0, 30.0),
    ),
    ParameterSpec(
        "flush_interval_s",
        0.1,
        "[s] the bag's chunk is closed and flushed this often: a killed observer loses "
        "at most that much (terrain-jump bag repair recovers the rest).",
        read_only=True,
        float_range=(0.01, 10.0),
    ),
    ParameterSpec(
        "end_linger_s",
        0.5,
        "[s] after the goal's end, how long the bag stays open for batches still in "
        "flight (the executor's last batch may trail its result).",
        float_range=(0.0, 10.0),
    ),
    ParameterSpec(
        "idle_timeout_s",
        3.0,
        "[s] a bag is closed when no message of its plan has come for this long and the "
        "goal's end was not seen (the executor died, the status was lost).",
        float_range=(0.1, 600.0),
    ),
    ParameterSpec(
        "apex_top_fraction",
        0.05,
        "[-] part of the rise below the peak that the apex fit uses: the rod on its "
        "actuator is ballistic only near the apex (the landing command retracts it).",
        float_range=(0.001, 1.0),
    ),
    ParameterSpec(
        "apex_fit_gravity",
        True,
        "true: fit the curvature of the top too (the rod moves relative to the body "
        "in flight); false: fix it at standard gravity.",
    ),
    ParameterSpec(
        "track_frames",
        False,
        "true: also run the built-in white-ball tracker on camera frames (image_topic), "
        "record them, and find the apex from the frames instead of /rod_track.",
        read_only=True,
    ),
    ParameterSpec(
        "image_topic",
        "/camera/image_raw",
        "sensor_msgs/Image topic of the camera frames (mono8 or rgb8), with track_frames.",
        read_only=True,
    ),
    ParameterSpec(
        "metres_per_pixel",
        1e-4,
        "[m] the camera's scale at the ball (frames path).",
        float_range=(1e-7, 0.1),
    ),
    ParameterSpec(
        "zero_height_row",
        360.0,
        "[px] image row of the ball's centre at zero height; rows grow downwards "
        "(frames path).",
        float_range=(-1e6, 1e6),
    ),
    ParameterSpec(
        "threshold",
        128,
        "[-] grey level above which a pixel is the ball (frames path).",
        int_range=(1, 254),
    ),
))


#: The simulated Copley drive node of the ``sim-copley-*`` profiles
#: (:mod:`terrain_jump.ros.rig_sim`; params/copley_drive_sim.yaml documents them).
COPLEY_DRIVE_SIM_PARAMETERS: tuple[ParameterSpec, ...] = check_parameter_table((
    ParameterSpec("transport", "serial", "serial: Copley's ASCII protocol on a pseudo-terminal; "
                  "canopen: a CiA 402 node on a python-can bus (as copley.transport).",
                  read_only=True),
    ParameterSpec("port_link", "copley_drive.pty", "serial: a symlink made at this path to "
                  "the pty's device (relative: in the node's working directory, the launch "
                  "run's directory); the executor's copley.port names the same path.",
                  read_only=True),
    ParameterSpec("baud", 9600, "[bit/s] serial: the drive's rate at power-on (the driver "
                  "switches it with r0x90).", read_only=True, int_range=(9600, 115200)),
    ParameterSpec("can_interface", "udp_multicast", "canopen: python-can interface "
                  "(udp_multicast: across processes on this machine; socketcan for vcan0).",
                  read_only=True),
    ParameterSpec("can_channel", "239.74.163.2", "canopen: python-can channel (a multicast "
                  "group for udp_multicast, vcan0 for socketcan).", read_only=True),
    ParameterSpec("node_id", 1, "[-] canopen: the drive's node id.", read_only=True,
                  int_range=(1, 127)),
    ParameterSpec("bitrate", 1_000_000, "[bit/s] canopen: the bus bitrate.", read_only=True,
                  int_range=(10_000, 1_000_000)),
    ParameterSpec("counts_per_m", 1e6, "[counts/m] encoder counts per metre (as "
                  "copley.counts_per_m).", read_only=True, float_range=(1.0, 1e9)),
    ParameterSpec("buffer_depth", 32, "[-] PVT buffer slots.", read_only=True,
                  int_range=(2, 255)),
    ParameterSpec("servo_rate_hz", 1000.0, "[Hz] how often the rig is advanced to the "
                  "drive's clock (also the camera's frame rate).", read_only=True,
                  float_range=(50.0, 20_000.0)),
    ParameterSpec("terrain", "poppy_seeds", "Terrain the simulated rig stands on (as the "
                  "executor's terrain).", read_only=True),
    ParameterSpec("params_dir", "", "Directory with robot.yaml and terrains/; empty: the "
                  "repository's params/.", read_only=True),
    ParameterSpec("camera_batch_rate_hz", 50.0, "[Hz] batches per second on /rod_track.",
                  read_only=True, float_range=(1.0, 1000.0)),
    ParameterSpec("ready_file", "copley_drive_sim.ready", "Written (relative: in the working "
                  "directory) once the drive answers; the launcher starts the executor "
                  "after it.", read_only=True),
))

#: The simulated joint_trajectory_controller of the ``sim-ros2-control`` profile
#: (:mod:`terrain_jump.ros.sim_controller`; params/sim_controller.yaml). Its node name is
#: the controller's name (the launcher's ``-r __node:=``).
SIM_CONTROLLER_PARAMETERS: tuple[ParameterSpec, ...] = check_parameter_table((
    ParameterSpec("joints", "hop_joint", "The controller's joints (comma-separated).",
                  read_only=True),
    ParameterSpec("state_joints", "", "Joints on /joint_states (comma-separated; empty: the "
                  "controller's).", read_only=True),
    ParameterSpec("terrain", "poppy_seeds", "Terrain the simulated rig stands on.",
                  read_only=True),
    ParameterSpec("params_dir", "", "Directory with robot.yaml and terrains/; empty: the "
                  "repository's params/.", read_only=True),
    ParameterSpec("start_position_m", 0.0, "[m] the joint's position at start-up.",
                  read_only=True, float_range=(-1.0, 1.0)),
    ParameterSpec("update_rate_hz", 250.0, "[Hz] the controller's update rate (also the "
                  "camera's frame rate).", read_only=True, float_range=(10.0, 2000.0)),
    ParameterSpec("state_every", 2, "[-] updates per JointState message.", read_only=True,
                  int_range=(1, 1000)),
    ParameterSpec("camera_batch_rate_hz", 50.0, "[Hz] batches per second on /rod_track.",
                  read_only=True, float_range=(1.0, 1000.0)),
    ParameterSpec("ready_file", "sim_controller.ready", "Written (relative: in the working "
                  "directory) once the controller subscribes and publishes; the launcher "
                  "starts the executor after it.", read_only=True),
))


def prefixed(plugin_name: str, specs: tuple[ParameterSpec, ...]) -> tuple[ParameterSpec, ...]:
    """A plugin's parameter table as the executor declares it: '<plugin>.<name>',
    read-only (the plugin reads them once, at configure)."""
    return tuple(
        dataclasses.replace(spec, name=f"{plugin_name}.{spec.name}", read_only=True)
        for spec in specs
    )


def plugin_parameter_tables() -> dict[str, tuple[ParameterSpec, ...]]:
    """Every installed plugin's own parameters by plugin name (its class's PARAMETERS).

    A plugin whose entry point does not load is left out here: the node says why
    when it is the one configured (HardwareComponent.configure).
    """
    from terrain_jump.errors import TerrainJumpError
    from terrain_jump.hardware import registry

    tables: dict[str, tuple[ParameterSpec, ...]] = {}
    for name in registry.installed_plugins():
        try:
            cls = registry.load_plugin_class(name)
        except (TerrainJumpError, ImportError):
            continue
        tables[name] = tuple(cls.PARAMETERS)
    return tables


def executor_parameters(
    plugin_tables: Mapping[str, tuple[ParameterSpec, ...]] | None = None,
) -> tuple[ParameterSpec, ...]:
    """The executor node's whole table: its own, then each plugin's under '<plugin>.'.

    Every installed plugin's parameters are declared (not only the configured
    one's), so params/executor_node.yaml can hold a section per plugin and
    switching ``plugin`` needs no edit of the file.
    """
    tables = plugin_parameter_tables() if plugin_tables is None else plugin_tables
    specs = list(EXECUTOR_PARAMETERS)
    for name in sorted(tables):
        specs.extend(prefixed(name, tables[name]))
    return check_parameter_table(specs)


class _NodeTables(Mapping[str, tuple[ParameterSpec, ...]]):
    """NODE_PARAMETERS: the executor's table is built on first use (it loads the
    installed plugins' classes, which importing this module must not do)."""

    _names = ("planner_node", "executor_node", "observer_node", "copley_drive_sim",
              "sim_controller")

    def __init__(self) -> None:
        self._executor: tuple[ParameterSpec, ...] | None = None

    def __getitem__(self, key: str) -> tuple[ParameterSpec, ...]:
        if key == "planner_node":
            return PLANNER_PARAMETERS
        if key == "observer_node":
            return OBSERVER_PARAMETERS
        if key == "copley_drive_sim":
            return COPLEY_DRIVE_SIM_PARAMETERS
        if key == "sim_controller":
            return SIM_CONTROLLER_PARAMETERS
        if key == "executor_node":
            if self._executor is None:
                self._executor = executor_parameters()
            return self._executor
        raise KeyError(key)

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


#: Parameter tables by executable (``NodeSpec.executable`` of the profiles).
NODE_PARAMETERS: Mapping[str, tuple[ParameterSpec, ...]] = _NodeTables()
