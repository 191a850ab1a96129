"""The white-ball tracker: camera frames (mono8 / rgb8) -> the ball's height.

Per frame: threshold, the connected blobs of the bright pixels (8-connected,
specks under ``min_blob_area_px`` ignored), exactly one blob or the frame is
rejected (``no_ball`` / ``several_blobs``, counted), then the sub-pixel centre
as the intensity-weighted centroid over the blob's bounding box grown by two
pixels (the anti-aliased rim below the threshold counts too), weights = grey
level minus the local background (the median of the box's border). Pixel
(r, c) covers [r - 1/2, r + 1/2] x [c - 1/2, c + 1/2]: its centre is (r, c).
Height: ``(zero_height_row - row) * metres_per_pixel`` (rows grow downwards).

numpy + scipy.ndimage, not OpenCV: measured against an OpenCV implementation
of the same steps (``observation.bench``, ``terrain-jump bench observe``) it is
about twice as fast on 64 x 512 frames, because the work per frame is one
comparison over the frame and a labelling of the small crop that holds the
bright pixels (OpenCV labels the whole frame): 0.1 to 0.3 ms per frame.
``bench_tracker()`` measures it on rendered frames (ball of radius 6 px, noise
2 grey levels), one core of this 2-core machine shared with other jobs:
512 x 64 mono8 (512 rows, the vertical axis of the jump; 64 columns) 8 000 to
8 500 frames/s when the machine was quiet, 3 000 to 4 000 at a load average
of 6; 64 x 512 the same within that spread. Either way above the 1000
frames/s the camera delivers (3 to 8 times).
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from terrain_jump.errors import TerrainJumpError

ENCODINGS = ("mono8", "rgb8")
_EIGHT_CONNECTED = np.ones((3, 3), dtype=bool)
_MARGIN_PX = 2


class TrackerError(TerrainJumpError, ValueError):
    """A tracker set up with values it cannot use (calibration, threshold)."""


class FrameFormatError(TrackerError):
    """A frame of an encoding or size the tracker does not take."""


class Rejection(StrEnum):
    """Why a frame gave no ball position."""

    NO_BALL = "no_ball"
    SEVERAL_BLOBS = "several_blobs"
    BAD_FORMAT = "bad_format"  # counted by track_image, which skips such frames


@dataclass(frozen=True)
class BallPosition:
    """The ball in one frame."""

    row_px: float
    col_px: float
    area_px: int  # pixels over the threshold
    height_m: float  # (zero_height_row - row) * metres_per_pixel


def frame_from_image(height: int, width: int, encoding: str, step: int, data: bytes,
                     *, expected_shape: tuple[int, int] | None = None) -> NDArray[np.uint8]:
    """The grey-level frame (rows x columns, uint8) of a ``sensor_msgs/Image``'s fields.

    rgb8 becomes the mean of its channels (white is bright in all three).
    FrameFormatError for another encoding, a step or data too short, or a size
    other than ``expected_shape`` (rows, columns).
    """
    if encoding not in ENCODINGS:
        raise FrameFormatError(f"image encoding {encoding!r} is not supported (use "
                               f"{' or '.join(ENCODINGS)})")
    if height <= 0 or width <= 0:
        raise FrameFormatError(f"image of {height} x {width} pixels is empty")
    if expected_shape is not None and (height, width) != tuple(expected_shape):
        raise FrameFormatError(f"image of {height} rows x {width} columns, the tracker expects "
                               f"{expected_shape[0]} x {expected_shape[1]}")
    channels = 1 if encoding == "mono8" else 3
    if step < width * channels:
        raise FrameFormatError(f"image step {step} < width {width} x {channels} bytes")
    if len(data) < step * height:
        raise FrameFormatError(f"image data of {len(data)} bytes, {step} x {height} = "
                               f"{step * height} needed")
    rows = np.frombuffer(data, dtype=np.uint8, count=step * height).reshape(height, step)
    pixels = rows[:, : width * channels]
    if channels == 1:
        return pixels
    rgb = pixels.reshape(height, width, 3).astype(np.uint16)
    return (rgb.sum(axis=2) // 3).astype(np.uint8)


class BallTracker:
    """Finds the one bright ball in each frame (see the module); counts rejections."""

    def __init__(self, *, metres_per_pixel: float, zero_height_row: float,
                 threshold: int = 128, min_blob_area_px: int = 4,
                 expected_shape: tuple[int, int] | None = None) -> None:
        if not (np.isfinite(metres_per_pixel) and metres_per_pixel > 0.0):
            raise TrackerError(f"metres_per_pixel must be finite and > 0, got "
                               f"{metres_per_pixel}")
        if not np.isfinite(zero_height_row):
            raise TrackerError(f"zero_height_row must be finite, got {zero_height_row}")
        if not 0 < threshold < 255:
            raise TrackerError(f"threshold must be in 1..254, got {threshold}")
        if min_blob_area_px < 1:
            raise TrackerError(f"min_blob_area_px must be >= 1, got {min_blob_area_px}")
        self.metres_per_pixel = float(metres_per_pixel)
        self.zero_height_row = float(zero_height_row)
        self.threshold = int(threshold)
        self.min_blob_area_px = int(min_blob_area_px)
        self.expected_shape = expected_shape
        #: Frames seen, and the rejected ones by reason (Rejection values).
        self.frames_seen = 0
        self.rejected: Counter[str] = Counter()

    @property
    def frames_rejected(self) -> int:
        """All rejected frames."""
        return sum(self.rejected.values())

    def locate(self, frame: NDArray[np.uint8]) -> BallPosition | Rejection:
        """The ball in a grey-level frame, or why there is none (not counted)."""
        if frame.ndim != 2 or frame.dtype != np.uint8:
            raise FrameFormatError(f"a frame is a 2-D uint8 array, got {frame.ndim}-D "
                                   f"{frame.dtype}")
        if self.expected_shape is not None and frame.shape != tuple(self.expected_shape):
            raise FrameFormatError(f"frame of {frame.shape[0]} x {frame.shape[1]} pixels, the "
                                   f"tracker expects {self.expected_shape[0]} x "
                                   f"{self.expected_shape[1]}")
        mask = frame > self.threshold
        rows = np.flatnonzero(mask.any(axis=1))
        if rows.size == 0:
            return Rejection.NO_BALL
        cols = np.flatnonzero(mask.any(axis=0))
        r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
        labels, count = ndimage.label(mask[r0:r1, c0:c1], structure=_EIGHT_CONNECTED)
        areas = np.bincount(labels.ravel(), minlength=count + 1)[1:]
        big = np.flatnonzero(areas >= self.min_blob_area_px)
        if big.size == 0:
            return Rejection.NO_BALL
        if big.size > 1:
            return Rejection.SEVERAL_BLOBS
        blob = labels == big[0] + 1
        br = np.flatnonzero(blob.any(axis=1))
        bc = np.flatnonzero(blob.any(axis=0))
        top = max(r0 + br[0] - _MARGIN_PX, 0)
        bottom = min(r0 + br[-1] + 1 + _MARGIN_PX, frame.shape[0])
        left = max(c0 + bc[0] - _MARGIN_PX, 0)
        right = min(c0 + bc[-1] + 1 + _MARGIN_PX, frame.shape[1])
        box = frame[top:bottom, left:right].astype(np.float64)
        border = np.concatenate([box[0], box[-1], box[1:-1, 0], box[1:-1, -1]])
        weights = np.clip(box - np.median(border), 0.0, None)
        total = float(weights.sum())
        row = top + float(weights.sum(axis=1) @ np.arange(box.shape[0])) / total
        col = left + float(weights.sum(axis=0) @ np.arange(box.shape[1])) / total
        return BallPosition(float(row), float(col), int(areas[big[0]]),
                            float((self.zero_height_row - row) * self.metres_per_pixel))

    def track(self, frame: NDArray[np.uint8]) -> BallPosition | None:
        """The ball in a frame, or None with the frame counted as rejected."""
        self.frames_seen += 1
        found = self.locate(frame)
        if isinstance(found, Rejection):
            self.rejected[found.value] += 1
            return None
        return found

    def track_image(self, height: int, width: int, encoding: str, step: int,
                    data: bytes) -> BallPosition | None:
        """``track`` on a ``sensor_msgs/Image``'s fields; a frame of the wrong encoding or
        size is skipped and counted as ``bad_format`` (``last_format_problem`` says why)."""
        try:
            frame = frame_from_image(height, width, encoding, step, data,
                                     expected_shape=self.expected_shape)
        except FrameFormatError as exc:
            self.frames_seen += 1
            self.rejected[Rejection.BAD_FORMAT.value] += 1
            self.last_format_problem = str(exc)
            return None
        return self.track(frame)

    last_format_problem: str = ""


def render_ball_frame(shape: tuple[int, int], balls: list[tuple[float, float, float]], *,
                      ball_level: int = 240, background_level: int = 20,
                      noise_sigma: float = 0.0, supersample: int = 8,
                      rng: np.random.Generator | None = None,
                      encoding: str = "mono8") -> NDArray[np.uint8]:
    """A synthetic camera frame: discs ``(centre_row, centre_col, radius_px)`` on a dark
    background, anti-aliased by ``supersample`` x ``supersample`` sampling of each pixel
    (the pixel convention of the module), with Gaussian noise of ``noise_sigma`` grey
    levels. mono8: rows x columns; rgb8: rows x columns x 3 (grey)."""
    if encoding not in ENCODINGS:
        raise FrameFormatError(f"cannot render encoding {encoding!r}")
    rows, cols = shape
    cover = np.zeros(shape)
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    for cr, cc, radius in balls:
        r0, r1 = max(int(np.floor(cr - radius)) - 1, 0), min(int(np.ceil(cr + radius)) + 2, rows)
        c0, c1 = max(int(np.floor(cc - radius)) - 1, 0), min(int(np.ceil(cc + radius)) + 2, cols)
        if r0 >= r1 or c0 >= c1:
            continue  # outside the frame
        pr = (np.arange(r0, r1)[:, None] + offsets[None, :]).reshape(-1)
        pc = (np.arange(c0, c1)[:, None] + offsets[None, :]).reshape(-1)
        inside = ((pr[:, None] - cr) ** 2 + (pc[None, :] - cc) ** 2) <= radius**2
        coverage = inside.reshape(r1 - r0, supersample, c1 - c0, supersample).mean(axis=(1, 3))
        np.maximum(cover[r0:r1, c0:c1], coverage, out=cover[r0:r1, c0:c1])
    level = background_level + (ball_level - background_level) * cover
    if noise_sigma > 0.0:
        level += (rng or np.random.default_rng()).normal(0.0, noise_sigma, shape)
    frame = np.clip(np.rint(level), 0, 255).astype(np.uint8)
    return np.repeat(frame[:, :, None], 3, axis=2) if encoding == "rgb8" else frame


class BallFrameRenderer:
    """Frames of one ball, fast enough for a camera's rate (the sim rig's frames).

    The same picture as :func:`render_ball_frame` (anti-aliased disc, the module's
    pixel convention) on one of ``noise_frames`` noisy backgrounds drawn once (the
    noise of a whole frame costs more than the rest of the frame), with only the
    ball's patch computed per frame: about 20 times faster at 512 x 64.
    """

    def __init__(self, shape: tuple[int, int], radius_px: float, *, ball_level: int = 240,
                 background_level: int = 20, noise_sigma: float = 2.0, supersample: int = 4,
                 noise_frames: int = 8, seed: int = 0) -> None:
        if not (shape[0] > 0 and shape[1] > 0 and radius_px > 0.0 and supersample >= 1):
            raise TrackerError(f"cannot render {shape} frames of a ball of radius {radius_px}")
        rng = np.random.default_rng(seed)
        self.shape = (int(shape[0]), int(shape[1]))
        self.radius_px = float(radius_px)
        self._ball, self._bg, self._ss = float(ball_level), float(background_level), supersample
        self._backgrounds = [np.clip(np.rint(background_level + rng.normal(
            0.0, noise_sigma, self.shape)), 0, 255).astype(np.uint8)
            for _ in range(max(noise_frames, 1))]
        self._count = 0

    def render(self, centre_row: float, centre_col: float) -> NDArray[np.uint8]:
        """One mono8 frame (rows x columns) with the ball's centre at (row, col)."""
        frame = self._backgrounds[self._count % len(self._backgrounds)].copy()
        self._count += 1
        rows, cols = self.shape
        radius, ss = self.radius_px, self._ss
        r0 = max(int(np.floor(centre_row - radius)) - 1, 0)
        r1 = min(int(np.ceil(centre_row + radius)) + 2, rows)
        c0 = max(int(np.floor(centre_col - radius)) - 1, 0)
        c1 = min(int(np.ceil(centre_col + radius)) + 2, cols)
        if r0 >= r1 or c0 >= c1:
            return frame  # the ball is out of the picture
        offsets = (np.arange(ss) + 0.5) / ss - 0.5
        pr = (np.arange(r0, r1)[:, None] + offsets[None, :]).reshape(-1)
        pc = (np.arange(c0, c1)[:, None] + offsets[None, :]).reshape(-1)
        inside = ((pr[:, None] - centre_row) ** 2 + (pc[None, :] - centre_col) ** 2) <= radius**2
        cover = inside.reshape(r1 - r0, ss, c1 - c0, ss).mean(axis=(1, 3))
        level = np.rint(self._bg + (self._ball - self._bg) * cover)
        patch = frame[r0:r1, c0:c1]
        np.maximum(patch, level.astype(np.uint8), out=patch)
        return frame


def bench_tracker(n_frames: int = 2000, shape: tuple[int, int] = (512, 64),
                  radius_px: float = 6.0, seed: int = 0) -> dict[str, float]:
    """Frames per second of ``BallTracker.track`` on rendered frames (one core; the
    frames are rendered beforehand and not timed). Also returns the count tracked."""
    rng = np.random.default_rng(seed)
    n_distinct = min(n_frames, 100)
    frames = [render_ball_frame(shape, [(float(rng.uniform(20, shape[0] - 20)),
                                         float(rng.uniform(10, shape[1] - 10)), radius_px)],
                                noise_sigma=2.0, rng=rng) for _ in range(n_distinct)]
    tracker = BallTracker(metres_per_pixel=1e-3, zero_height_row=shape[0] - 1.0)
    start = time.perf_counter()
    found = sum(tracker.track(frames[i % n_distinct]) is not None for i in range(n_frames))
    elapsed = time.perf_counter() - start
    return {"frames": float(n_frames), "tracked": float(found),
            "frames_per_s": n_frames / elapsed, "rows": float(shape[0]),
            "columns": float(shape[1])}
