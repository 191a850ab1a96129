"""``terrain-jump bench stream --driver copley``: the rows of both links, from real jumps
through the executor to the simulated drives."""

from __future__ import annotations

from terrain_jump.execution.bench import copley_rows, format_copley_table
from terrain_jump.hardware.copley import protocol
from terrain_jump.params import ModelParams
from terrain_jump.plan import Plan


def test_the_copley_rows_of_both_links(rigid: ModelParams, plan: Plan) -> None:
    result = copley_rows(plan, rigid)
    serial, can = result["rows"]
    assert result["failed"] == 0, [serial["failures"], can["failures"]]
    for row in (serial, can):
        assert row["statuses"] == ["succeeded"] and row["underruns"] == 0
        assert 1 <= row["min_buffer_fill"] <= row["buffer_depth"] == 32
        # 10 ms segments: the plan needs 100/s of what the link carries.
        assert abs(row["link_utilisation"] - 100.0 / row["link_segments_per_s"]) < 1e-9
    # 115200 baud is 11520 bytes/s: a segment command and its reply are > 30 bytes.
    assert serial["link_segments_per_s"] < 11520 / 30
    assert serial["highest_segment_rate_hz"] < serial["link_segments_per_s"]
    # 1 Mbit/s carries a 135-bit frame 7407 times a second, minus the heartbeat's share:
    # the 1 ms floor of a segment, not the bus, is the limit.
    assert 7000 < can["link_segments_per_s"] < 1e6 / 135
    assert can["highest_segment_rate_hz"] == 1000.0 == 1e3 / 1
    assert can["link_utilisation"] < serial["link_utilisation"]
    table = format_copley_table(result)
    assert f"serial {protocol.SUPPORTED_BAUDS[-1]} baud" in table and "CANopen 1000000" in table
