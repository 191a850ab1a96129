"""``terrain-jump simulate``: output, options, the plot, and refusals of bad input.

The CLI's figures are compared with a direct call of the simulator on the
same inputs (the CLI must report what the simulator computes, in the units
it claims); the physics itself is tested in test_simulator.py.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from terrain_jump.cli.main import main
from terrain_jump.cli.simulate import UsageError, parse_command_spec, parse_scales
from terrain_jump.commands import HermiteCommand
from terrain_jump.params import load_model_params
from terrain_jump.plan import Plan, save_plan
from terrain_jump.simulation.simulator import simulate

PACKAGE_ROOT = Path(__file__).resolve().parents[3] / "terrain_jump"
SINE = "sine:amplitude=20mm,frequency=10,cycles=1"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run_cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    try:
        code = main(["simulate", *args])
    except SystemExit as exc:  # argparse's own refusals
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def sine_command() -> HermiteCommand:
    return HermiteCommand.sine(amplitude_m=0.020, frequency_hz=10.0, cycles=1.0)


@pytest.fixture(scope="module")
def direct_rigid():
    return simulate(load_model_params("rigid"), sine_command())


def write_plan(path: Path, command: HermiteCommand, terrain: str = "rigid") -> Path:
    n = len(command.time_s)
    plan = Plan(
        id="test-plan", terrain=terrain, target_apex_height_m=0.04,
        predicted_apex_height_m=0.04, time=list(command.time_s), z_d=list(command.position_m),
        zdot_d=list(command.velocity_m_per_s), phase_names=["stance", "flight"],
        phase_start_index=[0, n // 2], liftoff_time_s=0.04, apex_time_s=0.1,
    )
    return save_plan(plan, path)


# --- output ------------------------------------------------------------------------


def test_json_output_matches_direct_simulation(capsys, direct_rigid) -> None:
    # --until apex: the run the direct simulation (simulate()'s default) makes.
    code, out, err = run_cli(capsys, "--command", SINE, "--terrain", "rigid", "--json",
                             "--until", "apex")
    assert code == 0, err
    data = json.loads(out)  # exactly one JSON object on stdout
    for key in ("left_ground", "hop_height_m", "rod_peak_height_m", "liftoff_time_s",
                "peak_motor_force_n"):
        assert key in data
    assert data["left_ground"] is True
    assert data["hop_height_m"] == pytest.approx(direct_rigid.hop_height_m, rel=1e-12)
    assert data["rod_peak_height_m"] == pytest.approx(direct_rigid.rod_peak_height_m, rel=1e-12)
    assert data["liftoff_time_s"] == pytest.approx(direct_rigid.liftoff_time_s, rel=1e-12)
    assert data["peak_motor_force_n"] == pytest.approx(direct_rigid.peak_motor_force_n,
                                                       rel=1e-12)
    assert data["terrain"] == "rigid" and data["current_limit"] is True


def test_text_report_in_human_units(capsys, direct_rigid) -> None:
    code, out, _ = run_cli(capsys, "--command", SINE, "--terrain", "rigid", "--until", "apex")
    assert code == 0
    assert f"hop height:         {direct_rigid.hop_height_m * 1e3:.2f} mm" in out
    assert f"liftoff time:       {direct_rigid.liftoff_time_s * 1e3:.2f} ms" in out
    assert f"peak motor force:   {direct_rigid.peak_motor_force_n:.2f} N" in out
    assert "left ground:        yes" in out


def test_by_default_the_run_goes_on_to_rest_and_reports_landing_and_settled_state(
    capsys,
) -> None:
    code, out, err = run_cli(capsys, "--command", SINE, "--terrain", "rigid", "--json")
    assert code == 0, err
    data = json.loads(out)
    direct = simulate(load_model_params("rigid"), sine_command(), until="rest")
    assert data["until"] == "rest" and direct.settled
    assert data["rest_time_s"] == pytest.approx(direct.rest_time_s, rel=1e-12)
    assert data["landing_time_s"] == pytest.approx(direct.landing_time_s, rel=1e-12)
    motor, ground = direct.landing_peaks()
    assert data["landing_peak_motor_force_n"] == pytest.approx(motor, rel=1e-12)
    assert data["landing_peak_ground_force_n"] == pytest.approx(ground, rel=1e-12)
    # At rest on rigid ground the spring carries motor and rod: k_s (l0 - L) = (m_m + m_r) g.
    r = load_model_params("rigid").robot
    weight = (r.motor_mass_kg + r.rod_mass_kg) * r.gravity_m_per_s2
    assert data["settled"]["spring_force_n"] == pytest.approx(weight, abs=0.05)
    assert any(e["name"] == "landing" for e in data["events"])
    code, text, _ = run_cli(capsys, "--command", SINE, "--terrain", "rigid")
    assert f"at rest from:       {direct.rest_time_s * 1e3:.2f} ms" in text
    assert f"landing peak F_m:   {motor:.2f} N" in text


def test_never_leaving_the_ground_is_reported(capsys) -> None:
    code, out, _ = run_cli(capsys, "--command", "sine:amplitude=0.5mm,frequency=2",
                           "--terrain", "poppy_seeds", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["left_ground"] is False
    assert data["hop_height_m"] is None and data["liftoff_time_s"] is None


def test_plan_file_is_executed_on_its_terrain(capsys, tmp_path: Path, direct_rigid) -> None:
    path = write_plan(tmp_path / "plan.json", sine_command())
    code, out, err = run_cli(capsys, str(path), "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["terrain"] == "rigid"
    # the plan's samples are the sine's samples: the same Hermite command, the same jump
    assert data["hop_height_m"] == pytest.approx(direct_rigid.hop_height_m, rel=1e-12)


def test_plan_executed_on_another_terrain(capsys, tmp_path: Path) -> None:
    path = write_plan(tmp_path / "plan.json", sine_command(), terrain="rigid")
    code, out, _ = run_cli(capsys, str(path), "--terrain", "poppy_seeds", "--json")
    assert code == 0
    data = json.loads(out)
    direct = simulate(load_model_params("poppy_seeds"), sine_command())
    assert data["terrain"] == "poppy_seeds"
    assert data["hop_height_m"] == pytest.approx(direct.hop_height_m, rel=1e-12)
    assert "made for rigid" in data["source"]


def test_scale_applies_model_mismatch(capsys) -> None:
    code, out, _ = run_cli(capsys, "--command", SINE, "--terrain", "poppy_seeds", "--json",
                           "--scale", "terrain.drag_factor=2", "--scale",
                           "robot.spring_stiffness_n_per_m=0.9")
    assert code == 0
    data = json.loads(out)
    params = load_model_params("poppy_seeds").scaled(
        {"terrain.drag_factor": 2.0, "robot.spring_stiffness_n_per_m": 0.9})
    direct = simulate(params, sine_command())
    assert data["hop_height_m"] == pytest.approx(direct.hop_height_m, rel=1e-12)
    assert data["parameters_fingerprint"] == params.fingerprint()


def test_no_current_limit(capsys) -> None:
    aggressive = "sine:amplitude=25mm,frequency=20"
    _, out_capped, _ = run_cli(capsys, "--command", aggressive, "--terrain", "rigid", "--json")
    _, out_free, _ = run_cli(capsys, "--command", aggressive, "--terrain", "rigid", "--json",
                             "--no-current-limit")
    assert json.loads(out_capped)["peak_motor_force_n"] <= 46.0
    assert json.loads(out_free)["peak_motor_force_n"] > 46.0
    assert json.loads(out_free)["current_limit"] is False


def test_params_dir_option(capsys, tmp_path: Path) -> None:
    import shutil

    params = tmp_path / "params"
    shutil.copytree(PACKAGE_ROOT.parent / "params", params)
    text = (params / "robot.yaml").read_text().replace("motor_mass_kg: 0.948",
                                                       "motor_mass_kg: 1.2")
    (params / "robot.yaml").write_text(text)
    code, out, _ = run_cli(capsys, "--command", SINE, "--terrain", "rigid", "--json",
                           "--params-dir", str(params))
    assert code == 0
    direct = simulate(load_model_params("rigid", params), sine_command())
    assert json.loads(out)["hop_height_m"] == pytest.approx(direct.hop_height_m, rel=1e-12)


# --- the plot ------------------------------------------------------------------------


@pytest.mark.parametrize("terrain", ["rigid", "poppy_seeds"])
def test_plot_is_written_atomically(capsys, tmp_path: Path, terrain: str) -> None:
    target = tmp_path / "jump.png"
    code, out, err = run_cli(capsys, "--command", SINE, "--terrain", terrain, "--plot",
                             str(target))
    assert code == 0, err
    data = target.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 20_000
    assert [p.name for p in tmp_path.iterdir()] == ["jump.png"]  # no temporary left behind
    from matplotlib.image import imread

    image = imread(target)
    assert image.shape[0] > 600 and image.shape[1] > 800
    assert f"plot: {target}" in out


# --- refusals --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ([], "give either a PLAN.json file or --command SPEC"),
        (["PLAN.json", "--command", SINE, "--terrain", "rigid"], "exactly one"),
        (["--command", SINE], "--terrain NAME is required with --command"),
        (["--command", SINE, "--terrain", "sand"],
         "unknown terrain 'sand'; known terrains: poppy_seeds, rigid"),
        (["--command", "square:amplitude=1", "--terrain", "rigid"], "--command must look like"),
        (["--command", "sine", "--terrain", "rigid"], "--command must look like"),
        (["--command", "sine:amplitude=20mm", "--terrain", "rigid"], "missing frequency"),
        (["--command", "sine:amplitude=20mm,frequency=ten", "--terrain", "rigid"],
         "frequency must be a number, got 'ten'"),
        (["--command", "sine:amplitude=20kg,frequency=10", "--terrain", "rigid"],
         "amplitude must be a length"),
        (["--command", "sine:amplitude=20mm,frequency=10,phase=1", "--terrain", "rigid"],
         "unknown key 'phase'"),
        (["--command", "sine:amplitude=20mm,frequency=10,frequency=5", "--terrain", "rigid"],
         "'frequency' given twice"),
        (["--command", "sine:amplitude=20mm;frequency=10", "--terrain", "rigid"],
         "missing frequency"),
        (["--command", "sine:amplitude=20mm,frequency=-10", "--terrain", "rigid"], "must be > 0"),
        (["--command", "sine:amplitude=20mm,frequency=nan", "--terrain", "rigid"],
         "must be a number"),
        (["--command", SINE, "--terrain", "rigid", "--scale", "terrain.drag_factor=2"],
         "cannot scale unknown parameter 'terrain.drag_factor'"),
        (["--command", SINE, "--terrain", "rigid", "--scale", "robot.motor_mass_kg"],
         "--scale expects KEY=FACTOR"),
        (["--command", SINE, "--terrain", "rigid", "--scale", "robot.motor_mass_kg=-1"],
         "factor must be >= 0"),
        (["--command", SINE, "--terrain", "rigid", "--rtol", "0"], "--rtol must be in"),
    ],
)
def test_bad_input_exits_2_with_a_message(capsys, tmp_path: Path, args: list[str],
                                          message: str) -> None:
    plot = tmp_path / "out.png"
    code, out, err = run_cli(capsys, *args, "--plot", str(plot))
    assert code == 2
    assert message in err
    assert err.startswith("terrain-jump simulate: error: ")
    assert out == ""
    assert not plot.exists() and list(tmp_path.iterdir()) == []


def test_missing_plan_file(capsys, tmp_path: Path) -> None:
    plot = tmp_path / "out.png"
    code, _, err = run_cli(capsys, str(tmp_path / "nope.json"), "--plot", str(plot))
    assert code == 2
    assert "nope.json: cannot read plan file: No such file or directory" in err
    assert not plot.exists()


def test_bad_json_plan(capsys, tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    code, _, err = run_cli(capsys, str(bad), "--plot", str(tmp_path / "out.png"))
    assert code == 2 and "not valid JSON" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.json"]


def test_plan_with_non_increasing_times(capsys, tmp_path: Path) -> None:
    path = write_plan(tmp_path / "plan.json", sine_command())
    data = json.loads(path.read_text())
    data["time"][7] = data["time"][6]
    path.write_text(json.dumps(data))
    code, _, err = run_cli(capsys, str(path), "--json")
    assert code == 2 and "times must be strictly increasing" in err


@pytest.mark.parametrize("name", ["out.txt", "missing_dir/out.png"])
def test_bad_plot_path_is_refused_before_simulating(capsys, tmp_path: Path, name: str) -> None:
    code, out, err = run_cli(capsys, "--command", SINE, "--terrain", "rigid", "--plot",
                             str(tmp_path / name))
    assert code == 2 and "--plot" in err and out == ""
    assert list(tmp_path.iterdir()) == []


def test_unknown_option_is_an_argparse_error(capsys) -> None:
    code, _, err = run_cli(capsys, "--command", SINE, "--terrain", "rigid", "--colour=red")
    assert code == 2 and "unrecognized arguments: --colour=red" in err


# --- parsing helpers ---------------------------------------------------------------------


def test_parse_command_spec_units() -> None:
    for spec, amplitude in (("sine:amplitude=0.02,frequency=10", 0.02),
                            ("sine:amplitude=2cm,frequency=10", 0.02),
                            ("sine: amplitude = 20 mm , frequency=10", 0.02)):
        cmd = parse_command_spec(spec)
        assert np.max(np.abs(cmd.position_m)) == pytest.approx(amplitude, rel=1e-6)
    cmd = parse_command_spec("sine:amplitude=1mm,frequency=5,cycles=2.5,rate=1000")
    assert cmd.end_time_s == pytest.approx(0.5) and len(cmd.time_s) == 501
    with pytest.raises(UsageError, match="too coarse"):
        parse_command_spec("sine:amplitude=1mm,frequency=50,rate=100")


def test_parse_scales() -> None:
    assert parse_scales(["a.b=2", "c.d=0.5e0"]) == {"a.b": 2.0, "c.d": 0.5}
    with pytest.raises(UsageError, match="given twice"):
        parse_scales(["a.b=2", "a.b=3"])


# --- the installed command ----------------------------------------------------------------


def test_subprocess_exit_codes(tmp_path: Path) -> None:
    """The real process: 0 with one JSON object on stdout, 2 with the error on stderr."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(PACKAGE_ROOT), env.get("PYTHONPATH", "")])
    base = [sys.executable, "-m", "terrain_jump.cli", "simulate"]
    ok = subprocess.run([*base, "--command", SINE, "--terrain", "rigid", "--json"],
                        capture_output=True, text=True, env=env, timeout=120)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["left_ground"] is True
    bad = subprocess.run([*base, "--command", "sine:amplitude=1", "--terrain", "rigid"],
                         capture_output=True, text=True, env=env, timeout=120)
    assert bad.returncode == 2
    assert bad.stderr.strip() == ("terrain-jump simulate: error: --command: missing frequency "
                                  "in 'sine:amplitude=1'")
    assert bad.stdout == ""


# --- plots.py (the reusable figure functions behind --plot) -------------------------------


def test_phase_spans_tile_the_time_axis() -> None:
    from terrain_jump.plots.style import phase_spans

    t = [0.0, 0.1, 0.2, 0.2, 0.3, 0.4]
    phases = ["hold", "hold", "hold", "penetration", "penetration", "flight"]
    assert phase_spans(t, phases) == [("hold", 0.0, 0.2), ("penetration", 0.2, 0.4),
                                      ("flight", 0.4, 0.4)]
    assert phase_spans([], []) == []
    with pytest.raises(ValueError, match="3 times but 2 phase labels"):
        phase_spans([0.0, 1.0, 2.0], ["a", "b"])


def test_plot_functions_write_files(tmp_path: Path, direct_rigid) -> None:
    from terrain_jump.plots.simulation import plot_comparison, plot_simulation

    grains = simulate(load_model_params("poppy_seeds"), sine_command())
    one = plot_simulation(grains, tmp_path / "one.png", title="grains",
                          motor_force_limit_n=46.0)
    both = plot_comparison([direct_rigid, grains], ["rigid", "poppy seeds"],
                           tmp_path / "both.svg", title="terrains")
    assert one.read_bytes().startswith(PNG_MAGIC)
    assert both.read_text().lstrip().startswith("<?xml")
    with pytest.raises(ValueError, match="2 results but 1 labels"):
        plot_comparison([direct_rigid, grains], ["rigid"], tmp_path / "x.png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["both.svg", "one.png"]


def test_failed_save_leaves_nothing(tmp_path: Path, direct_rigid) -> None:
    from terrain_jump.plots.simulation import plot_simulation

    with pytest.raises(ValueError):  # matplotlib: unsupported format
        plot_simulation(direct_rigid, tmp_path / "out.xyz")
    assert list(tmp_path.iterdir()) == []


def test_benchmark_script_runs() -> None:
    """bench/bench_simulate.py stays runnable (a smoke run; its timings are not judged)."""
    script = PACKAGE_ROOT.parent / "bench" / "bench_simulate.py"
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(PACKAGE_ROOT), env.get("PYTHONPATH", "")])
    run = subprocess.run([sys.executable, str(script), "--repeats", "1", "--terrain", "rigid",
                          "--json"], capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr
    rows = json.loads(run.stdout)["rows"]
    assert [r["case"] for r in rows] == ["2kHz command", "plan-like (61 nodes)"]
    for row in rows:
        assert 0.4 < row["simulated_s"] < 0.6 and row["hop_height_m"] > 0.01
        assert row["warm_median_ms"] > 0.0 and row["first_call_ms"] > 0.0


# --- a report that does not contradict itself ---------------------------------------------


def _summary(**changes: object) -> dict[str, object]:
    base: dict[str, object] = {
        "message": "the foot left the ground but the robot did not jump", "left_ground": False,
        "hop_height_m": None, "rod_peak_height_m": None, "liftoff_time_s": None,
        "apex_time_s": None, "peak_motor_force_n": 10.0, "max_actuator_stroke_m": 0.01,
        "min_rod_foot_distance_m": 0.05,
        "events": [{"time_s": 0.1, "name": "liftoff", "from": "stance", "to": "flight"}],
    }
    base.update(changes)
    return base


def test_a_liftoff_without_a_jump_is_not_reported_as_never_leaving_the_ground() -> None:
    from terrain_jump.cli.simulate import format_report

    text = format_report(_summary(), terrain="rigid", source="x", force_limit_n=46.0)
    assert "left ground:        the foot only (no jump)" in text
    text = format_report(_summary(events=[], message="the robot never left the ground"),
                         terrain="rigid", source="x", force_limit_n=46.0)
    assert "left ground:        no" in text


def test_values_beyond_the_task_limits_are_flagged(capsys) -> None:
    """A 40 mm sine asks for more stroke than the 27.5 mm limit of params/robot.yaml."""
    limits = load_model_params("rigid").limits
    assert limits.max_actuator_stroke_m < 0.040
    code, out, _ = run_cli(capsys, "--command", "sine:amplitude=40mm,frequency=10",
                           "--terrain", "rigid")
    assert code == 0
    stroke_line = next(line for line in out.splitlines() if line.startswith("max stroke"))
    assert f"BEYOND the limit {limits.max_actuator_stroke_m * 1e3:.2f} mm" in stroke_line
    code, out, _ = run_cli(capsys, "--command", SINE, "--terrain", "rigid", "--json")
    data = json.loads(out)
    assert "max_actuator_stroke_m" not in data["beyond_limits"]  # 20 mm: within the limit
    assert data["task_limits"]["max_actuator_stroke_m"] == limits.max_actuator_stroke_m
    code, out, _ = run_cli(capsys, "--command", SINE, "--terrain", "rigid")
    assert f"(limit {limits.max_actuator_stroke_m * 1e3:.2f} mm)" in out
