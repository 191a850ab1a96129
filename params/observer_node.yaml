# Parameters of the observer node (observer_node/observer_node/observer_node.py).
# ROS 2 parameter file: `ros2 run observer_node observer_node --ros-args
# --params-file params/observer_node.yaml`; `terrain-jump launch` passes it.
# Every value is checked at start-up (types and ranges); an unknown key stops
# the node with a message naming it. The table: terrain_jump.ros.parameters.
# OBSERVER_PARAMETERS.
observer_node:
  ros__parameters:
    # Where the jump bags go: one rosbag2 bag (MCAP storage) per jump, named
    # <UTC time>_<plan id>_<terrain>_<target>mm. "" = ~/terrain_jump_bags. Read-only.
    bag_dir: ""
    # false: observe only (the apex on /apex), no bags. Read-only.
    record: true
    # [s] messages kept from before each jump's start and written at the head of
    # its bag: the rest height before motion, the latched plan. Range 0..30. Read-only.
    preroll_s: 0.5
    # [s] the bag's chunk is flushed this often: an observer killed outright loses
    # at most that much (`terrain-jump bag repair BAG`). Range 0.01..10. Read-only.
    flush_interval_s: 0.1
    # [s] after the goal's end the bag stays open this long for batches still in
    # flight. Range 0..10.
    end_linger_s: 0.5
    # [s] a bag whose goal end was never seen is closed after this long without a
    # message of its plan. Range 0.1..600.
    idle_timeout_s: 3.0
    # [-] part of the rise below the peak the ballistic apex fit uses. The rod on
    # its actuator is ballistic only near the apex (the landing command retracts
    # it after the apex), so a short window. Range 0.001..1.
    apex_top_fraction: 0.05
    # true: fit the curvature of the top as well (the rod still moves relative to
    # the body near the apex); false: curvature fixed at standard gravity.
    apex_fit_gravity: true
    # true: run the built-in white-ball tracker on camera frames (image_topic),
    # record them, and find the apex from them instead of /rod_track. Read-only.
    track_frames: false
    # sensor_msgs/Image topic of the camera (mono8 or rgb8). Read-only.
    image_topic: /camera/image_raw
    # Frames path calibration: [m] per pixel at the ball, and the image row of the
    # ball's centre at zero height (rows grow downwards); grey-level threshold.
    metres_per_pixel: 0.0001
    zero_height_row: 360.0
    threshold: 128
