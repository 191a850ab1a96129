"""The exit-code contract of every subcommand: 0 success, 1 a failed job, 2 bad input
with one line on stderr, 130 on Ctrl-C, quiet when the reader closes the pipe; no
traceback unless ``--debug``. Each case reproduces a defect of the hostile-input issue."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from terrain_jump.cli.exits import MAX_ROS_DOMAIN_ID, ros_domain_problem
from terrain_jump.cli.main import main
from terrain_jump.commands import HermiteCommand
from terrain_jump.plan import Plan, save_plan

pytestmark = pytest.mark.usefixtures("private_cache")

PACKAGE_ROOT = Path(__file__).resolve().parents[3] / "terrain_jump"
SINE = "sine:amplitude=20mm,frequency=10,cycles=1"


def run(capsys, *argv: str) -> tuple[int, str, str]:
    """The CLI in this process, argparse's refusals included: (code, stdout, stderr)."""
    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def assert_usage_error(code: int, err: str, prog: str, message: str) -> None:
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith(f"terrain-jump {prog}: error: "), err
    assert message in err, err
    assert "Traceback" not in err


def subprocess_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(PACKAGE_ROOT), env.get("PYTHONPATH", "")])
    return env


def write_plan(path: Path) -> Path:
    command = HermiteCommand.sine(amplitude_m=0.02, frequency_hz=10.0, cycles=1.0)
    n = len(command.time_s)
    return save_plan(Plan(
        id="contract", terrain="rigid", target_apex_height_m=0.04,
        predicted_apex_height_m=0.04, time=list(command.time_s), z_d=list(command.position_m),
        zdot_d=list(command.velocity_m_per_s), phase_names=["stance", "flight"],
        phase_start_index=[0, n // 2], liftoff_time_s=0.04, apex_time_s=0.1), path)


def broken_params_dir(tmp_path: Path, robot_bytes: bytes) -> Path:
    root = tmp_path / "params"
    (root / "terrains").mkdir(parents=True)
    shipped = Path(__file__).resolve().parents[3] / "params"
    (root / "terrains" / "rigid.yaml").write_bytes((shipped / "terrains" / "rigid.yaml")
                                                   .read_bytes())
    (root / "robot.yaml").write_bytes(robot_bytes)
    return root


# --- bad input: exit 2, one line, before any work ------------------------------------


@pytest.mark.parametrize("argv, prog, message", [
    (["plan", "--terrain", "rigid", "--height", "1e9"], "plan", "at most 10 m"),
    (["plan", "--terrain", "rigid", "--height", "0.05", "--time-limit", "inf"], "plan",
     "finite number > 0"),
    (["plan", "--terrain", "rigid", "--height", "0.05", "--time-limit", "1e9"], "plan",
     "at most 600 s"),
    (["plan", "--terrain", "rigid", "--height", "0.05", "--out", ""], "plan",
     "--out: the path is empty"),
    (["plan", "--terrain", "rigid", "--height", "0.05", "--plot", "x.txt"], "plan",
     "must end in .png, .pdf, .svg"),
    (["bench", "plan", "--nodes", "100000"], "bench plan", "must be in [5, 201]"),
    (["simulate", "--command", "sine:amplitude=20mm,frequency=10,cycles=1e7", "--terrain",
      "rigid"], "simulate", "at most 10 s"),
    (["simulate", "--command", "sine:amplitude=20mm,frequency=10,rate=1e9", "--terrain",
      "rigid"], "simulate", "samples, at most"),
    (["simulate", "--command", "sine:amplitude=1e300,frequency=10", "--terrain", "rigid"],
     "simulate", "amplitude must be at most"),
    (["simulate", "--command", SINE, "--terrain", "rigid", "--rtol", "1e-300"], "simulate",
     "--rtol must be in"),
    (["simulate", "--command", SINE, "--terrain", "rigid", "--scale",
      "robot.motor_mass_kg=1e300"], "simulate", "factor must be at most"),
    (["sweep", "--terrain", "rigid", "--heights", "0.04", "--nodes", "x"], "sweep",
     "expected an integer"),
])
def test_bad_flags_exit_2_with_one_line(capsys, argv, prog, message) -> None:
    assert_usage_error(*run(capsys, *argv)[::2], prog, message)


def test_no_command_is_one_line_too(capsys) -> None:
    code, out, err = run(capsys)
    assert code == 2 and out == "" and err.count("\n") == 1 and "give a COMMAND" in err


@pytest.mark.parametrize("name", ["dir", "dev", "missing", "readonly"])
@pytest.mark.parametrize("sub", ["plan", "sweep"])
def test_outputs_are_checked_before_any_solve(capsys, tmp_path: Path, name, sub) -> None:
    target = {"dir": tmp_path, "dev": Path("/dev/full"),
              "missing": tmp_path / "no" / "p.json", "readonly": tmp_path / "ro" / "p.json"}[name]
    if name == "readonly":
        if os.geteuid() == 0:
            pytest.skip("root writes into read-only directories")
        target.parent.mkdir()
        target.parent.chmod(stat.S_IRUSR | stat.S_IXUSR)
    flag = "--out" if sub == "plan" else "--plot"
    if sub == "sweep" and name != "dir":
        target = target.with_suffix(".png") if name != "dev" else target
    argv = ([sub, "--terrain", "rigid", "--height", "0.05"] if sub == "plan"
            else [sub, "--terrain", "rigid", "--heights", "0.05"])
    code, out, err = run(capsys, *argv, flag, str(target))
    assert_usage_error(code, err, sub, flag)
    assert out == ""  # refused before the solve: nothing planned, nothing printed


def test_sweep_out_dir_that_is_a_file(capsys, tmp_path: Path) -> None:
    not_a_dir = tmp_path / "f"
    not_a_dir.write_text("x")
    code, _, err = run(capsys, "sweep", "--terrain", "rigid", "--heights", "0.05",
                       "--out-dir", str(not_a_dir))
    assert_usage_error(code, err, "sweep", "is not a directory")


def test_a_plot_of_simulate_naming_a_directory(capsys, tmp_path: Path) -> None:
    code, _, err = run(capsys, "simulate", "--command", SINE, "--terrain", "rigid",
                       "--plot", str(tmp_path))
    assert_usage_error(code, err, "simulate", "is a directory")


@pytest.mark.parametrize("sub", [
    ["plan", "--terrain", "rigid", "--height", "0.05"],
    ["reach", "--terrain", "rigid"],
    ["sweep", "--terrain", "rigid", "--heights", "0.05"],
    ["simulate", "--command", SINE, "--terrain", "rigid"],
    ["bench", "plan", "--terrain", "rigid"],
])
@pytest.mark.parametrize("robot, message", [
    (b"robot:\n  motor_mass: \xff\xfe 1 kg\n", "not a UTF-8 text file (byte 0xff at offset 21)"),
    (b"robot: [1, 2\n", "not valid YAML"),
    (b"robot: {}\n", "missing"),
])
def test_a_bad_params_dir_exits_2_on_stderr(capsys, tmp_path, sub, robot, message) -> None:
    params = broken_params_dir(tmp_path, robot)
    code, out, err = run(capsys, *sub, "--params-dir", str(params))
    assert_usage_error(code, err, " ".join(sub[:2] if sub[0] == "bench" else sub[:1]), message)
    assert "\\x" not in err and out == ""


def test_a_plan_file_that_is_not_utf8(capsys, tmp_path: Path) -> None:
    path = tmp_path / "p.json"
    path.write_bytes(b'{"format": "\xff\xfe"}')
    code, _, err = run(capsys, "simulate", str(path))
    assert_usage_error(code, err, "simulate", "not a UTF-8 text file")


@pytest.mark.parametrize("value, ok", [
    ("", True), ("0", True), ("42", True), (str(MAX_ROS_DOMAIN_ID), True), ("abc", False),
    ("999", False), ("-1", False), ("233", False), ("1.5", False), ("٣", False),
])
def test_ros_domain_id(value: str, ok: bool) -> None:
    problem = ros_domain_problem({"ROS_DOMAIN_ID": value})
    assert (problem is None) is ok
    if not ok:
        assert f"got {value!r}" in problem and "[0, 232]" in problem


@pytest.mark.parametrize("argv", [
    ["call", "plan", "--height", "0.05"], ["launch"], ["demo"],
])
@pytest.mark.parametrize("value", ["abc", "999"])
def test_dds_subcommands_refuse_a_bad_domain_id(capsys, monkeypatch, tmp_path, argv, value):
    monkeypatch.setenv("ROS_DOMAIN_ID", value)
    extra = ["--out-dir", str(tmp_path)] if argv == ["demo"] else []
    code, _, err = run(capsys, *argv, *extra)
    prog = "call plan" if argv[0] == "call" else argv[0]
    assert_usage_error(code, err, prog, "ROS_DOMAIN_ID must be an integer in [0, 232]")


# --- the top of main(): errors that escape a subcommand ------------------------------


def _raising(exc: BaseException):
    def func(args):
        raise exc
    return func


@pytest.fixture
def simulate_raises(monkeypatch):
    """Make ``simulate`` raise ``exc`` from inside its job."""
    import terrain_jump.cli.simulate as simulate_cli

    def install(exc: BaseException) -> None:
        monkeypatch.setattr(simulate_cli, "run", _raising(exc))
    return install


@pytest.mark.parametrize("exc, code, message", [
    (RuntimeError("boom"), 1, "internal error: RuntimeError: boom, run with `terrain-jump "
                              "--debug ...` for the traceback"),
    (__import__("terrain_jump.errors").errors.ParameterError("robot.yaml: bad"), 2,
     "robot.yaml: bad"),
    (__import__("terrain_jump.errors").errors.PlanningError("no plan"), 1, "no plan"),
])
def test_an_escaping_error_is_one_line(capsys, simulate_raises, exc, code, message) -> None:
    simulate_raises(exc)
    got, out, err = run(capsys, "simulate", "--command", SINE, "--terrain", "rigid")
    assert got == code and err == f"terrain-jump simulate: error: {message}\n" and out == ""


def test_debug_lets_the_traceback_through(capsys, simulate_raises) -> None:
    simulate_raises(RuntimeError("boom"))
    with pytest.raises(RuntimeError, match="boom"):
        main(["--debug", "simulate", "--command", SINE, "--terrain", "rigid"])


def test_ctrl_c_exits_130_quietly(capsys, simulate_raises) -> None:
    simulate_raises(KeyboardInterrupt())
    assert run(capsys, "simulate", "--command", SINE, "--terrain", "rigid") == (130, "", "")


@pytest.mark.parametrize("argv", [
    ["simulate", "{plan}", "--json"],
    ["simulate", "--command", SINE, "--terrain", "rigid"],
    ["plan", "--terrain", "rigid", "--height", "0.04", "--json", "--nodes", "11"],
    ["reach", "--terrain", "rigid", "--nodes", "11", "--json"],
])
def test_a_reader_that_closes_the_pipe_ends_the_command_quietly(tmp_path, argv) -> None:
    plan = write_plan(tmp_path / "p.json")
    cache = tmp_path / "pipe-cache"
    if argv[0] == "reach":  # a known range: the answer is printed at once
        from terrain_jump.params import load_model_params
        from terrain_jump.planning.nlp import get_nlp
        from terrain_jump.planning.solution_cache import SolutionCache

        params = load_model_params("rigid")
        SolutionCache(cache, params, 11, structure=get_nlp(params, 11).structure
                      ).store_reachable(0.01, 0.1)
    env = {**subprocess_env(), "TERRAIN_JUMP_CACHE": str(cache)}
    cmd = [sys.executable, "-m", "terrain_jump.cli", *(a.replace("{plan}", str(plan))
                                                        for a in argv)]
    # A real pipe whose reader is gone before the first write: every write fails with EPIPE.
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        done = subprocess.run(cmd, stdout=write_end, stderr=subprocess.PIPE, text=True,
                              env=env, timeout=120)
    finally:
        os.close(write_end)
    assert done.returncode in (0, 141), done.stderr
    assert "Traceback" not in done.stderr and "BrokenPipe" not in done.stderr, done.stderr


def test_head_reading_one_line_of_a_long_output(tmp_path) -> None:
    """`plan ... --json | head -1`, with a shell, as a user types it."""
    env = {**subprocess_env(), "TERRAIN_JUMP_CACHE": str(tmp_path / "c")}
    cmd = (f"{sys.executable} -m terrain_jump.cli simulate {write_plan(tmp_path / 'p.json')} "
           f"--json | head -1")
    done = subprocess.run(["bash", "-c", f"set -o pipefail; {cmd}"], capture_output=True,
                          text=True, env=env, timeout=120)
    assert done.stdout == "{\n"
    assert done.returncode in (0, 141) and "Traceback" not in done.stderr, done.stderr


# --- the cache, through the CLI ------------------------------------------------------


def _entry(cache: Path, target: str) -> Path:
    [path] = cache.glob(f"rigid-*-n11-*/target_{target}.npz")
    return path


def test_a_truncated_cache_entry_no_longer_blocks_its_target(capsys, tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    argv = ["plan", "--terrain", "rigid", "--height", "0.05", "--nodes", "11", "--cold",
            "--cache-dir", str(cache)]
    assert run(capsys, *argv)[0] == 0
    entry = _entry(cache, "0.05000")
    entry.write_bytes(entry.read_bytes()[:5000])  # head -c 5000 f > t && mv t f
    for again in (argv, [a for a in argv if a != "--cold"]):  # cold (warns), then warm
        code, out, err = run(capsys, *again)
        assert code == 0, out + err
        assert "Traceback" not in err
    assert np.load(_entry(cache, "0.05000"))["primal"].size > 0  # a good entry again
    assert len(list(entry.parent.glob("target_0.05000.npz.bad-*"))) == 1


def test_a_bad_entry_is_named_in_one_warning_line(capsys, tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    argv = ["plan", "--terrain", "rigid", "--height", "0.05", "--nodes", "11",
            "--cache-dir", str(cache)]
    assert run(capsys, *argv)[0] == 0
    entry = _entry(cache, "0.05000")
    entry.write_bytes(b"")
    code, _, err = run(capsys, *argv)
    assert code == 0
    assert err.startswith(f"terrain-jump plan: warning: bad cache entry {entry}: unreadable")
    assert err.count("\n") == 1


def test_a_cache_dir_naming_a_file_keeps_the_plan(capsys, tmp_path: Path) -> None:
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("x")
    out_file = tmp_path / "p.json"
    code, out, err = run(capsys, "plan", "--terrain", "rigid", "--height", "0.05", "--nodes",
                         "11", "--cache-dir", str(not_a_dir), "--out", str(out_file), "--json")
    assert code == 0 and json.loads(out)["success"] is True and out_file.exists()
    assert err.count("cannot be written") == 1 and "Traceback" not in err


def test_reach_with_an_unwritable_cache_still_answers(capsys, tmp_path: Path) -> None:
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("x")
    code, out, err = run(capsys, "reach", "--terrain", "rigid", "--nodes", "7", "--json",
                         "--cache-dir", str(not_a_dir))
    assert code == 0 and json.loads(out)["success"] is True, err
    assert err.count("cannot be written") == 1 and "Traceback" not in err


def test_a_nan_reachable_range_is_found_again(capsys, tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    argv = ["plan", "--terrain", "rigid", "--height", "0.05", "--nodes", "11",
            "--cache-dir", str(cache)]
    assert run(capsys, *argv)[0] == 0
    reachable = _entry(cache, "0.05000").parent / "reachable.json"
    for text in ('{"low_m": NaN, "high_m": 0.2}', '{"low_m": 0.2, "high_m": 0.01}'):
        reachable.write_text(text)
        code, out, err = run(capsys, *argv)
        assert code == 0, out  # not "outside the reachable range on rigid: nan to ..."
        assert "reachable.json" in err
