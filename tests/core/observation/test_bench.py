"""The tracker benchmark's two implementations agree (speed is printed, never asserted)."""

from __future__ import annotations

import math

from terrain_jump.observation.bench import bench_trackers


def test_numpy_and_opencv_trackers_find_the_same_centres() -> None:
    out = bench_trackers(n_frames=60)
    assert out["numpy_tracked"] == out["opencv_tracked"] == 60
    assert out["max_centre_difference_px"] < 0.05
    assert math.isfinite(out["numpy_frames_per_s"]) and out["opencv_frames_per_s"] > 0
