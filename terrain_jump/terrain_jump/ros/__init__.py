"""The core's ROS 2 side: the only subpackage that imports rclpy or terrain_msgs.

* :mod:`~terrain_jump.ros.conversions`: core types <-> terrain_msgs messages;
* :mod:`~terrain_jump.ros.qos`: :mod:`terrain_jump.topics` QoS dictionaries -> QoSProfile.

Nothing is imported here: ``import terrain_jump.ros`` stays cheap and ROS-free, and
each module imports rclpy when it is itself imported (after
:func:`terrain_jump.suite.workspace.ensure_ros_environment` in a CLI subcommand).
"""
