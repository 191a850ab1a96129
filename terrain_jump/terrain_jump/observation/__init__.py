"""Observation: what the camera saw of a jump (ROS-free; ``observer_node`` is its ROS face).

Exports:

* ``apex``: ``detect_apex(time_s, height_m)`` -> ``ApexObservation`` (rest height
  before motion, flight, a robust ballistic fit over the top), ``ObservationError``;
* ``tracker``: the white-ball tracker for mono8 / rgb8 frames (``BallTracker``),
  the frame renderers with a known centre (``render_ball_frame``, the faster
  ``BallFrameRenderer`` for a camera's rate), ``TrackerError``;
* ``synthetic``: ballistic tracks with a known apex (``SyntheticJump``).
"""

from terrain_jump.observation.apex import (
    STANDARD_GRAVITY_M_PER_S2,
    ApexObservation,
    ObservationError,
    detect_apex,
)
from terrain_jump.observation.tracker import (
    BallFrameRenderer,
    BallPosition,
    BallTracker,
    FrameFormatError,
    Rejection,
    TrackerError,
    frame_from_image,
    render_ball_frame,
)

__all__ = [
    "STANDARD_GRAVITY_M_PER_S2", "ApexObservation", "BallFrameRenderer", "BallPosition",
    "BallTracker",
    "FrameFormatError", "ObservationError", "Rejection", "TrackerError", "detect_apex",
    "frame_from_image", "render_ball_frame",
]
