# Parameters of the planner node (planner_node/planner_node/planner_node.py).
# ROS 2 parameter file: `ros2 run planner_node planner_node --ros-args
# --params-file params/planner_node.yaml`; `terrain-jump launch` passes it.
# Every value here is checked by the node at start-up (types and ranges; so is
# every override given to `terrain-jump launch --params`): a bad value stops the
# node with a message naming the parameter. The node also refuses to start when
# robot.yaml or a terrain file is unusable, or cache_dir cannot be written.
planner_node:
  ros__parameters:
    # Directory holding robot.yaml and terrains/*.yaml. "" = this
    # repository's params/ (terrain_jump.params.default_params_dir()). Read-only.
    params_dir: ""
    # Terrain profile used when a request leaves `terrain` empty
    # (a file name in <params_dir>/terrains/ without .yaml).
    default_terrain: poppy_seeds
    # [-] collocation nodes per phase when a request leaves nodes_per_phase 0
    # (the paper uses 31). Range 5..201.
    default_nodes_per_phase: 31
    # [s] IPOPT wall-clock limit per solve when a request leaves time_limit 0.
    # Range 0.01..60.
    default_time_limit_s: 2.0
    # [s] highest time_limit a request may ask for; a request above is refused
    # (the planner solves one request at a time: one client must not hold it).
    # The limit bounds IPOPT's solves; building the NLP for a node count the
    # first time (up to a minute at 201 nodes) and the verification come on top,
    # and an answer that took longer than its limit says so. Range 0.01..3600.
    max_time_limit_s: 60.0
    # Solution cache for warm starts. "" = ~/.cache/terrain_jump. Read-only.
    cache_dir: ""
    # true: fill the solution cache in a background thread at start-up (the
    # reachable range of every terrain, then a solution every 5 mm; minutes the
    # first time, kept in cache_dir). Requests are served between its solves.
    # Read-only.
    prefill_cache: true
    # [s] how long start-up looks for another /plan_jump server on this ROS
    # domain before serving; one that answers makes this node refuse to start
    # (two planners would share the requests). DDS discovery on a loaded machine
    # or network may take seconds. Range 0.1..60. Read-only.
    discovery_wait_s: 3.0
