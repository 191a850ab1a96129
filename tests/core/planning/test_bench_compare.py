"""The side-by-side planner benchmark (planning/bench_compare.py), run on this tree
against itself: both workers plan every request, and the figures and ratios come out."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from terrain_jump.planning.bench_compare import format_comparison, run_comparison

THIS_TREE = Path(__file__).resolve().parents[3]


@pytest.mark.slow
def test_a_tree_compared_with_itself_plans_every_request_on_both_sides():
    lines: list[str] = []
    result = run_comparison(other_tree=THIS_TREE, terrains=["rigid"], repeats=1,
                            targets_m={"rigid": [0.05]}, progress=lines.append)
    s = result["summary"]["rigid"]
    assert s["this_failed"] == 0 and s["other_failed"] == 0
    for key in ("warm_ratio", "request_cold_ratio", "cold_ratio"):
        assert math.isfinite(s[key]) and s[key] > 0.0
    for name in ("this", "other"):
        for key in ("request_warm_ms", "request_cold_ms", "cold_ms"):
            assert s[f"{name}_{key}"] > 0.0
    assert len(result["rows"]) == 2 and len(lines) == 2  # one round, both trees
    table = format_comparison(result)
    assert "ratio" in table and "rigid" in table


def test_a_broken_worker_is_a_clear_error(tmp_path):
    (tmp_path / "terrain_jump" / "terrain_jump").mkdir(parents=True)
    init = tmp_path / "terrain_jump" / "terrain_jump" / "__init__.py"
    init.write_text("raise ImportError('not this project')\n")
    with pytest.raises(RuntimeError, match="the benchmark worker of .* failed"):
        run_comparison(other_tree=tmp_path, terrains=["rigid"], repeats=1,
                       targets_m={"rigid": [0.05]})
