"""The paper's results (section V, Fig. 5) in simulation, mismatch off.

Terrain-aware plans hit their targets on poppy seeds (the paper: 3.9 +/- 2.1 mm),
rigid plans on rigid ground too (3.4 +/- 1.5 mm); rigid plans executed on poppy seeds
fall far short (the paper: 60 -> 40 mm, 90 -> 23 mm). The simulator is the planner's
own model here, so the first two bounds are tighter than the paper's measurements
(2 mm), and the third asks only for the paper's qualitative claim: under 80 % of the
target from 60 mm up.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from terrain_jump.analysis.campaign import CampaignSpec, run_campaign, summarise

HEIGHTS_M = (0.04, 0.06, 0.08)
CONTROL_HEIGHTS_M = (0.06, 0.08, 0.09)


@pytest.fixture(scope="module")
def groups(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    out: Path = tmp_path_factory.mktemp("paper")
    records = []
    for terrain in ("rigid", "poppy_seeds"):
        spec = CampaignSpec((terrain,), (terrain,), HEIGHTS_M)
        records += run_campaign(spec, out / terrain).records
    control = CampaignSpec(("rigid",), ("poppy_seeds",), CONTROL_HEIGHTS_M)
    records += run_campaign(control, out / "control").records
    return {g["group"]: g for g in summarise(records)}


@pytest.mark.slow
@pytest.mark.parametrize("terrain", ["poppy_seeds", "rigid"])
def test_plans_hit_their_targets_on_their_own_terrain(groups: dict, terrain: str) -> None:
    group = groups[f"{terrain} plan on {terrain}"]
    assert group["measured"] == len(HEIGHTS_M)
    assert group["mae_m"] < 0.002


@pytest.mark.slow
def test_rigid_plans_fall_far_short_on_poppy_seeds(groups: dict) -> None:
    group = groups["rigid plan on poppy_seeds"]
    assert group["measured"] == len(CONTROL_HEIGHTS_M)
    for row in group["per_height"]:
        assert row["mean_achieved_apex_height_m"] < 0.8 * row["target_apex_height_m"]
