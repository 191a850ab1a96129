"""Console entries of the simulated counterparts of the lab drivers (launch profiles
``sim-copley-serial``, ``sim-copley-can``, ``sim-ros2-control``): the nodes themselves
live in the core's ROS layer (terrain_jump.ros.rig_sim, terrain_jump.ros.sim_controller)."""

from __future__ import annotations

from terrain_jump.ros.rig_sim import copley_drive_sim_main
from terrain_jump.ros.sim_controller import node_main


def copley_drive_sim() -> int:
    """The simulated Copley drive (pty or CAN) and the rig's camera."""
    return copley_drive_sim_main()


def sim_controller() -> int:
    """The simulated joint_trajectory_controller and the rig's camera."""
    return node_main()
