"""The apex of a jump from a bag of camera frames only (recorded here or elsewhere).

Every ``sensor_msgs/Image`` on the topic goes through the white-ball tracker
(``observation.tracker``), the heights through the apex fit
(``observation.apex``). Frames are timed by their header stamps (camera time;
the bag's log times when every stamp is zero). Frames are skipped and counted,
never fatal: no ball or several blobs, a wrong encoding or a size other than
the first frame's, a stamp not after the previous frame's (out of order) or
later than the bag's last log time by more than a second (in the future).
"""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from terrain_jump.bags.errors import MissingTopicError
from terrain_jump.bags.reader import bag_info, read_messages
from terrain_jump.observation.apex import ApexObservation, detect_apex
from terrain_jump.observation.tracker import ENCODINGS, BallTracker

IMAGE_TYPES = ("sensor_msgs/msg/Image",)
FUTURE_TOLERANCE_NS = 1_000_000_000


@dataclass(frozen=True)
class FrameReport:
    """The apex found in a frame bag, and what happened to its frames."""

    bag: Path
    image_topic: str
    apex: ApexObservation
    frames_total: int
    frames_used: int  # frames with a ball position that went into the track
    frames_rejected: int  # every other frame
    rejected_by_reason: dict[str, int] = field(default_factory=dict)
    time_base: str = "header.stamp"
    first_frame_time_s: float = 0.0  # on the time base, from which apex_time_s counts

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready (the keys ``terrain-jump report --json`` promises first)."""
        return {
            "apex_height_m": self.apex.apex_height_m,
            "apex_time_s": self.apex.apex_time_s,
            "frames_used": self.frames_used,
            "frames_rejected": self.frames_rejected,
            "frames_total": self.frames_total,
            "rejected_by_reason": self.rejected_by_reason,
            "fit_rms_residual_m": self.apex.fit_rms_residual_m,
            "fit_samples_used": self.apex.samples_used,
            "fit_samples_rejected": self.apex.samples_rejected,
            "rest_height_m": self.apex.rest_height_m,
            "motion_start_time_s": self.apex.motion_start_time_s,
            "bag": str(self.bag), "image_topic": self.image_topic, "time_base": self.time_base,
            "apex_time_is_since": "the first frame",
        }


def apex_from_frames(bag: str | os.PathLike[str], image_topic: str, *,
                     metres_per_pixel: float, zero_height_row: float,
                     threshold: int = 128, min_blob_area_px: int = 4) -> FrameReport:
    """Track the ball in every frame of ``image_topic`` and fit the apex (see the module).

    Heights are ``(zero_height_row - row) * metres_per_pixel``; the apex is reported
    above the rest height seen before motion, its time since the first frame.
    """
    path = Path(bag)
    info = bag_info(path)
    topic = next((t for t in info.topics if t.name == image_topic), None)
    if topic is None:
        raise MissingTopicError(f"{path} has no topic {image_topic} (it has: "
                                f"{', '.join(t.name for t in info.topics) or 'none'})")
    if topic.msgtype not in IMAGE_TYPES:
        raise MissingTopicError(f"{image_topic} in {path} carries {topic.msgtype}, not "
                                f"{' or '.join(IMAGE_TYPES)}")
    end_ns = info.start_time_ns + info.duration_ns
    tracker = BallTracker(metres_per_pixel=metres_per_pixel, zero_height_row=zero_height_row,
                          threshold=threshold, min_blob_area_px=min_blob_area_px)
    skipped: Counter[str] = Counter()
    stamps: list[int] = []
    log_times: list[int] = []
    heights: list[float] = []
    total = 0
    for item in read_messages(path, [image_topic]):
        total += 1
        msg = item.message
        if tracker.expected_shape is None and str(msg.encoding) in ENCODINGS:
            tracker.expected_shape = (int(msg.height), int(msg.width))  # the first usable
        found = tracker.track_image(int(msg.height), int(msg.width), str(msg.encoding),
                                    int(msg.step), bytes(msg.data))
        if found is None:
            continue
        stamps.append(int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec))
        log_times.append(item.log_time_ns)
        heights.append(found.height_m)
    use_stamps = any(stamps)
    times = stamps if use_stamps else log_times
    keep: list[int] = []
    for i, t_ns in enumerate(times):
        if use_stamps and t_ns > end_ns + FUTURE_TOLERANCE_NS:
            skipped["in_the_future"] += 1
        elif keep and t_ns <= times[keep[-1]]:
            skipped["out_of_order"] += 1
        else:
            keep.append(i)
    if not keep:
        detect_apex([], [])  # raises the observation error for an empty track
    t0 = times[keep[0]]
    t_s = (np.array([times[i] for i in keep], dtype=np.int64) - t0) / 1e9
    h_m = np.array([heights[i] for i in keep])
    apex = detect_apex(t_s, h_m)
    reasons = dict(tracker.rejected) | dict(skipped)
    rejected = tracker.frames_rejected + sum(skipped.values())
    return FrameReport(path, image_topic, apex, total, total - rejected, rejected,
                       dict(sorted(reasons.items())),
                       "header.stamp" if use_stamps else "log time", t0 / 1e9)
