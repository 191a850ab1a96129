"""The link budget: segment rates from bytes and baud, refusals naming the limit and by
how much, and the predicted fill against a hand count."""

from __future__ import annotations

import pytest

from terrain_jump.hardware.copley.link import (
    SerialLinkBudget,
    check_serial_link,
    predict_fill,
    shortest_segment_ms,
)
from terrain_jump.hardware.interface import SegmentSchedule


def budget(baud: int, *, segment_bytes: int = 31, pass_bytes: int = 0, depth: int = 32,
           max_batch: int = 1000) -> SerialLinkBudget:
    return SerialLinkBudget(baud, depth, segment_bytes, pass_bytes, max_batch)


def test_the_rate_is_the_bytes_per_second_over_the_bytes_per_segment() -> None:
    # 8N1: 10 bits a byte; 31 bytes a segment (the Copley note's figures: ~28-31/s at 9600).
    assert budget(9600).segments_per_s == pytest.approx(960 / 31)
    assert budget(115200).segments_per_s == pytest.approx(11520 / 31)


def test_1_ms_segments_at_9600_baud_are_refused_naming_the_rate_and_the_shortfall() -> None:
    schedule = SegmentSchedule(0.001, 1001, 1.0)
    check = check_serial_link(schedule, budget(9600))
    assert not check.ok
    assert check.required_segments_per_s == pytest.approx(1000)
    assert check.link_segments_per_s == pytest.approx(960 / 31)
    assert check.message.startswith("9600 baud carries 31 segments/s (31 bytes")
    assert "the plan needs 1000 (1 ms segments): 969 segments/s short" in check.message
    # 960/31 = 30.97/s: 33 ms (30.3/s) is the shortest whole-ms time the link carries.
    assert check.message.endswith("use segment_ms >= 33")
    assert check.utilisation == pytest.approx(1000 * 31 / 960)


def test_a_schedule_the_link_carries_keeps_the_buffer_ahead() -> None:
    check = check_serial_link(SegmentSchedule(0.005, 1001, 5.0), budget(115200, pass_bytes=60))
    assert check.ok, check.message
    assert check.predicted_min_fill is not None and check.predicted_min_fill > 0
    assert 0 < check.utilisation < 1


def test_polling_that_eats_the_margin_runs_the_buffer_dry_and_says_when() -> None:
    # 34 ms segments need 29.4/s of the 960/31 = 31.0/s that 9600 baud carries: without
    # polling the buffer keeps up; with 100 bytes of polling a pass it cannot.
    schedule = SegmentSchedule(0.034, 301, 10.2)
    assert check_serial_link(schedule, budget(9600, pass_bytes=0, max_batch=32)).ok
    check = check_serial_link(schedule, budget(9600, pass_bytes=100, max_batch=32))
    assert not check.ok
    assert check.message.startswith("at 9600 baud the 32-slot PVT buffer runs dry ")
    assert "100 bytes of polling per pass" in check.message
    assert check.predicted_min_fill is not None and check.predicted_min_fill < 0
    # The 32 pre-filled points cover the first 31 segments (1.05 s) at least.
    dry = predict_fill(budget(9600, pass_bytes=100, max_batch=32), 301, 0.034).dry_at_s
    assert dry is not None and 31 * 0.034 <= dry < 10.2


def test_the_prefill_is_one_write_and_a_small_one_runs_dry_sooner() -> None:
    small = predict_fill(budget(9600, pass_bytes=60, max_batch=2), 301, 0.034)
    full = predict_fill(budget(9600, pass_bytes=60, max_batch=32), 301, 0.034)
    assert small.dry_at_s is not None
    assert full.dry_at_s is None or full.dry_at_s > small.dry_at_s


def test_the_fill_of_a_hand_counted_case() -> None:
    # Depth 4, 5 points, no polling, each point takes 0.1 s on the wire, 1 s segments:
    # points 0-3 pre-filled; at t 1 the drive takes 0 and 1 (2 left), point 4 arrives at
    # 0.1 s; segment 2 starts at 1 s taking point 2 (points 3, 4 left: fill 2); segment 3
    # at 2 s (fill 1), segment 4 at 3 s (fill 0, nothing more to come).
    link = SerialLinkBudget(baud=100, buffer_depth=4, segment_bytes=1, pass_bytes=0,
                            max_batch=10)
    prediction = predict_fill(link, 5, 1.0)
    assert prediction.dry_at_s is None
    assert prediction.min_fill == 2  # while points were still to come (segment 1)


def test_with_light_polling_the_shortest_segment_is_the_rate_limit() -> None:
    # 11520 bytes/s over 36 bytes: 320 segments/s, so 1000/320 = 3.1 ms: 4 ms whole.
    link = budget(115200, segment_bytes=36, pass_bytes=10, max_batch=32)
    assert shortest_segment_ms(5.5, link) == 4
    assert check_serial_link(SegmentSchedule(0.004, 1376, 5.5), link).ok
    assert not check_serial_link(SegmentSchedule(0.003, 1835, 5.5), link).ok
