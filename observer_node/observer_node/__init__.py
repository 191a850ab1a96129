"""ROS 2 node that turns the camera's /rod_track (or frames) into /apex observations and
records each jump into a rosbag2 bag with MCAP storage (observer_node.observer_node).
"""
