"""`terrain-jump campaign` without --fast: the real pipeline end to end.

The command starts its own sim suite (planner, executor with the sim rig on poppy
seeds, observer writing a bag per jump) on a domain of this test, runs a 2-jump
campaign (granular plans on poppy seeds at 40 and 60 mm: the group that hits its
targets), and writes the summary; run again, it finds both jumps' bags and
re-runs nothing; with one bag removed, it re-runs that jump only.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("terrain_msgs.action")

from suite_support import TERRAIN_JUMP, bare_env, spare_domain  # noqa: E402
from terrain_jump.bags.reader import bag_info  # noqa: E402

TIMEOUT_S = 900  # a hang guard: two suite start-ups and two paced jumps
# The observer's apex against the target: the model's own group (granular plan on
# poppy seeds, no mismatch) lands within a millimetre or so; the camera's pixel
# noise and the fit's window add a fraction of one.
TOLERANCE_M = 3e-3


def own_domain() -> int:
    return spare_domain(4)


def campaign(out: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(TERRAIN_JUMP), "campaign", "--plan-terrains", "poppy_seeds", "--exec-terrains",
         "poppy_seeds", "--heights", "0.04,0.06", "--out", str(out), "--json"],
        capture_output=True, text=True, env=bare_env(own_domain()), timeout=TIMEOUT_S)


@pytest.mark.slow
@pytest.mark.timing  # real-time jumps on the sim rig: run alone
def test_a_ros_campaign_records_a_bag_per_jump_and_resumes(tmp_path: Path) -> None:
    out = tmp_path / "campaign"
    first = campaign(out)
    assert first.returncode == 0, first.stderr[-3000:]
    summary = json.loads(first.stdout)
    jumps = summary["jumps"]
    assert sorted(j["target_apex_height_m"] for j in jumps) == [0.04, 0.06]
    for jump in jumps:
        assert jump["status"] == "ok", jump
        assert jump["plan_terrain"] == jump["exec_terrain"] == "poppy_seeds"
        assert abs(jump["achieved_apex_height_m"] - jump["target_apex_height_m"]) < TOLERANCE_M
        bag = Path(jump["bag"])
        assert bag.is_dir() and bag.parent == out / "bags"
        info = bag_info(bag)  # whole, and the observer's record of this very jump
        assert info.jump["observed_apex_height_m"] == pytest.approx(
            jump["achieved_apex_height_m"])
        assert info.jump["target_apex_height_m"] == pytest.approx(jump["target_apex_height_m"])
    assert len({j["bag"] for j in jumps}) == 2
    # Fig. 6 from the measured stroke in the bags: the actuator extends in the launch.
    assert (out / "fig6_motor_trajectories.png").is_file()
    journal = [json.loads(line)["record"] for line in (out / "jumps.jsonl").open()]
    for record in journal:
        stroke = record["trajectory"]["stroke_m"]
        assert len(stroke) >= 10 and max(stroke) > 0.01
    # Resume: both bags are there, so nothing runs again (and no new bag appears).
    second = campaign(out)
    assert second.returncode == 0, second.stderr[-3000:]
    again = json.loads(second.stdout)
    assert (again["ran"], again["reused"]) == (0, 2)
    assert [j["bag"] for j in again["jumps"]] == [j["bag"] for j in jumps]
    assert len(list((out / "bags").iterdir())) == 2
    # A jump whose bag has gone is not complete: the next run does it again, only it.
    lost = Path(jumps[0]["bag"])
    shutil.rmtree(lost)
    third = campaign(out)
    assert third.returncode == 0, third.stderr[-3000:]
    redone = json.loads(third.stdout)
    assert (redone["ran"], redone["reused"]) == (1, 1)
    assert redone["jumps"][1]["bag"] == jumps[1]["bag"]
    assert Path(redone["jumps"][0]["bag"]).is_dir() and redone["jumps"][0]["bag"] != str(lost)
