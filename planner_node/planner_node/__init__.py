"""ROS 2 glue for the terrain_jump planner: the /plan_jump service node."""
