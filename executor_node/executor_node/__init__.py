"""ROS 2 node serving the /execute_jump action (terrain_msgs/action/ExecuteJump):
checks a plan and streams its z_d(t) through a hardware plugin, publishing
/actuator_state and, from a plugin that is a camera, /rod_track. See
executor_node.executor_node.
"""
