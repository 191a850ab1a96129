"""The recording and tracker benchmarks run and count what they did (no timing asserted)."""

from __future__ import annotations

from pathlib import Path

from terrain_jump.bags.bench import bench_recording


def test_the_recording_bench_writes_the_whole_stream(tmp_path: Path) -> None:
    result = bench_recording(0.2, with_frames=True, directory=tmp_path)
    # 10 batches of actuator + camera, 200 frames at 1000 Hz
    assert result["messages"] == 10 * 2 + 200
    assert result["needed_messages_per_s"] == 1100.0
    assert result["headroom"] > 0.0
    assert list(tmp_path.iterdir()) == []  # the bag was temporary
