"""Recording benchmark: how much faster than a jump needs it does a bag take messages?

A jump's stream, serialized beforehand (the recorder never converts): actuator
batches at ``amplifier_rate_hz`` samples per second in ``batch_rate_hz`` batches,
camera batches at ``camera_rate_hz``, and, when ``with_frames``, one 512 x 64
mono8 frame per camera sample (the image path). ``bench_recording`` writes
``stream_s`` seconds of it as fast as ``JumpBagWriter`` takes it (flushing as in
a recording) and reports messages/s, MB/s and the headroom: the rate achieved
over the rate the stream needs (above 1: it keeps up, with that margin, on one
core). Wall-clock figures of this machine; compare ratios, not machines.

Measured here (2 shared cores, the bag on /tmp), 2 s of stream: with frames
1100 messages/s (33 MB/s) needed, about 23 000 messages/s (690 MB/s) written,
headroom about 20; without frames 100 messages/s needed, about 9 000 written.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from terrain_jump import topics
from terrain_jump.bags.messages import IMAGE_TYPE, image_cdr, rod_track_cdr, serialize, stamp
from terrain_jump.bags.writer import JumpBagWriter, TopicSpec, suite_topics
from terrain_jump.observation.tracker import render_ball_frame

IMAGE_TOPIC = "/camera/image_raw"


def _stream(stream_s: float, amplifier_rate_hz: float, camera_rate_hz: float,
            batch_rate_hz: float, with_frames: bool) -> list[tuple[str, int, bytes]]:
    n_batches = int(round(stream_s * batch_rate_hz))
    per_actuator = int(round(amplifier_rate_hz / batch_rate_hz))
    per_camera = int(round(camera_rate_hz / batch_rate_hz))
    rng = np.random.default_rng(0)
    frame = render_ball_frame((512, 64), [(200.0, 32.0, 6.0)], noise_sigma=2.0, rng=rng)
    frame_bytes = image_cdr(frame, 0)
    out: list[tuple[str, int, bytes]] = []
    for k in range(n_batches):
        t_ns = int(k * 1e9 / batch_rate_hz)
        t = rng.random(per_actuator)
        out.append((topics.ACTUATOR_STATE_TOPIC, t_ns, serialize(topics.ACTUATOR_STATE_TYPE, {
            "stamp": stamp(t_ns), "plan_id": "bench", "time": t, "z_d": t,
            "actuator_position": t, "actuator_velocity": t, "motor_current": t})))
        tc = rng.random(per_camera)
        out.append((topics.ROD_TRACK_TOPIC, t_ns, rod_track_cdr("bench", t_ns, tc, tc)))
        if with_frames:
            out.extend((IMAGE_TOPIC, t_ns + j, frame_bytes) for j in range(per_camera))
    return out


def bench_recording(stream_s: float = 2.0, *, amplifier_rate_hz: float = 3000.0,
                    camera_rate_hz: float = 1000.0, batch_rate_hz: float = 50.0,
                    with_frames: bool = True, directory: Path | None = None
                    ) -> dict[str, float]:
    """Write ``stream_s`` seconds of a jump's stream into a fresh bag (see the module)."""
    messages = _stream(stream_s, amplifier_rate_hz, camera_rate_hz, batch_rate_hz,
                       with_frames)
    extra = [TopicSpec(IMAGE_TOPIC, IMAGE_TYPE, topics.STREAM_QOS)] if with_frames else []
    payload = sum(len(data) for _, _, data in messages)
    with tempfile.TemporaryDirectory(dir=directory) as tmp:
        writer = JumpBagWriter(Path(tmp) / "bench", suite_topics(extra))
        start = time.perf_counter()
        with writer:
            for topic, t_ns, data in messages:
                writer.write(topic, data, t_ns)
        elapsed = time.perf_counter() - start
        written = writer.messages_written
    needed_per_s = len(messages) / stream_s
    achieved_per_s = written / elapsed
    return {"messages": float(written), "stream_s": stream_s,
            "needed_messages_per_s": needed_per_s, "messages_per_s": achieved_per_s,
            "megabytes_per_s": payload / elapsed / 1e6,
            "needed_megabytes_per_s": payload / stream_s / 1e6,
            "headroom": achieved_per_s / needed_per_s}
