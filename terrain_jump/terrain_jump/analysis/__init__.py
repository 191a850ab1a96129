"""Analysis of recorded jumps (ROS-free).

Exports:

* ``frames``: ``apex_from_frames(bag, image_topic, metres_per_pixel=..., zero_height_row=...)``
  -> ``FrameReport``: the white-ball tracker and the apex fit over a bag of camera
  frames only (recorded here or elsewhere);
* ``jump_report``: ``report_jump_bag(bag)`` -> ``JumpReport``: a suite jump bag's apex
  re-detected from ``/rod_track`` beside the recorded ``/apex`` and the plan.

Still to come (experiments issue): campaigns of many jumps, calibration of
terrain and drive parameters from bags, the report's figure.
"""
