"""terrain_jump: the ROS-free core of the terrain-aware jumping suite.

Physics (actuator loop, hopper, rigid and granular terrain) is written once as
CasADi expressions in :mod:`terrain_jump.model` and used by both the
collocation planner and the forward simulator. Nothing in this package
imports rclpy; the ROS nodes are thin glue around it.
"""

__version__ = "0.1.0"
