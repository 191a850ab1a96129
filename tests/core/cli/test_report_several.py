"""``terrain-jump report`` over several jump bags and directories of bags: the target vs
achieved table, its JSON and figures, and bags that cannot be read among good ones.
The bags are real (written by the suite's JumpBagWriter) and hold synthetic jumps of a
known apex, so each row's error is known before the report computes it."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from core.bags.conftest import make_plan  # the tests' own helpers (pytest pythonpath)
from terrain_jump import topics
from terrain_jump.bags.messages import plan_cdr, rod_track_cdr
from terrain_jump.bags.writer import JumpBagWriter, suite_topics
from terrain_jump.observation.synthetic import SyntheticJump, synthetic_track

T0_NS = 1_797_000_000_000_000_000
#: The fit over 1000 Hz samples with 0.3 mm noise (the single-bag test's bound).
APEX_TOL_M = 0.0003


def write_jump(path: Path, *, plan_id: str, target_m: float, apex_m: float,
               flight: bool = True) -> None:
    """A jump bag: its plan (id, target) and a /rod_track of a jump rising ``apex_m``
    (no flight at all when ``flight`` is false: the rod stays at rest)."""
    plan = dataclasses.replace(make_plan(), id=plan_id, target_apex_height_m=target_m)
    jump = SyntheticJump(apex_rise_m=apex_m, takeoff_rise_m=0.012, rest_height_m=0.004)
    t, h = synthetic_track(jump, rate_hz=1000.0, noise_m=0.0003, seed=7)
    if not flight:
        h = np.full_like(h, 0.004)
    with JumpBagWriter(path, suite_topics()) as writer:
        writer.write(topics.JUMP_PLAN_TOPIC, plan_cdr(plan), T0_NS)
        for k in range(0, t.size, 20):
            writer.write(topics.ROD_TRACK_TOPIC,
                         rod_track_cdr(plan_id, T0_NS + k * 10**6, t[k:k + 20], h[k:k + 20]),
                         T0_NS + k * 10**6 + 1)


@pytest.fixture
def bags(tmp_path: Path) -> dict[str, Path]:
    """A directory of two bags (named so that sorting reverses the order they were made
    in), one bag on its own, a corrupt bag and a directory without bags."""
    jumps = tmp_path / "jumps"
    jumps.mkdir()
    write_jump(jumps / "b_jump", plan_id="plan-b", target_m=0.045, apex_m=0.040)
    write_jump(jumps / "a_jump", plan_id="plan-a", target_m=0.050, apex_m=0.050)
    (jumps / "notes").mkdir()  # not a bag: passed over inside a directory of bags
    (jumps / "notes" / "readme.txt").write_text("lab notes")
    write_jump(tmp_path / "single", plan_id="plan-c", target_m=0.030, apex_m=0.033)
    corrupt = tmp_path / "corrupt"
    write_jump(corrupt, plan_id="plan-x", target_m=0.05, apex_m=0.05)
    mcap = next(corrupt.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[:-200])
    (tmp_path / "empty").mkdir()
    return {"dir": jumps, "single": tmp_path / "single", "corrupt": corrupt,
            "empty": tmp_path / "empty", "missing": tmp_path / "missing"}


def test_several_bags_give_a_table_of_target_vs_achieved(cli, bags) -> None:
    code, out, err = cli("report", str(bags["dir"]), str(bags["single"]))
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].split()[:7] == ["plan", "terrain", "target", "predicted", "recorded",
                                    "re-detected", "error"]
    # the directory's bags sorted by name, then the bag given on its own
    assert [line.split()[0] for line in lines[1:4]] == ["plan-a", "plan-b", "plan-c"]
    row_b = lines[2].split()
    assert row_b[1] == "poppy_seeds" and row_b[2] == "45.00" and row_b[4] == "-"
    assert abs(float(row_b[5]) - 40.0) < APEX_TOL_M * 1e3
    assert abs(float(row_b[6]) - (-5.0)) < APEX_TOL_M * 1e3
    # errors 0, -5 and +3 mm: mean -0.67 mm, MAE 2.67 mm
    assert lines[4].startswith("3 of 3 bags analysed, 3 with a target: mean error -0.6")
    assert "MAE 2.6" in lines[4]
    assert err == ""


def test_several_bags_json_keeps_each_single_bag_object(cli, bags) -> None:
    code, out, err = cli("report", str(bags["dir"]), str(bags["corrupt"]),
                         str(bags["single"]), "--json")
    assert code == 0, err
    data = json.loads(out)
    jumps = {j["plan_id"]: j for j in data["jumps"]}
    assert list(jumps) == ["plan-a", "plan-b", "plan-c"]
    for plan_id, apex_m, target_m in (("plan-a", 0.05, 0.05), ("plan-b", 0.04, 0.045),
                                      ("plan-c", 0.033, 0.03)):
        entry = jumps[plan_id]
        assert abs(entry["apex_height_m"] - apex_m) < APEX_TOL_M
        assert entry["target_apex_height_m"] == target_m
        assert entry["achieved_minus_target_m"] == pytest.approx(
            entry["apex_height_m"] - target_m)
        assert entry["recorded_apex_height_m"] is None  # these bags have no /apex
        assert entry["track_samples"] > 0 and entry["fit_samples_used"] > 0
    errors = [j["achieved_minus_target_m"] for j in data["jumps"]]
    assert data["summary"]["mean_error_m"] == pytest.approx(np.mean(errors))
    assert data["summary"]["mean_abs_error_m"] == pytest.approx(np.mean(np.abs(errors)))
    assert data["summary"]["analysed"] == 3 and data["summary"]["failed"] == 1
    assert [f["bag"] for f in data["failed"]] == [str(bags["corrupt"])]
    assert data["failed"][0]["reason"] == "unreadable"
    assert "bag repair" in data["failed"][0]["error"]
    # the unreadable bag is named on stderr, one line with its reason
    assert err.count("\n") == 1 and str(bags["corrupt"]) in err and "bag repair" in err


def test_one_bag_keeps_todays_json_and_adds_the_jumps_list(cli, bags) -> None:
    code, out, err = cli("report", str(bags["single"]), "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["plan_id"] == "plan-c" and abs(data["apex_height_m"] - 0.033) < APEX_TOL_M
    assert len(data["jumps"]) == 1 and data["jumps"][0]["plan_id"] == "plan-c"
    assert data["jumps"][0]["apex_height_m"] == data["apex_height_m"]
    assert data["summary"]["analysed"] == 1 and data["failed"] == []


def test_bad_bags_among_good_ones_and_exit_codes(cli, bags, tmp_path: Path) -> None:
    still = tmp_path / "still"
    write_jump(still, plan_id="plan-s", target_m=0.05, apex_m=0.05, flight=False)
    code, out, err = cli("report", str(bags["missing"]), str(bags["empty"]), str(still),
                         str(bags["single"]))
    assert code == 0, err
    assert out.splitlines()[1].split()[0] == "plan-c"
    assert "1 of 4 bags analysed" in out
    errs = err.splitlines()
    assert len(errs) == 3
    assert str(bags["missing"]) in errs[0] and "no bag at" in errs[0]
    assert str(bags["empty"]) in errs[1] and "holds no bag" in errs[1]
    assert str(still) in errs[2] and "no apex in /rod_track" in errs[2]
    # none readable: exit 2; readable but no flight in any: exit 1
    code, out, err = cli("report", str(bags["missing"]), str(bags["corrupt"]))
    assert code == 2 and out == "" and "none of the 2 bags could be read" in err
    code, out, err = cli("report", str(still), str(bags["corrupt"]), "--json")
    assert code == 1 and out == "" and "no apex in any of the 2 bags" in err


def test_several_bags_plot_one_figure_per_jump(cli, bags, tmp_path: Path) -> None:
    figure = tmp_path / "out" / "fig.png"
    figure.parent.mkdir()
    code, out, err = cli("report", str(bags["dir"]), "--plot", str(figure), "--json")
    assert code == 0, err
    data = json.loads(out)
    made = [Path(j["plot"]) for j in data["jumps"]]
    assert made == [tmp_path / "out" / "fig_1.png", tmp_path / "out" / "fig_2.png"]
    for path in made:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not figure.exists()


def test_image_topic_mode_refuses_several_bags(cli, bags) -> None:
    code, out, err = cli("report", str(bags["single"]), str(bags["dir"]), "--image-topic",
                         "/cam", "--metres-per-pixel", "1e-3", "--zero-height-row", "100")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "--image-topic analyses one bag, 2 were given" in err
