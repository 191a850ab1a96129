"""Bags (not written yet: the observer issue).

What goes here: the rosbag2 (MCAP) layout of a recorded jump, its writer,
reader, repair of a bag cut short, and replay. Written with ``rosbags``.
"""
