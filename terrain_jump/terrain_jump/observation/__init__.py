"""Observation (not written yet: the observer issue).

What goes here: the ball tracker (camera frames -> rod height) and apex
detection (a ballistic fit over the top of a tracked flight). ROS-free; the
``observer_node`` package is its ROS face.
"""
