# Parameters of the executor node (executor_node/executor_node/executor_node.py).
# ROS 2 parameter file: `ros2 run executor_node executor_node --ros-args
# --params-file params/executor_node.yaml`; `terrain-jump launch` passes it.
# Every value is checked at start-up (types and ranges; so is every override
# given to `terrain-jump launch --params`); an unknown key stops the node with a
# message naming it. The hardware plugin's own parameters sit under its name
# (`sim:` below is the parameter sim.servo_rate_hz and so on); the names each
# plugin takes are its class's PARAMETERS (`ros2 param list /executor_node`).
executor_node:
  ros__parameters:
    # Hardware plugin (an entry point of the terrain_jump.hardware group):
    # sim = the simulated rig (with its camera), loopback = mock hardware.
    # An unknown name stops the node with the list of installed plugins. Read-only.
    plugin: sim
    # Directory holding robot.yaml and terrains/*.yaml. "" = this repository's
    # params/. Read-only.
    params_dir: ""
    # The terrain the rig stands on. A plan made for another terrain, or with
    # another parameter set than robot.yaml + this terrain, is refused unless
    # the goal sets allow_other_rig. Read-only.
    terrain: poppy_seeds
    # true: configure and activate the hardware at start-up (no lifecycle
    # manager needed); false: the node waits in UNCONFIGURED for
    # `ros2 lifecycle set /executor_node configure` / `activate`. Read-only.
    auto_activate: true
    # [s] a plugin call that has not returned after this long is a stalled
    # plugin: emergency stop, the goal is aborted. Range 0.01..30. Read-only.
    watchdog_timeout_s: 0.5
    # [Hz] batches per second on /actuator_state and /rod_track during a jump.
    # Range 1..1000.
    state_batch_rate_hz: 50.0
    # [-] a batch is published early when it holds this many samples. Range 1..100000.
    state_batch_max_samples: 2000
    # true: also publish a rendered frame of the ball (sensor_msgs/Image mono8 on
    # /camera/image_raw) per camera sample, for the observer's image path
    # (observer_node track_frames). Frame size [px], scale [m/px], and the row of
    # the ball's centre at its rest height (rows grow downwards). Read-only.
    camera_frames: false
    camera_frame_rows: 512
    camera_frame_columns: 64
    camera_frame_metres_per_pixel: 0.0002
    camera_frame_zero_row: 360.0
    # The sim plugin's own parameters (terrain_jump.hardware.sim.SimRig.PARAMETERS;
    # the rest keep their defaults): the simulated amplifier and the rig's camera.
    sim:
      # [Hz] the drive's servo rate, the plant's step. Range 100..20000.
      servo_rate_hz: 3000
      # true: paced on the wall clock like the real rig; false: as fast as the
      # segments come (tests).
      realtime: true
      # [ms] segment duration the executor streams (any whole ms). Range 1..255.
      segment_ms: 2
      # [Hz] frame rate of the camera tracking the ball on /rod_track.
      camera_rate_hz: 1000
      # [px] std of the tracker's noise, before rounding to pixels (1e-4 m each).
      camera_noise_px: 0.5
      # [s] frames of the ball at rest before each jump's first frame (the camera's
      # pre-trigger buffer): the rest height the observer measures the apex from.
      camera_pretrigger_s: 0.1
      # seed of the noise generators.
      seed: 0
