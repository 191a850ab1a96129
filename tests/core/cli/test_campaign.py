"""``terrain-jump campaign``: bad flags and files exit 2 with one line and write
nothing; a small fast campaign runs, resumes and writes its summary."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from terrain_jump.cli.main import main


@pytest.fixture
def cli(capsys):
    """The CLI in this process, argparse's refusals included: (code, stdout, stderr)."""

    def run(*argv: str) -> tuple[int, str, str]:
        try:
            code = main(list(argv))
        except SystemExit as exc:
            code = int(exc.code or 0)
        out, err = capsys.readouterr()
        return code, out, err

    return run


@pytest.mark.parametrize("argv, message", [
    (["--plan-terrains", "rigid,sand"], "--plan-terrains: unknown terrain 'sand'"),
    (["--exec-terrains", "rigid,,poppy_seeds"], "comma-separated list of terrain names"),
    (["--exec-terrains", "rigid,rigid"], "listed twice"),
    (["--heights", "0.1:0.03:0.01"], "START:STOP:STEP"),
    (["--heights", "-0.05"], "heights must be finite and > 0"),
    (["--repeats", "0"], "must be in [1, 1000]"),
    (["--workers", "0"], "must be in [1, 256]"),
    (["--workers", "two"], "expected an integer"),
    (["--scheduler", " "], "the scheduler address is empty"),
    (["--nodes", "2"], "--nodes"),
])
def test_bad_flags_exit_2_with_one_line(cli, tmp_path: Path, argv: list[str],
                                        message: str) -> None:
    out = tmp_path / "out"
    code, stdout, stderr = cli("campaign", "--fast", "--out", str(out), *argv)
    assert code == 2 and stdout == ""
    assert stderr.count("\n") == 1 and message in stderr
    assert stderr.startswith("terrain-jump campaign: error: ")
    assert not out.exists()


@pytest.mark.parametrize("text, message", [
    (None, "cannot read the mismatch file"),
    ("terrain.b: [oops\n", "not valid YAML"),
    ("terrain.bee: 1.1\n", "cannot scale unknown parameter 'terrain.bee'"),
    ("terrain.b: {uniform: [1.2, 0.8]}\n", "uniform takes [low, high]"),
    ("camera_noise_m: 2 m\n", "camera_noise_m"),
])
def test_bad_mismatch_files_exit_2(cli, tmp_path: Path, text: str | None,
                                   message: str) -> None:
    path = tmp_path / "mismatch.yaml"
    if text is not None:
        path.write_text(text)
    out = tmp_path / "out"
    code, stdout, stderr = cli("campaign", "--fast", "--mismatch", str(path),
                               "--out", str(out), "--heights", "0.05")
    assert code == 2 and stdout == "" and message in stderr
    assert stderr.count("\n") == 1
    assert not out.exists()


def test_an_out_that_is_a_file_exits_2(cli, tmp_path: Path) -> None:
    target = tmp_path / "file"
    target.write_text("x")
    code, _, stderr = cli("campaign", "--fast", "--out", str(target), "--heights", "0.05")
    assert code == 2 and "exists and is not a directory" in stderr
    assert target.read_text() == "x"


def test_the_ros_mode_refuses_workers_and_unsupported_mismatch(cli, tmp_path: Path) -> None:
    """The ROS mode runs one rig: no workers, no cluster; and its sim rig cannot apply a
    camera noise or a robot parameter's mismatch. Refused before anything starts."""
    out = tmp_path / "out"
    code, stdout, stderr = cli("campaign", "--out", str(out), "--heights", "0.05",
                               "--workers", "2")
    assert code == 2 and stdout == ""
    assert "--workers and --scheduler are for --fast" in stderr
    assert not out.exists()
    from terrain_jump.analysis.campaign import CampaignError
    from terrain_jump.ros.campaign_runner import check_mismatch, sim_parameters
    from terrain_jump.simulation.mismatch import parse_mismatch

    with pytest.raises(CampaignError, match="camera_noise_m"):
        check_mismatch(parse_mismatch({"camera_noise_m": 0.0005}))
    with pytest.raises(CampaignError, match="robot.spring_stiffness_n_per_m"):
        check_mismatch(parse_mismatch({"robot.k": 1.1}))
    check_mismatch(parse_mismatch({"terrain.b": {"uniform": [0.8, 1.2]}, "drive.P_P": 1.1}))
    factors = {"terrain.drag_factor": 1.2, "drive.position_gain_per_s": 0.9}
    assert sim_parameters(factors, granular=True) == {
        "terrain_drag_scale": 1.2, "drive_position_gain_scale": 0.9}
    assert sim_parameters(factors, granular=False) == {"drive_position_gain_scale": 0.9}


def test_a_small_fast_campaign_runs_and_resumes(cli, tmp_path: Path) -> None:
    out = tmp_path / "out"
    argv = ["campaign", "--fast", "--plan-terrains", "rigid", "--exec-terrains",
            "rigid,poppy_seeds", "--heights", "0.05", "--workers", "1", "--out", str(out)]
    code, stdout, stderr = cli(*argv, "--no-figures")
    assert code == 0, stderr
    assert stderr.count("\n") == 2 and "[2/2]" in stderr  # one line per finished jump
    assert "2 run now, 0 from the journal" in stdout
    assert "rigid plan on poppy_seeds" in stdout
    code, stdout, stderr = cli(*argv, "--json")
    assert code == 0 and stderr == ""  # nothing left to run
    summary = json.loads(stdout)
    assert (summary["ran"], summary["reused"]) == (0, 2)
    assert {j["exec_terrain"] for j in summary["jumps"]} == {"rigid", "poppy_seeds"}
    assert (out / "fig5_achieved_vs_target.png").is_file()


@pytest.mark.slow
@pytest.mark.timing  # the Ctrl-C must come while jobs remain: a stalled test process misses it
def test_ctrl_c_keeps_the_finished_jumps_and_the_rerun_does_the_rest(tmp_path: Path) -> None:
    import os
    import signal
    import subprocess
    import sys

    out = tmp_path / "out"
    argv = [sys.executable, "-m", "terrain_jump.cli", "campaign", "--fast",
            "--plan-terrains", "rigid", "--exec-terrains", "rigid,poppy_seeds",
            "--heights", "0.04:0.065:0.005", "--workers", "2", "--out", str(out),
            "--no-figures"]
    # a cache of its own: the user's may hold these plans, which makes every job fast
    env = {**os.environ, "TERRAIN_JUMP_CACHE": str(tmp_path / "cache")}
    child = subprocess.Popen(argv, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
                             text=True, start_new_session=True, env=env)
    assert child.stderr is not None
    first = child.stderr.readline()
    # 12 jobs, one per batch: a busy machine may finish a few before the signal, not all
    assert first.startswith("[ 1/12]"), first
    os.killpg(child.pid, signal.SIGINT)  # as Ctrl-C: the whole process group
    rest = child.stderr.read()
    assert child.wait(timeout=60) == 130
    assert "the same command runs the rest" in rest
    kept = (out / "jumps.jsonl").read_text().splitlines()
    assert 1 <= len(kept) < 12
    done = subprocess.run(argv, capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr
    assert f"{12 - len(kept)} run now, {len(kept)} from the journal" in done.stdout


@pytest.mark.parametrize("address, message", [
    ("foo", "missing port number"),
    pytest.param("tcp://127.0.0.1:9", "Timed out", marks=pytest.mark.slow),
])
def test_an_unusable_scheduler_exits_2_and_writes_nothing(cli, tmp_path: Path, address: str,
                                                         message: str) -> None:
    out = tmp_path / "out"
    code, stdout, stderr = cli("campaign", "--fast", "--plan-terrains", "rigid",
                               "--exec-terrains", "rigid", "--heights", "0.05",
                               "--scheduler", address, "--out", str(out))
    assert code == 2 and stdout == ""
    assert "cannot connect to the Dask scheduler" in stderr and message in stderr
    assert stderr.count("\n") == 1
    assert not out.exists()
