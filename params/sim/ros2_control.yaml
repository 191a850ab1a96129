# Profile sim-ros2-control: the ros2_control bridge against the simulated
# joint_trajectory_controller (node joint_trajectory_controller). Applied after each
# node's own file (params/executor_node.yaml, params/sim_controller.yaml), before --params.
executor_node:
  ros__parameters:
    plugin: ros2_control
    ros2_control:
      controller_name: joint_trajectory_controller
      joint_name: hop_joint
      joint_states_topic: /joint_states
      units_per_m: 1.0
      segment_ms: 10
      # [s] DDS discovery of the controller on a loaded machine can take seconds.
      connect_timeout_s: 20.0
joint_trajectory_controller:
  ros__parameters:
    joints: hop_joint
