"""What a bag's replay (``terrain-jump bag play``, :mod:`terrain_jump.ros.player`) defaults to.

ROS-free, so the CLI's flags and the DDS player share the values without the CLI
importing rclpy before it parses its arguments.
"""

from __future__ import annotations

__all__ = ["DEFAULT_DISCOVERY_WAIT_S"]

#: [s] How long a player waits after advertising its topics before the first message,
#: for subscribers to match (``ros2 bag play --delay``; ``terrain-jump bag play --delay``).
DEFAULT_DISCOVERY_WAIT_S = 1.0
