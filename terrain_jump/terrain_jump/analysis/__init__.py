"""Analysis (not written yet: the observer and experiments issues).

What goes here: reports of recorded jumps (target vs achieved apex), campaigns
of many jumps, and calibration of terrain and drive parameters from bags.
"""
