"""ROS 2 node serving the /execute_jump action: streams a plan's z_d(t) through a
hardware plugin and publishes /actuator_state. Skeleton: the node arrives with
the execution issue.
"""
