"""The test harness itself: a broken ROS workspace fails a CI run instead of skipping.

Runs pytest in a child process on one ROS test module with the workspace pointed
at a directory that holds none, once as CI does (CI=true: the run must fail) and
once as a developer would (the module is skipped, with the reason).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parents[1]


def _run_pytest(tmp_path: Path, *, ci: bool) -> subprocess.CompletedProcess[str]:
    # (not an xdist worker's variables either: the child is a pytest run of its own)
    env = {k: v for k, v in os.environ.items()
           if k not in ("AMENT_PREFIX_PATH", "TERRAIN_JUMP_WS_ACTIVE", "CI")
           and not k.startswith("PYTEST_XDIST_")}
    env["TERRAIN_JUMP_WS"] = str(tmp_path / "no_workspace")
    if ci:
        env["CI"] = "true"
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
         str(TESTS / "nodes" / "test_msgs.py"), "-k", "roundtrip or round_trip or JumpPlan"],
        capture_output=True, text=True, env=env, cwd=TESTS.parent, timeout=120,
    )


@pytest.mark.parametrize("ci", [True, False])
def test_a_missing_workspace_fails_under_ci_and_skips_otherwise(tmp_path: Path, ci: bool) -> None:
    result = _run_pytest(tmp_path, ci=ci)
    out = result.stdout + result.stderr
    if ci:
        assert result.returncode == 1, out[-2000:]
        assert "failed" in out
    else:
        assert result.returncode in (0, 5), out[-2000:]
        assert "skipped" in out and "failed" not in out
