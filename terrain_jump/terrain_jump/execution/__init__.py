"""Execution (not written yet: the executor issue).

What goes here: the checks a plan passes before any motion, and the streamer
that samples a plan's command by time and keeps a hardware plugin's buffer
ahead of the motion. ROS-free; the ``executor_node`` package is its ROS face.
"""
