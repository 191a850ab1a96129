"""`terrain-jump bag play` refuses bad input before any ROS set-up (exit 2, one line)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

TERRAIN_JUMP = Path(sys.executable).parent / "terrain-jump"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["{missing}"], "no bag at"),
        (["{missing}", "--rate", "0"], "--rate"),
        (["{missing}", "--start-offset", "-1"], "--start-offset"),
        (["{missing}", "--delay", "-1"], "--delay"),
        (["{missing}", "--delay", "soon"], "--delay"),
        (["{file}"], "is not a bag directory"),
        (["{missing}", "--clock", "0"], "--clock"),
        (["{missing}", "--clock", "-40"], "--clock"),
        (["{missing}", "--clock", "nan"], "--clock"),
        (["{missing}", "--clock", "inf"], "--clock"),
        (["{missing}", "--clock", "fast"], "--clock"),
        (["{missing}", "--clock", "1e6"], "at most 10000 Hz"),
    ],
)
def test_bag_play_refuses_bad_input(tmp_path: Path, args: list[str], message: str) -> None:
    (tmp_path / "file").write_text("not a bag")
    argv = [a.format(missing=tmp_path / "nothing", file=tmp_path / "file") for a in args]
    result = subprocess.run([str(TERRAIN_JUMP), "bag", "play", *argv], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr


def test_clock_takes_an_optional_rate_as_ros2_bag_play() -> None:
    from terrain_jump.cli.main import build_parser

    parser = build_parser()
    assert parser.parse_args(["bag", "play", "b"]).clock == 0.0  # no /clock
    assert parser.parse_args(["bag", "play", "b", "--clock"]).clock == 40.0  # Jazzy's default
    assert parser.parse_args(["bag", "play", "b", "--clock", "250"]).clock == 250.0


def test_the_delay_before_playing_has_a_default_and_takes_seconds() -> None:
    from terrain_jump.bags.playback import DEFAULT_DISCOVERY_WAIT_S
    from terrain_jump.cli.main import build_parser

    parser = build_parser()
    # the flag's default is the player's (one constant for both, ROS-free)
    assert parser.parse_args(["bag", "play", "b"]).delay == DEFAULT_DISCOVERY_WAIT_S == 1.0
    assert parser.parse_args(["bag", "play", "b", "--delay", "2.5"]).delay == 2.5
    assert parser.parse_args(["bag", "play", "b", "--delay", "0"]).delay == 0.0
