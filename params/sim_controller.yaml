# Parameters of the simulated joint_trajectory_controller node (terrain_jump.ros.sim_controller,
# executable sim_controller of executor_node) that the sim-ros2-control profile runs for the
# ros2_control bridge. The node's name is the controller's (topic
# /joint_trajectory_controller/joint_trajectory). It moves the simulated rig, publishes
# /joint_states and is the rig's camera on /rod_track. Every key is
# terrain_jump.ros.parameters.SIM_CONTROLLER_PARAMETERS; all read-only.
joint_trajectory_controller:
  ros__parameters:
    # The controller's joints (comma-separated); the bridge's ros2_control.joint_name.
    joints: hop_joint
    # Joints on /joint_states (comma-separated; "" = the controller's).
    state_joints: ""
    # The terrain the simulated rig stands on (as the executor's terrain).
    terrain: poppy_seeds
    # Directory with robot.yaml and terrains/; "" = this repository's params/.
    params_dir: ""
    # [m] the joint's position at start-up.
    start_position_m: 0.0
    # [Hz] the controller's update rate (JTC's default 100..1000); also the camera's.
    update_rate_hz: 250.0
    # [-] updates per /joint_states message.
    state_every: 2
    # [Hz] batches per second on /rod_track.
    camera_batch_rate_hz: 50.0
    # Written in the run directory once the controller runs; the launcher starts the
    # executor after it.
    ready_file: sim_controller.ready
