"""``terrain-jump plan``, ``sweep`` and ``bench plan``: outputs and refusals."""

from __future__ import annotations

import json

import pytest

from terrain_jump.cli.args import parse_heights
from terrain_jump.cli.main import main
from terrain_jump.params import load_model_params
from terrain_jump.plan import load_plan
from terrain_jump.resources import default_params_dir
from terrain_jump.simulation.simulator import simulate

pytestmark = pytest.mark.usefixtures("private_cache")


def test_plan_json_and_plan_file_that_simulate_executes(cli, tmp_path):
    out_file = tmp_path / "p.json"
    plot = tmp_path / "p.png"
    code, out, _ = cli("plan", "--terrain", "rigid", "--height", "0.05", "--json",
                       "--out", str(out_file), "--plot", str(plot))
    assert code == 0
    summary = json.loads(out)
    for key in ("success", "message", "terrain", "target_apex_height_m",
                "predicted_apex_height_m", "solve_time_s", "iterations", "solver_status"):
        assert key in summary
    assert summary["success"] is True and summary["terrain"] == "rigid"
    assert summary["status"] == "planned"
    assert summary["target_apex_height_m"] == 0.05
    assert abs(summary["predicted_apex_height_m"] - 0.05) <= 0.002 * 0.05
    assert plot.stat().st_size > 10_000
    plan = load_plan(out_file)
    sim = simulate(load_model_params("rigid"), plan.command())
    assert abs(sim.hop_height_m - 0.05) < 0.01 * 0.05
    # And through the simulate subcommand, as a user would.
    code, out, _ = cli("simulate", str(out_file), "--terrain", "rigid", "--json")
    assert code == 0 and abs(json.loads(out)["hop_height_m"] - 0.05) < 0.01 * 0.05


def test_plan_text_output_names_the_result(cli):
    code, out, _ = cli("plan", "--terrain", "rigid", "--height", "0.04")
    assert code == 0
    assert out.startswith("planned 40.0 mm on rigid: predicted")
    assert "Solve_Succeeded" in out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["plan", "--terrain", "sand", "--height", "0.05"], "unknown terrain 'sand'"),
        (["plan", "--terrain", "rigid", "--height", "nan"], "finite number > 0"),
        (["plan", "--terrain", "rigid", "--height", "-0.05"], "finite number > 0"),
        (["plan", "--terrain", "rigid", "--height", "abc"], "expected a number"),
        (["plan", "--terrain", "rigid", "--height", "0.05", "--nodes", "3"],
         "must be in [5, 201]"),
        (["plan", "--terrain", "rigid", "--height", "0.05", "--out", "/no/such/dir/p.json"],
         "does not exist"),
        (["plan", "--terrain", "rigid"], "--height"),
        (["sweep", "--terrain", "rigid", "--heights", "0.1:0.03:0.01"], "START:STOP:STEP"),
        (["sweep", "--terrain", "rigid", "--heights", "0.03:0.1"], "START:STOP:STEP"),
        (["sweep", "--terrain", "rigid", "--heights", "0.03,-0.04"], "> 0 m"),
        (["sweep", "--terrain", "rigid", "--heights", "0.001:1:0.0001"], "too many"),
        (["bench", "plan", "--terrain", "mud"], "unknown terrain 'mud'"),
        (["bench", "plan", "--repeats", "0"], "must be in [1, 1000]"),
        (["bench", "plan", "--compare", "/no/such/tree"], "is not a source tree"),
    ],
)
def test_bad_input_exits_2_with_a_clear_message(capsys, tmp_path, argv, message):
    out_file = tmp_path / "plan.json"
    if argv[0] == "plan" and "--out" not in argv:
        argv = [*argv, "--out", str(out_file)]  # must stay unwritten
    with pytest.raises(SystemExit) as exc_info:
        code = main(argv)
        raise SystemExit(code)
    _, err = capsys.readouterr()
    assert exc_info.value.code == 2
    assert message in err, err
    assert not out_file.exists()


def test_unreachable_target_exits_1(cli, tmp_path):
    from terrain_jump.planning.service import PlanningService

    service = PlanningService(params_dir=default_params_dir(), default_terrain="rigid",
                              cache_dir=tmp_path / "cache")
    service.cache_for("rigid", 31).store_reachable(0.005, 0.2)
    out_file = tmp_path / "never.json"
    code, out, _ = cli("plan", "--terrain", "rigid", "--height", "0.5", "--out",
                       str(out_file))
    assert code == 1
    assert "outside the reachable range on rigid: 5.0 to 200.0 mm" in out
    assert not out_file.exists()


def test_sweep_json_table_and_plans(cli, tmp_path):
    code, out, err = cli("sweep", "--terrain", "rigid", "--heights", "0.04,0.05",
                         "--json", "--out-dir", str(tmp_path), "--plot", str(tmp_path / "s.png"))
    assert code == 0
    data = json.loads(out)
    assert [r["target_apex_height_m"] for r in data["plans"]] == [0.04, 0.05]
    assert all(r["success"] for r in data["plans"]) and data["failed"] == 0
    assert "[up 1/2]" in err and "[down 1/2]" in err  # progress on stderr, both passes
    assert sorted(p.name for p in tmp_path.glob("*.json")) == ["rigid_40.0mm.json",
                                                              "rigid_50.0mm.json"]
    assert (tmp_path / "s.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    "spec, expected",
    [
        ("0.03:0.05:0.01", [0.03, 0.04, 0.05]),
        ("0.03:0.10:0.005", [round(0.03 + 0.005 * k, 6) for k in range(15)]),
        ("0.06", [0.06]),
        ("0.04,0.06", [0.04, 0.06]),
    ],
)
def test_height_specs(spec, expected):
    assert parse_heights(spec) == pytest.approx(expected)


def test_every_subcommand_has_help(capsys):
    for argv in (["plan", "-h"], ["sweep", "-h"], ["bench", "plan", "-h"], ["simulate", "-h"]):
        with pytest.raises(SystemExit) as exc_info:
            main(argv)
        assert exc_info.value.code == 0
        assert "usage: terrain-jump" in capsys.readouterr().out


def test_planner_works_without_ros(tmp_path):
    """The core plans with no rclpy importable (TOWR-style split)."""
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['rclpy'] = None\n"
        "from terrain_jump.params import load_model_params\n"
        "from terrain_jump.planning.planner import plan_jump\n"
        "o = plan_jump(load_model_params('rigid'), 0.05)\n"
        "print(o.success)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=120, check=False)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "True"
