# Lab: an actuator under ros2_control, driven through its joint_trajectory_controller.
#   (the lab's controller_manager with a joint_trajectory_controller and a
#    joint_state_broadcaster running on the same ROS_DOMAIN_ID)
#   terrain-jump launch lab --params params/lab/ros2_control.yaml
#   terrain-jump jump --height 0.06 --terrain poppy_seeds
# Applied after params/executor_node.yaml. Every key is checked before anything starts
# (ros2_control.* = terrain_jump.hardware.ros2_control.PARAMETERS).
executor_node:
  ros__parameters:
    plugin: ros2_control
    terrain: poppy_seeds
    ros2_control:
      # The controller: topic /<name>/joint_trajectory, action /<name>/follow_joint_trajectory.
      controller_name: joint_trajectory_controller
      # The controller's joint that drives the actuator (as in the URDF).
      joint_name: hop_joint
      # sensor_msgs/JointState with the joint's measured position (joint_state_broadcaster).
      joint_states_topic: /joint_states
      # true: the FollowJointTrajectory action (needs control_msgs); false: the topic.
      use_action: false
      # [joint units/m] 1 for a prismatic joint in metres; rad/m for a motor joint.
      units_per_m: 1.0
      # [ms] time between trajectory points.
      segment_ms: 10
      # [s] how long configure waits for the controller and the first JointState.
      connect_timeout_s: 10.0
      # [m] largest distance from the trajectory while it runs; end within goal_tolerance_m.
      path_tolerance_m: 0.01
      goal_tolerance_m: 0.002
