"""Tracker benchmark: the built-in numpy tracker against an OpenCV one, on one core.

Both get the same rendered frames (``render_ball_frame``: a ball of radius 6 px
with 2 grey levels of noise, 64 rows x 512 columns mono8 by default) and do the
same work: threshold, 8-connected blobs with specks under ``min_blob_area_px``
ignored, exactly one blob, its centre. ``OpenCvTracker`` is cv2.threshold +
cv2.connectedComponentsWithStats over the whole frame + cv2.moments of the blob's
grey levels over its box; ``BallTracker`` (numpy + scipy.ndimage) labels only the
crop that holds the bright pixels.

Measured on this 2-core machine shared with other jobs (``terrain-jump bench
observe``, 2000 frames of 64 x 512 mono8, one process, OpenCV 5.1 limited to one
thread), three runs at different loads: numpy + scipy 5 500, 5 900 and 11 500
frames/s, OpenCV 2 800, 2 300 and 4 900 frames/s, the two centres within
0.002 px of each other. The numpy
tracker is the faster (OpenCV labels and measures the whole 32 768-pixel frame
on every call; the numpy one only the crop around the bright pixels), so the
observer uses it; both are above the camera's 1000 frames/s (5x and 2x).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrain_jump.observation.tracker import BallTracker, render_ball_frame

_MARGIN_PX = 2


class OpenCvTracker:
    """The same white-ball tracking with OpenCV (the comparison; see the module)."""

    def __init__(self, *, threshold: int = 128, min_blob_area_px: int = 4) -> None:
        import cv2  # only the benchmark needs OpenCV

        self._cv2: Any = cv2
        self.threshold = threshold
        self.min_blob_area_px = min_blob_area_px

    def locate(self, frame: NDArray[np.uint8]) -> tuple[float, float] | None:
        """(row, col) of the one ball, or None (no ball, several blobs)."""
        cv2 = self._cv2
        _, mask = cv2.threshold(frame, self.threshold, 255, cv2.THRESH_BINARY)
        count, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        big = [i for i in range(1, count) if stats[i, cv2.CC_STAT_AREA] >= self.min_blob_area_px]
        if len(big) != 1:
            return None
        x, y, w, h = (int(v) for v in stats[big[0], :4])
        top, left = max(y - _MARGIN_PX, 0), max(x - _MARGIN_PX, 0)
        box = frame[top:min(y + h + _MARGIN_PX, frame.shape[0]),
                    left:min(x + w + _MARGIN_PX, frame.shape[1])]
        border = np.concatenate([box[0], box[-1], box[1:-1, 0], box[1:-1, -1]])
        weights = cv2.subtract(box, np.full_like(box, int(np.median(border))))
        m = cv2.moments(weights)
        if m["m00"] <= 0.0:
            return None
        return top + m["m01"] / m["m00"], left + m["m10"] / m["m00"]


def bench_trackers(n_frames: int = 2000, shape: tuple[int, int] = (64, 512),
                   radius_px: float = 6.0, seed: int = 0) -> dict[str, float]:
    """Frames per second of both trackers on the same frames (rendered beforehand, not
    timed), their tracked counts and the largest disagreement of their centres [px]."""
    import cv2

    cv2.setNumThreads(1)  # one core, as the observer's callback has
    rng = np.random.default_rng(seed)
    n_distinct = min(n_frames, 100)
    centres = [(float(rng.uniform(10, shape[0] - 10)), float(rng.uniform(10, shape[1] - 10)))
               for _ in range(n_distinct)]
    frames = [render_ball_frame(shape, [(r, c, radius_px)], noise_sigma=2.0, rng=rng)
              for r, c in centres]
    numpy_tracker = BallTracker(metres_per_pixel=1e-4, zero_height_row=shape[0] - 1.0)
    cv_tracker = OpenCvTracker()
    out: dict[str, float] = {"frames": float(n_frames), "rows": float(shape[0]),
                             "columns": float(shape[1])}
    start = time.perf_counter()
    found = [numpy_tracker.track(frames[i % n_distinct]) for i in range(n_frames)]
    out["numpy_frames_per_s"] = n_frames / (time.perf_counter() - start)
    start = time.perf_counter()
    found_cv = [cv_tracker.locate(frames[i % n_distinct]) for i in range(n_frames)]
    out["opencv_frames_per_s"] = n_frames / (time.perf_counter() - start)
    out["numpy_tracked"] = float(sum(f is not None for f in found))
    out["opencv_tracked"] = float(sum(f is not None for f in found_cv))
    gaps = [max(abs(a.row_px - b[0]), abs(a.col_px - b[1]))
            for a, b in zip(found, found_cv, strict=True) if a is not None and b is not None]
    out["max_centre_difference_px"] = float(max(gaps)) if gaps else float("nan")
    return out
