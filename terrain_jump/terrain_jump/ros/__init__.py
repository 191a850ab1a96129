"""The core's ROS 2 side: the only subpackage that imports rclpy or terrain_msgs.

* :mod:`~terrain_jump.ros.conversions`: core types <-> terrain_msgs messages;
* :mod:`~terrain_jump.ros.qos`: :mod:`terrain_jump.topics` QoS dictionaries -> QoSProfile;
* :mod:`~terrain_jump.ros.node`: what every node shares: a typed parameter table
  declared up front (descriptions, ranges, unknown keys of the params file
  refused), StartupError, the console fallback logger and ``run_node`` (the
  body of a node's ``main()``: executor, exit codes, clean shutdown);
* :mod:`~terrain_jump.ros.executors`: rclpy's MultiThreadedExecutor with its
  re-queueing of waiting handlers mended (the nodes' and the in-process tests');
* :mod:`~terrain_jump.ros.parameters`: the nodes' parameter tables as ROS-free data
  (the nodes declare them; ``terrain-jump launch`` checks ``--params`` against them);
* :mod:`~terrain_jump.ros.clients`: clients of the running suite on their own
  Contexts (:class:`~terrain_jump.ros.clients.PlanJumpClient` for /plan_jump,
  :class:`~terrain_jump.ros.clients.ExecuteJumpClient` for /execute_jump and
  what the camera saw on /rod_track);
* :mod:`~terrain_jump.ros.ros2_control_bridge`: the ``ros2_control`` hardware plugin
  (entry point ``ros2_control``): the plan as one JointTrajectory to a
  joint_trajectory_controller, JointState back, on a Context of its own;
* :mod:`~terrain_jump.ros.harness`: run a job against a sim suite of its own
  (launcher in the main thread, job in a worker, clean stop) and pick a free
  DDS domain; used by ``terrain-jump demo`` and ``bench/bench_service.py``.

Nothing is imported here: ``import terrain_jump.ros`` stays cheap and ROS-free, and
each module imports rclpy when it is itself imported (after
:func:`terrain_jump.suite.workspace.ensure_ros_environment` in a CLI subcommand).
"""
