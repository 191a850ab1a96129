"""The streaming benchmark: its figures, its load around the repeats, and `bench stream`."""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator

import pytest

from hardware_support import model, short_plan
from terrain_jump.execution import bench


def test_the_benchmark_streams_each_repeat_and_compares_with_the_ideal_loop() -> None:
    events: list[str] = []

    @contextlib.contextmanager
    def load() -> Iterator[object]:
        events.append("start")
        yield None
        events.append("stop")

    params = model()
    # 0.1 s stroke + 0.05 s landing at 2 ms: 75 steps, 76 points
    result = bench.run(short_plan(params), params, plugin="loopback", repeats=3, load=load,
                       load_name="test load")
    assert events == ["start", "stop"]  # one load around all the repeats
    assert result["plugin"] == "loopback" and result["repeats"] == len(result["runs"]) == 3
    assert result["segments"] == 76 and result["buffer_depth"] == 32
    assert result["stream"]["missed_segments"] == 0 and result["failed_repeats"] == 0
    assert result["goals"]["every_jump_succeeded"]
    for run in result["runs"]:
        assert run["ideal"]["wakeups"] >= 1
    assert set(result["ratio"]) == {"lateness_p50_s", "lateness_p99_s", "max_lateness_s"}
    table = bench.format_table(result)
    assert "loopback" in table and "ideal loop" in table and "test load" in table
    json.dumps(result)  # the --json output is plain JSON


def test_the_default_plugin_is_sim_when_installed_else_loopback() -> None:
    from terrain_jump.hardware.registry import installed_plugins

    expected = "sim" if "sim" in installed_plugins() else "loopback"
    assert bench.default_plugin() == expected


def test_the_ideal_loop_wakes_once_per_period() -> None:
    figures = bench.ideal_loop(0.05, 0.01)
    # deadlines at 10..50 ms: at most 5 wake-ups (fewer when one came late and skipped)
    assert 1 <= figures["wakeups"] <= 5
    assert figures["max_lateness_s"] >= figures["lateness_p50_s"] >= 0.0


def test_bench_stream_refuses_an_unknown_plugin(cli) -> None:  # type: ignore[no-untyped-def]
    code, out, err = cli("bench", "stream", "--plugin", "no_such_drive")
    assert code == 2 and out == ""
    assert "no_such_drive" in err and "loopback" in err


@pytest.mark.slow
def test_bench_stream_runs_under_a_cold_solve(cli, private_cache) -> None:  # type: ignore[no-untyped-def]
    code, out, err = cli("bench", "stream", "--repeats", "1", "--json")
    assert code == 0, err
    result = json.loads(out)
    assert result["load"].startswith("cold solves") and result["segments"] > 1000
    assert result["stream"]["missed_segments"] == 0
    assert result["ratio"]["max_lateness_s"] is None or result["ratio"]["max_lateness_s"] > 0
