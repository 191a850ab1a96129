"""``terrain-jump bench nodes``: its refusals (nothing starts) and its table.

The benchmark itself starts a launch profile and jumps for real: a benchmark, run by
hand (bench/README.md), not a test. Here: every bad flag is refused with exit 2 or a
one-line error before anything starts, a tree without a set-up workspace is named, and
the table's medians and ratios are those of the numbers given to it.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from terrain_jump.cli.main import main
from terrain_jump.suite import node_cpu


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    try:
        code = main(list(argv))
    except SystemExit as exc:  # argparse's refusals
        code = exc.code if isinstance(exc.code, int) else 2
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize(("argv", "message"), [
    (["--jumps", "0"], "--jumps"),
    (["--jumps", "abc"], "--jumps"),
    (["--rounds", "21"], "--rounds"),
    (["--height", "-0.06"], "--height"),
    (["--height", "nan"], "--height"),
    (["--domain-id", "233"], "--domain-id"),
])
def test_a_bad_flag_is_refused_by_argparse(
        capsys: pytest.CaptureFixture[str], argv: list[str], message: str) -> None:
    code, out, err = run(capsys, "bench", "nodes", *argv)
    assert code == 2 and message in err and out == ""


def test_an_unknown_profile_is_refused_naming_the_known_ones(
        capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "bench", "nodes", "--profile", "sim-copley-usb")
    assert code == 2 and "sim-copley-usb" in err and "sim-copley-serial" in err, err
    assert out == ""


def test_a_compare_tree_that_is_not_a_directory_is_refused(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, _, err = run(capsys, "bench", "nodes", "--compare", str(tmp_path / "missing"))
    assert code == 2 and "is not a directory" in err, err


def test_a_compare_tree_without_a_workspace_is_named_before_anything_starts(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, _, err = run(capsys, "bench", "nodes", "--compare", str(tmp_path))
    assert code == 1 and f"{tmp_path} has no set-up workspace" in err and "make setup" in err
    assert "round 1" not in err  # refused before the first round


def test_the_table_gives_medians_per_node_and_the_ratio_of_the_two_trees() -> None:
    this = node_cpu.TreeRun(Path("/src/new"), cpu_s={"observer_node": [0.2, 0.1, 0.3],
                                                    "executor_node": [0.4, 0.4, 0.5]},
                            wall_s=[8.0, 9.0, 10.0], succeeded=3)
    other = node_cpu.TreeRun(Path("/src/old"), cpu_s={"observer_node": [2.0, 1.0, 0.5],
                                                     "executor_node": [0.4, math.nan, 0.4]},
                             wall_s=[9.0, 9.0, 9.0], succeeded=2, failed=["timed out"])
    table = node_cpu.format_node_cpu([this, other], "sim-copley-serial").splitlines()
    rows = {line.split()[0]: line.split() for line in table[2:]}
    assert rows["observer_node"][1:] == ["0.20", "1.00", "0.20"]
    assert rows["executor_node"][1:] == ["0.40", "0.40", "1.00"]  # NaN (a gone pid) left out
    assert table[-3].split()[-2:] == ["9.0", "9.0"]  # wall per jump
    assert table[-2].split()[-2:] == ["3/3", "2/3"]
    assert table[-1] == "failed (/src/old): timed out"


@pytest.mark.parametrize(("stdout", "stderr", "expected"), [
    ('{"success": false, "message": "read failed: no reply"}', "[jump] 30 %",
     "read failed: no reply"),
    ("", "[jump] asking\nno /plan_jump service", "no /plan_jump service"),
    ("", "", "exit code 1, no output"),
])
def test_a_failed_jump_is_reported_by_its_message(stdout: str, stderr: str,
                                                  expected: str) -> None:
    import subprocess

    jump = subprocess.CompletedProcess(["terrain-jump", "jump"], 1, stdout, stderr)
    assert node_cpu._why_failed(jump) == expected
