"""ROS 2 node that turns the camera's /rod_track into /apex observations and
records each jump into an MCAP bag. Skeleton: the node arrives with the
observation issue.
"""
