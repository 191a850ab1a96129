"""The white-ball tracker on rendered frames whose ball centre is known (the renderer's
input), and its refusals."""

from __future__ import annotations

import numpy as np
import pytest

from terrain_jump.observation.tracker import (
    BallTracker,
    FrameFormatError,
    Rejection,
    TrackerError,
    bench_tracker,
    frame_from_image,
    render_ball_frame,
)

SHAPE = (512, 64)


def tracker(**kw: object) -> BallTracker:
    return BallTracker(metres_per_pixel=0.5e-3, zero_height_row=480.0, **kw)  # type: ignore


@pytest.mark.parametrize("seed", range(10))
def test_the_centre_is_found_to_a_twentieth_of_a_pixel(seed: int) -> None:
    rng = np.random.default_rng(seed)
    tr = tracker()
    for _ in range(20):
        row, col = rng.uniform(20, 490), rng.uniform(12, 52)
        radius = rng.uniform(3.0, 8.0)
        frame = render_ball_frame(SHAPE, [(row, col, radius)], noise_sigma=3.0, rng=rng)
        found = tr.track(frame)
        assert found is not None
        assert abs(found.row_px - row) < 0.05 and abs(found.col_px - col) < 0.05
        assert found.height_m == pytest.approx((480.0 - found.row_px) * 0.5e-3)
        # the area over the threshold is the disc's, within its rim
        assert abs(found.area_px - np.pi * radius**2) < 2 * np.pi * radius + 4
    assert tr.frames_seen == 20 and tr.frames_rejected == 0


def test_a_ball_cut_by_the_frame_edge_is_still_one_blob() -> None:
    found = tracker().track(render_ball_frame(SHAPE, [(3.0, 30.0, 6.0)]))
    assert found is not None and found.row_px > 3.0  # what is visible lies mostly below row 3


def test_empty_and_several_blob_frames_are_rejected_and_counted() -> None:
    tr = tracker()
    empty = render_ball_frame(SHAPE, [], noise_sigma=3.0, rng=np.random.default_rng(0))
    two = render_ball_frame(SHAPE, [(100, 20, 5), (300, 40, 5)])
    speck = render_ball_frame(SHAPE, [(200, 30, 6)])
    speck[50, 10] = 255  # a single hot pixel is not a second ball
    assert tr.track(empty) is None
    assert tr.track(two) is None
    assert tr.track(two) is None
    assert tr.track(speck) is not None
    assert tr.frames_seen == 4 and tr.frames_rejected == 3
    assert tr.rejected == {Rejection.NO_BALL.value: 1, Rejection.SEVERAL_BLOBS.value: 2}


def test_rgb8_and_padded_rows_decode_to_the_same_frame() -> None:
    frame = render_ball_frame(SHAPE, [(123.4, 31.2, 6.0)])
    rgb = render_ball_frame(SHAPE, [(123.4, 31.2, 6.0)], encoding="rgb8")
    assert rgb.shape == (*SHAPE, 3)
    assert np.array_equal(frame_from_image(512, 64, "rgb8", 192, rgb.tobytes()), frame)
    padded = np.zeros((512, 80), dtype=np.uint8)
    padded[:, :64] = frame
    assert np.array_equal(frame_from_image(512, 64, "mono8", 80, padded.tobytes()), frame)
    tr = tracker(expected_shape=SHAPE)
    found = tr.track_image(512, 64, "rgb8", 192, rgb.tobytes())
    assert found is not None and abs(found.row_px - 123.4) < 0.05


@pytest.mark.parametrize("args, message", [
    ((512, 64, "bgr8", 192, b"\0" * 512 * 192), "encoding 'bgr8' is not supported"),
    ((512, 64, "mono16", 128, b"\0" * 512 * 128), "not supported"),
    ((512, 64, "mono8", 32, b"\0" * 512 * 64), "step 32 < width 64"),
    ((512, 64, "mono8", 64, b"\0" * 1000), "1000 bytes"),
    ((0, 64, "mono8", 64, b""), "empty"),
    ((256, 64, "mono8", 64, b"\0" * 256 * 64), "expects 512 x 64"),
])
def test_wrong_encoding_or_size_is_a_clear_error(args: tuple, message: str) -> None:
    with pytest.raises(FrameFormatError, match=message):
        frame_from_image(*args, expected_shape=SHAPE)
    tr = tracker(expected_shape=SHAPE)
    assert tr.track_image(*args) is None  # skipped and counted, never raising
    assert tr.rejected == {Rejection.BAD_FORMAT.value: 1} and message in tr.last_format_problem


def test_arrays_of_the_wrong_kind_and_bad_settings_are_refused() -> None:
    with pytest.raises(FrameFormatError, match="2-D uint8"):
        tracker().track(np.zeros(SHAPE, dtype=np.float32))
    with pytest.raises(FrameFormatError, match="expects 512 x 64"):
        tracker(expected_shape=SHAPE).track(np.zeros((64, 512), dtype=np.uint8))
    with pytest.raises(TrackerError, match="metres_per_pixel"):
        BallTracker(metres_per_pixel=0.0, zero_height_row=1.0)
    with pytest.raises(TrackerError, match="threshold"):
        BallTracker(metres_per_pixel=1e-3, zero_height_row=1.0, threshold=300)


def test_the_bench_tracks_every_frame() -> None:
    result = bench_tracker(n_frames=200)
    assert result["tracked"] == 200 and result["frames_per_s"] > 0.0
