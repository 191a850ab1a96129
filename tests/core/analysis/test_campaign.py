"""The campaign as data: jobs, the fast runner, the journal (resume, interruption),
statistics, outputs, and the same results serially, over processes and on Dask."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from terrain_jump.analysis.campaign import (
    JOURNAL_NAME,
    CampaignError,
    CampaignSpec,
    FastRunner,
    Job,
    JumpRecord,
    execute_jobs,
    run_campaign,
    summarise,
    write_outputs,
)
from terrain_jump.simulation.mismatch import parse_mismatch

MISMATCH = parse_mismatch({"terrain.b": {"uniform": [0.8, 1.2]},
                           "drive.position_gain_per_s": {"uniform": [0.9, 1.1]},
                           "camera_noise_m": 0.0005, "seed": 11})


@dataclass
class CountingRunner:
    """The fast runner, counting its jobs; raises KeyboardInterrupt at job ``stop_at``
    (as Ctrl-C would arrive between two jumps)."""

    inner: FastRunner = field(default_factory=FastRunner)
    stop_at: int | None = None
    calls: list[str] = field(default_factory=list)
    mode: str = "fast"

    def __call__(self, job: Job) -> JumpRecord:
        if self.stop_at is not None and len(self.calls) == self.stop_at:
            raise KeyboardInterrupt
        self.calls.append(job.job_id)
        return self.inner(job)


def test_every_combination_is_a_job_with_a_stable_id() -> None:
    spec = CampaignSpec(("rigid", "poppy_seeds"), ("rigid",), (0.04, 0.06, 0.08), repeats=2)
    jobs = spec.jobs()
    assert len(jobs) == 2 * 1 * 3 * 2
    assert len({j.job_id for j in jobs}) == len(jobs)
    assert jobs[0].job_id == "rigid-on-rigid-040.0mm-r0"
    assert jobs[-1].job_id == "poppy_seeds-on-rigid-080.0mm-r1"
    assert [j.job_id for j in spec.jobs()] == [j.job_id for j in jobs]


@pytest.mark.parametrize("kwargs, message", [
    ({"plan_terrains": ()}, "at least one of plan_terrains"),
    ({"heights_m": (0.04, 0.04)}, "lists a value twice"),
    ({"heights_m": (0.04, 0.04001)}, "round to the same 0.1 mm"),
    ({"heights_m": (-0.01,)}, "heights must be finite floats > 0"),
    ({"repeats": 0}, "repeats must be an integer in [1, 1000]"),
])
def test_a_bad_spec_is_refused(kwargs: dict, message: str) -> None:
    args = {"plan_terrains": ("rigid",), "exec_terrains": ("rigid",), "heights_m": (0.05,)}
    args.update(kwargs)
    with pytest.raises(CampaignError) as err:
        CampaignSpec(**args)
    assert message in str(err.value)


def test_an_interrupted_campaign_resumes_with_the_missing_jobs_only(tmp_path: Path) -> None:
    spec = CampaignSpec(("rigid",), ("rigid", "poppy_seeds"), (0.04, 0.05))
    first = CountingRunner(stop_at=2)
    with pytest.raises(KeyboardInterrupt):
        run_campaign(spec, tmp_path, runner=first)
    lines = (tmp_path / JOURNAL_NAME).read_text().splitlines()
    assert len(lines) == 2  # both finished jumps were journaled before the interruption
    # A torn line (the process killed mid-write) is cut off, not fatal.
    with open(tmp_path / JOURNAL_NAME, "a") as fh:
        fh.write('{"config": "abc", "rec')
    second = CountingRunner()
    result = run_campaign(spec, tmp_path, runner=second)
    assert len(second.calls) == 2 and set(second.calls).isdisjoint(first.calls)
    assert (result.ran, result.reused) == (2, 2)
    assert [r.job_id for r in result.records] == [j.job_id for j in spec.jobs()]
    # Nothing left to do; more heights run only the new jobs.
    third = CountingRunner()
    assert run_campaign(spec, tmp_path, runner=third).ran == 0 and not third.calls
    wider = CampaignSpec(("rigid",), ("rigid", "poppy_seeds"), (0.04, 0.05, 0.06))
    fourth = CountingRunner()
    run_campaign(wider, tmp_path, runner=fourth)
    assert sorted(fourth.calls) == ["rigid-on-poppy_seeds-060.0mm-r0", "rigid-on-rigid-060.0mm-r0"]


def test_a_journal_of_another_configuration_is_refused(tmp_path: Path) -> None:
    spec = CampaignSpec(("rigid",), ("rigid",), (0.04,))
    run_campaign(spec, tmp_path)
    other = CampaignSpec(("rigid",), ("rigid",), (0.04,), mismatch=MISMATCH)
    before = (tmp_path / JOURNAL_NAME).read_bytes()
    with pytest.raises(CampaignError, match="another campaign configuration"):
        run_campaign(other, tmp_path)
    assert (tmp_path / JOURNAL_NAME).read_bytes() == before


def test_a_job_that_raises_is_an_error_record_and_is_tried_again(tmp_path: Path) -> None:
    # poppy_seeds with phi scaled by 2 leaves its range: the runner raises for that job.
    bad = parse_mismatch({"terrain.phi": 2.0})
    spec = CampaignSpec(("rigid",), ("poppy_seeds",), (0.04,), mismatch=bad)
    result = run_campaign(spec, tmp_path)
    assert result.records[0].status == "error" and "volume_fraction" in result.records[0].message
    again = CountingRunner(inner=FastRunner(bad))
    run_campaign(spec, tmp_path, runner=again)
    assert again.calls == ["rigid-on-poppy_seeds-040.0mm-r0"]


def test_statistics_per_group_from_known_errors() -> None:
    def rec(target: float, achieved: float | None, exec_terrain: str = "rigid",
            status: str = "ok") -> JumpRecord:
        return JumpRecord(f"r-{target}-{achieved}-{exec_terrain}", "rigid", exec_terrain,
                          target, 0, status, "", achieved_apex_height_m=achieved)

    records = [rec(0.05, 0.052), rec(0.05, 0.049), rec(0.07, 0.074),
               rec(0.06, 0.03, "poppy_seeds"), rec(0.09, None, "poppy_seeds", "plan_failed")]
    groups = {g["group"]: g for g in summarise(records)}
    rigid = groups["rigid plan on rigid"]
    errors = [0.002, -0.001, 0.004]
    assert rigid["mean_error_m"] == pytest.approx(sum(errors) / 3)
    assert rigid["mae_m"] == pytest.approx((0.002 + 0.001 + 0.004) / 3)
    mean = sum(errors) / 3
    assert rigid["std_error_m"] == pytest.approx(
        (sum((e - mean) ** 2 for e in errors) / 2) ** 0.5)
    at_50 = rigid["per_height"][0]
    assert at_50["jumps"] == 2 and at_50["mean_achieved_apex_height_m"] == pytest.approx(0.0505)
    assert at_50["error_m"]["min"] == pytest.approx(-0.001)
    assert at_50["error_m"]["max"] == pytest.approx(0.002)
    control = groups["rigid plan on poppy_seeds"]
    assert (control["jumps"], control["measured"], control["failed"]) == (2, 1, 1)
    assert control["mean_ratio"] == pytest.approx(0.5)


def test_outputs_hold_the_jumps_list_and_the_figures(tmp_path: Path) -> None:
    spec = CampaignSpec(("rigid",), ("rigid", "poppy_seeds"), (0.05,), repeats=2,
                        mismatch=MISMATCH)
    result = run_campaign(spec, tmp_path)
    summary = write_outputs(result, tmp_path)
    data = json.loads((tmp_path / "summary.json").read_text())
    assert len(data["jumps"]) == 4
    for jump in data["jumps"]:
        for key in ("plan_terrain", "exec_terrain", "target_apex_height_m",
                    "achieved_apex_height_m", "predicted_apex_height_m", "bag", "status"):
            assert key in jump
        assert jump["bag"] == "" and jump["status"] == "ok"
        assert 0.8 <= jump["factors"]["terrain.drag_factor"] <= 1.2
    # The two repeats draw different worlds.
    on_rigid = [j for j in data["jumps"] if j["exec_terrain"] == "rigid"]
    assert on_rigid[0]["factors"] != on_rigid[1]["factors"]
    assert {g["group"] for g in data["groups"]} == {"rigid plan on rigid",
                                                   "rigid plan on poppy_seeds"}
    with open(tmp_path / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 and rows[0]["group"] == "rigid plan on rigid"
    for name in ("fig5_achieved_vs_target.png", "fig6_motor_trajectories.png",
                 "error_table.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "rigid plan on poppy_seeds" in (tmp_path / "error_table.md").read_text()
    assert str(tmp_path / "summary.json") in summary["files"]


@pytest.mark.slow
def test_processes_and_dask_give_the_serial_results() -> None:
    from dask.distributed import Client, LocalCluster

    spec = CampaignSpec(("rigid",), ("rigid", "poppy_seeds"), (0.05,), repeats=2,
                        mismatch=MISMATCH)
    runner = FastRunner(MISMATCH)
    jobs = spec.jobs()

    def results(records: object) -> dict[str, dict]:
        return {r.job_id: r.result_dict() for r in records}  # type: ignore[attr-defined]

    serial = results(execute_jobs(jobs, runner))
    assert len(serial) == 4 and all(r["status"] == "ok" for r in serial.values())
    assert results(execute_jobs(jobs, runner, workers=2)) == serial
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        assert results(execute_jobs(jobs, runner, scheduler=client)) == serial
        # By address, as --scheduler gives it.
        assert results(execute_jobs(jobs[:1], runner, scheduler=cluster.scheduler_address)
                       ) == {jobs[0].job_id: serial[jobs[0].job_id]}


@dataclass
class BagCheckingRunner(CountingRunner):
    """As a ROS runner: a record stands only while the file it names exists."""

    def __call__(self, job: Job) -> JumpRecord:
        record = super().__call__(job)
        bag = self.bag_dir / f"{job.job_id}.mcap"
        bag.write_bytes(b"bag")
        record.bag = str(bag)
        return record

    def record_is_complete(self, record: JumpRecord) -> bool:
        return Path(record.bag).is_file()

    bag_dir: Path = Path()


def test_a_runner_can_reject_a_journaled_record(tmp_path: Path) -> None:
    spec = CampaignSpec(("rigid",), ("rigid",), (0.04, 0.05))
    run_campaign(spec, tmp_path, runner=BagCheckingRunner(bag_dir=tmp_path))
    (tmp_path / "rigid-on-rigid-050.0mm-r0.mcap").unlink()  # a bag lost since
    again = BagCheckingRunner(bag_dir=tmp_path)
    result = run_campaign(spec, tmp_path, runner=again)
    assert again.calls == ["rigid-on-rigid-050.0mm-r0"]
    assert all(Path(r.bag).is_file() for r in result.records)


def test_batches_keep_the_jobs_of_one_plan_together() -> None:
    from terrain_jump.analysis.campaign import batches

    spec = CampaignSpec(("rigid", "poppy_seeds"), ("rigid", "poppy_seeds"), (0.04, 0.06),
                        repeats=5)
    jobs = spec.jobs()  # 40 jobs, 4 plans of 10 jobs each
    tasks = batches(jobs, workers=2)  # pieces of at most 40 / 8 = 5
    assert sorted(j.job_id for t in tasks for j in t) == sorted(j.job_id for j in jobs)
    assert all(len(t) <= 5 for t in tasks) and len(tasks) == 8
    for task in tasks:
        assert len({(j.plan_terrain, j.target_apex_height_m) for j in task}) == 1
    assert len(batches(jobs, workers=1000)) == len(jobs)  # one job each: nothing waits
