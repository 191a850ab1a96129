"""A jumping campaign as data: its jobs, a runner per job, a resumable journal, statistics.

The paper's experiment (section V, Fig. 5) is many jumps: plans made for one
terrain, executed on another, at several target apex heights. Here that is a
:class:`CampaignSpec` (plan terrains x exec terrains x heights x repeats, and an
optional model mismatch), expanded into :class:`Job` s with stable ids. A
:class:`JumpRunner` turns one job into one :class:`JumpRecord`; :class:`FastRunner`
does it in-process (the planner, then the simulator on the exec terrain's
parameters with the mismatch applied, no ROS); the ROS pipeline (planner, executor,
observer nodes, one bag per jump) is another runner with the same signature.

:func:`run_campaign` runs the jobs a journal (``jumps.jsonl`` in the output
directory, one JSON line per finished jump, flushed and synced) does not hold yet,
serially, over local processes or on a Dask cluster, so an interrupted campaign
loses only the jumps in flight, and a re-run does only what is missing. Every job
draws its mismatch and noise from a generator seeded by its id, so where it runs
does not change its result. :func:`summarise` gives the per-group statistics,
:func:`write_outputs` the CSV, the JSON and the figures.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from terrain_jump.errors import TerrainJumpError
from terrain_jump.files import atomic_write_text
from terrain_jump.params import ModelParams, load_model_params
from terrain_jump.planning.nlp import DEFAULT_NODES_PER_PHASE
from terrain_jump.planning.outcome import PlanOutcome, PlanStatus
from terrain_jump.planning.planner import plan_jump
from terrain_jump.planning.request import MAX_TIME_LIMIT_S
from terrain_jump.simulation.mismatch import MismatchSpec, apply_scale_factors
from terrain_jump.simulation.simulator import simulate

__all__ = [
    "JOURNAL_NAME", "STATUSES", "CampaignError", "CampaignResult", "CampaignSpec",
    "FastRunner", "Job", "JumpRecord", "JumpRunner", "Journal", "batches", "execute_jobs",
    "group_label", "run_batch", "run_campaign", "run_job_safely", "summarise",
    "write_outputs",
]

JOURNAL_NAME = "jumps.jsonl"
SUMMARY_JSON = "summary.json"
SUMMARY_CSV = "summary.csv"
FIGURE_ACHIEVED = "fig5_achieved_vs_target.png"
FIGURE_MOTOR = "fig6_motor_trajectories.png"
FIGURE_TABLE = "error_table.png"
TABLE_MD = "error_table.md"
# "ok": executed and measured; "plan_failed": no plan for the target (a final result);
# "error": the runner raised (not final: a re-run tries the job again).
STATUSES = ("ok", "plan_failed", "error")
MAX_JOBS = 100_000
CONNECT_TIMEOUT_S = 10.0  # to a Dask scheduler: then it is reported as unreachable
# The paper's control group (section V): rigid plans executed on poppy seeds,
# (target, achieved) apex [m]; drawn beside a campaign's own rigid-on-seeds jumps.
PAPER_CONTROL_M = ((0.06, 0.040), (0.09, 0.023))
TRAJECTORY_POINTS = 200  # samples of z_m - z_r kept per jump for the Fig. 6 panels
FORMAT = "terrain_jump.campaign/1"


class CampaignError(TerrainJumpError, ValueError):
    """A campaign that cannot run as asked (bad spec, an output directory of another one)."""


def group_label(plan_terrain: str, exec_terrain: str) -> str:
    """The name of an experimental group: ``<plan> plan on <exec>`` (the paper's three are
    rigid on rigid, poppy_seeds on poppy_seeds and rigid on poppy_seeds)."""
    return f"{plan_terrain} plan on {exec_terrain}"


# --- the campaign and its jobs -------------------------------------------------------------


@dataclass(frozen=True)
class Job:
    """One jump: a plan for ``plan_terrain`` to ``target_apex_height_m``, run on
    ``exec_terrain``; ``repeat`` counts identical requests (they differ by their draws)."""

    job_id: str
    plan_terrain: str
    exec_terrain: str
    target_apex_height_m: float
    repeat: int

    @property
    def group(self) -> str:
        """The experimental group, :func:`group_label`."""
        return group_label(self.plan_terrain, self.exec_terrain)

    def rng(self, seed: int) -> np.random.Generator:
        """The job's own generator: from the campaign seed and the job id only."""
        digest = hashlib.sha256(self.job_id.encode()).digest()
        return np.random.default_rng([seed, int.from_bytes(digest[:8], "little")])


def job_id(plan_terrain: str, exec_terrain: str, target_apex_height_m: float,
           repeat: int) -> str:
    """``<plan>-on-<exec>-<mm>mm-r<k>``: stable, readable, a valid file name."""
    return (f"{plan_terrain}-on-{exec_terrain}-{target_apex_height_m * 1e3:05.1f}mm-"
            f"r{repeat}")


@dataclass(frozen=True)
class CampaignSpec:
    """Every combination of plan terrain, exec terrain, height and repeat."""

    plan_terrains: tuple[str, ...]
    exec_terrains: tuple[str, ...]
    heights_m: tuple[float, ...]
    repeats: int = 1
    mismatch: MismatchSpec = field(default_factory=MismatchSpec)
    nodes_per_phase: int = DEFAULT_NODES_PER_PHASE
    params_dir: str | None = None

    def __post_init__(self) -> None:
        for name in ("plan_terrains", "exec_terrains", "heights_m"):
            values = getattr(self, name)
            if not values:
                raise CampaignError(f"a campaign needs at least one of {name}")
            if len(set(values)) != len(values):
                raise CampaignError(f"{name} lists a value twice: {list(values)}")
        if any(not (isinstance(h, float) and math.isfinite(h) and h > 0.0)
               for h in self.heights_m):
            raise CampaignError(f"heights must be finite floats > 0 m, got {self.heights_m}")
        if len({round(h * 1e4) for h in self.heights_m}) != len(self.heights_m):
            raise CampaignError("two heights round to the same 0.1 mm (job ids would clash)")
        if isinstance(self.repeats, bool) or not isinstance(self.repeats, int) or not (
                1 <= self.repeats <= 1000):
            raise CampaignError(f"repeats must be an integer in [1, 1000], got {self.repeats}")
        count = len(self.plan_terrains) * len(self.exec_terrains) * len(self.heights_m) * (
            self.repeats)
        if count > MAX_JOBS:
            raise CampaignError(f"{count} jumps is more than a campaign holds ({MAX_JOBS})")

    def jobs(self) -> list[Job]:
        """Every job, in a fixed order (plan terrain, exec terrain, height, repeat)."""
        return [
            Job(job_id(p, e, h, k), p, e, h, k)
            for p in self.plan_terrains for e in self.exec_terrains
            for h in self.heights_m for k in range(self.repeats)
        ]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (what the summary records)."""
        return {
            "plan_terrains": list(self.plan_terrains), "exec_terrains": list(self.exec_terrains),
            "heights_m": list(self.heights_m), "repeats": self.repeats,
            "mismatch": self.mismatch.to_dict(), "nodes_per_phase": self.nodes_per_phase,
        }

    def config_key(self, mode: str) -> str:
        """Hash of what decides a job's result besides the job itself: the mismatch, the
        node count, the run mode and every terrain's parameter values. A journal's lines
        are reused only under the same key."""
        terrains = sorted(set(self.plan_terrains) | set(self.exec_terrains))
        data = {
            "mode": mode, "mismatch": self.mismatch.to_dict(), "nodes": self.nodes_per_phase,
            "params": {t: load_model_params(t, self.params_dir).fingerprint() for t in terrains},
        }
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


# --- one jump's result ---------------------------------------------------------------------


@dataclass
class JumpRecord:
    """What one jump gave. Heights in metres; ``achieved_apex_height_m`` is the measured
    apex (with the camera noise of the mismatch), ``true_apex_height_m`` the simulated
    one; both None without a jump to measure. ``bag`` is empty in fast mode."""

    job_id: str
    plan_terrain: str
    exec_terrain: str
    target_apex_height_m: float
    repeat: int
    status: str
    message: str
    predicted_apex_height_m: float | None = None
    achieved_apex_height_m: float | None = None
    true_apex_height_m: float | None = None
    bag: str = ""
    factors: dict[str, float] = field(default_factory=dict)
    settled: bool | None = None
    wall_time_s: float = 0.0  # how long the job took (not part of the result)
    cpu_time_s: float = 0.0  # CPU time of its process meanwhile (steadier under load)
    trajectory: dict[str, list[float]] | None = None  # time_s, stroke_m (z_m - z_r)

    @property
    def group(self) -> str:
        """The experimental group, :func:`group_label`."""
        return group_label(self.plan_terrain, self.exec_terrain)

    @property
    def error_m(self) -> float | None:
        """Achieved minus target apex height, None without a measurement."""
        if self.achieved_apex_height_m is None:
            return None
        return self.achieved_apex_height_m - self.target_apex_height_m

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON (all fields)."""
        return asdict(self)

    def result_dict(self) -> dict[str, Any]:
        """The fields that make the result (no timing, no trajectory): equal for the same
        job wherever it ran."""
        data = self.to_dict()
        del data["wall_time_s"], data["cpu_time_s"], data["trajectory"]
        return data

    def summary_dict(self) -> dict[str, Any]:
        """One entry of the summary's ``jumps`` list."""
        data = self.to_dict()
        del data["trajectory"]
        data["group"] = self.group
        data["error_m"] = self.error_m
        return data

    @classmethod
    def from_dict(cls, data: Any) -> JumpRecord:
        """A record from :meth:`to_dict` output; CampaignError when it is not one."""
        if not isinstance(data, dict):
            raise CampaignError("a jump record must be a JSON object")
        names = set(cls.__dataclass_fields__)
        try:
            record = cls(**{k: v for k, v in data.items() if k in names})
        except TypeError as exc:
            raise CampaignError(f"not a jump record: {exc}") from None
        if record.status not in STATUSES:
            raise CampaignError(f"jump record {record.job_id!r}: unknown status "
                                f"{record.status!r}")
        return record


class JumpRunner(Protocol):
    """Runs one job. Must be picklable to run in worker processes or on a cluster.

    A runner may also define ``record_is_complete(record) -> bool``: a journaled record
    it rejects (the ROS runner: its bag is missing or torn) is run again on resume.
    """

    @property
    def mode(self) -> str:
        """"fast" or "ros": part of the journal's config key."""
        ...

    def __call__(self, job: Job) -> JumpRecord:
        """Run ``job``; a job that cannot give a result raises (recorded as "error")."""
        ...


def run_job_safely(runner: JumpRunner, job: Job) -> JumpRecord:
    """``runner(job)``, an exception turned into an "error" record (retried on re-run)."""
    start, start_cpu = time.perf_counter(), time.process_time()
    try:
        record = runner(job)
    except Exception as exc:  # a worker must report, not die: the campaign goes on
        record = JumpRecord(job.job_id, job.plan_terrain, job.exec_terrain,
                            job.target_apex_height_m, job.repeat, "error",
                            f"{type(exc).__name__}: {exc}",
                            wall_time_s=time.perf_counter() - start)
    if not record.cpu_time_s:
        record.cpu_time_s = time.process_time() - start_cpu
    return record


# --- the fast runner: planner and simulator in this process ------------------------------

# Per process: parameter sets and plans (a cold-started plan is a function of its
# parameters, target and node count, so reusing one changes no result).
_PARAMS: dict[tuple[str, str | None], ModelParams] = {}
_PLANS: dict[tuple[str, float, int], PlanOutcome] = {}
_MAX_CACHED_PLANS = 256


def _params(terrain: str, params_dir: str | None) -> ModelParams:
    key = (terrain, params_dir)
    if key not in _PARAMS:
        _PARAMS[key] = load_model_params(terrain, params_dir)
    return _PARAMS[key]


def _plan(params: ModelParams, target_m: float, nodes: int) -> PlanOutcome:
    key = (params.fingerprint(), target_m, nodes)
    if key not in _PLANS:
        if len(_PLANS) >= _MAX_CACHED_PLANS:
            _PLANS.pop(next(iter(_PLANS)))
        # Cold start always (the paper's zeros): a warm start from whatever this process
        # solved before would make the result depend on the order the jobs ran in. The
        # largest time limit: IPOPT's is wall-clock, so a tight one on a loaded machine
        # would make a result depend on the machine.
        outcome = plan_jump(params, target_m, nodes_per_phase=nodes,
                            time_limit_s=MAX_TIME_LIMIT_S)
        if outcome.status is PlanStatus.TIME_LIMIT:  # not a result: tried again on re-run
            raise CampaignError(f"the plan for {target_m * 1e3:.1f} mm on "
                                f"{params.terrain.name} hit the {MAX_TIME_LIMIT_S:g} s time "
                                f"limit: {outcome.message}")
        _PLANS[key] = outcome
    return _PLANS[key]


def _stroke_trajectory(time_s: Any, stroke_m: Any, end_s: float | None) -> dict[str, list[float]]:
    t = np.asarray(time_s, dtype=float)
    s = np.asarray(stroke_m, dtype=float)
    if end_s is not None:
        keep = t <= end_s
        t, s = t[keep], s[keep]
    if len(t) > TRAJECTORY_POINTS:
        grid = np.linspace(t[0], t[-1], TRAJECTORY_POINTS)
        s, t = np.interp(grid, t, s), grid
    return {"time_s": [round(float(v), 6) for v in t],
            "stroke_m": [round(float(v), 7) for v in s]}


@dataclass(frozen=True)
class FastRunner:
    """Plan on the plan terrain's parameters, execute in the simulator (to rest) on the
    exec terrain's parameters scaled by the job's draw of the mismatch, measure the apex
    with the camera noise. No ROS, no bag."""

    mismatch: MismatchSpec = field(default_factory=MismatchSpec)
    nodes_per_phase: int = DEFAULT_NODES_PER_PHASE
    params_dir: str | None = None
    mode: str = "fast"

    def __call__(self, job: Job) -> JumpRecord:
        """Run one job (see the class)."""
        start = time.perf_counter()
        rng = job.rng(self.mismatch.seed)
        factors = self.mismatch.draw(rng)
        noise = float(rng.normal(0.0, 1.0))  # drawn always: same stream with or without noise
        outcome = _plan(_params(job.plan_terrain, self.params_dir),
                        job.target_apex_height_m, self.nodes_per_phase)
        if outcome.plan is None:
            return JumpRecord(job.job_id, job.plan_terrain, job.exec_terrain,
                              job.target_apex_height_m, job.repeat, "plan_failed",
                              outcome.message, factors=factors,
                              wall_time_s=time.perf_counter() - start)
        plan = outcome.plan
        world = apply_scale_factors(_params(job.exec_terrain, self.params_dir), factors)
        sim = simulate(world, plan.command(), until="rest")
        true_apex = sim.hop_height_m if sim.hop_height_m is not None else 0.0
        measured = true_apex + self.mismatch.camera_noise_m * noise
        end = sim.apex_time_s  # the launch, as the paper's Fig. 6 shows it
        trajectory = _stroke_trajectory(sim.time_s, sim.state("z_m") - sim.state("z_r"), end)
        return JumpRecord(
            job.job_id, job.plan_terrain, job.exec_terrain, job.target_apex_height_m,
            job.repeat, "ok", sim.message, factors=factors,
            predicted_apex_height_m=plan.predicted_apex_height_m,
            achieved_apex_height_m=measured, true_apex_height_m=true_apex,
            settled=sim.settled, wall_time_s=time.perf_counter() - start,
            trajectory=trajectory)


# --- the journal ---------------------------------------------------------------------------


class Journal:
    """``jumps.jsonl``: one line per finished job, ``{"config": key, "record": {...}}``.

    A line is written whole, flushed and synced before the next job's result is taken,
    so an interruption loses at most the line being written; a torn last line is cut
    off when the journal is opened. Lines of another configuration (another mismatch,
    other parameter values) make the directory unusable for this campaign.
    """

    def __init__(self, path: str | os.PathLike[str], config_key: str) -> None:
        self.path = Path(path)
        self.config_key = config_key
        self.records: dict[str, JumpRecord] = {}
        self._load()

    def _load(self) -> None:
        if not self.path.exists():
            return
        try:
            data = self.path.read_bytes()
        except OSError as exc:
            raise CampaignError(f"{self.path}: cannot read the journal: "
                                f"{exc.strerror or exc}") from None
        if data and not data.endswith(b"\n"):  # the tail of an interrupted write
            cut = data.rfind(b"\n") + 1
            with open(self.path, "r+b") as fh:
                fh.truncate(cut)
            data = data[:cut]
        for number, line in enumerate(data.decode("utf-8", "replace").splitlines(), 1):
            if not line.strip():
                continue
            try:
                entry = json.loads(line)
                key = entry["config"]
                record = JumpRecord.from_dict(entry["record"])
            except (ValueError, KeyError, TypeError, CampaignError) as exc:
                raise CampaignError(f"{self.path}:{number}: not a journal line ({exc}); "
                                    f"move the file away to start afresh") from None
            if key != self.config_key:
                raise CampaignError(
                    f"{self.path} holds jumps of another campaign configuration (another "
                    f"mismatch, node count, mode or parameter values); use another output "
                    f"directory or remove it")
            self.records[record.job_id] = record  # a later line (a retried job) wins

    def done(self, job: Job, complete: Callable[[JumpRecord], bool] | None = None) -> bool:
        """True when the job has a final result (anything but "error") that
        ``complete`` (when given) accepts: a ROS runner checks that the jump's bag
        is still there and whole."""
        record = self.records.get(job.job_id)
        if record is None or record.status == "error":
            return False
        return complete is None or complete(record)

    def append(self, record: JumpRecord) -> None:
        """Write one record durably."""
        line = json.dumps({"config": self.config_key, "record": record.to_dict()})
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "a", encoding="utf-8") as fh:
            fh.write(line + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        self.records[record.job_id] = record


# --- running the jobs ----------------------------------------------------------------------


def execute_jobs(jobs: Sequence[Job], runner: JumpRunner, *, workers: int = 1,
                 scheduler: Any = None) -> Iterator[JumpRecord]:
    """Run ``jobs``, yielding each record as it finishes (in finishing order).

    ``scheduler``: a dask.distributed scheduler address or Client, the jobs then run on
    that cluster; else ``workers`` > 1 local processes, else serially here. A job's
    result does not depend on which of these ran it. Off this process the jobs go in
    batches of one plan (:func:`batches`), so a worker solves each plan once.
    """
    if not jobs:
        return
    if scheduler is not None:
        yield from _on_dask(jobs, runner, scheduler)
    elif workers > 1 and len(jobs) > 1:
        yield from _on_processes(jobs, runner, min(workers, len(jobs)))
    else:
        for job in jobs:
            yield run_job_safely(runner, job)


def batches(jobs: Sequence[Job], workers: int) -> list[list[Job]]:
    """``jobs`` split into tasks for ``workers``: the jobs of one plan (plan terrain and
    target) together, in pieces small enough to give each worker about four tasks, so
    that no worker waits while another runs a long batch."""
    by_plan: dict[tuple[str, float], list[Job]] = {}
    for job in jobs:
        by_plan.setdefault((job.plan_terrain, job.target_apex_height_m), []).append(job)
    size = max(1, math.ceil(len(jobs) / (4 * max(1, workers))))
    return [group[i:i + size] for group in by_plan.values()
            for i in range(0, len(group), size)]


def run_batch(runner: JumpRunner, jobs: Sequence[Job]) -> list[JumpRecord]:
    """:func:`run_job_safely` of each job in turn (one task of a worker)."""
    return [run_job_safely(runner, job) for job in jobs]


def _on_processes(jobs: Sequence[Job], runner: JumpRunner, workers: int) -> Iterator[JumpRecord]:
    # spawn: workers start clean (no threads or CasADi state copied from this process).
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"))
    try:
        pending = {pool.submit(run_batch, runner, batch) for batch in batches(jobs, workers)}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                yield from future.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _on_dask(jobs: Sequence[Job], runner: JumpRunner, scheduler: Any) -> Iterator[JumpRecord]:
    from dask.distributed import Client, as_completed

    own = not isinstance(scheduler, Client)
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT_S) if own else scheduler
    except (OSError, TimeoutError, ValueError) as exc:
        raise CampaignError(f"cannot connect to the Dask scheduler {scheduler!r}: "
                            f"{exc}") from None
    try:
        threads = sum(client.nthreads().values()) or 1
        futures = [client.submit(run_batch, runner, batch, pure=False)
                   for batch in batches(jobs, threads)]
        try:
            for future in as_completed(futures):
                yield from future.result()
        finally:
            client.cancel(futures)
    finally:
        if own:
            client.close()


@dataclass
class CampaignResult:
    """The campaign's records (in job order), and how many jobs ran now or were reused."""

    spec: CampaignSpec
    records: list[JumpRecord]
    ran: int
    reused: int

    @property
    def failed(self) -> list[JumpRecord]:
        """Records that are not "ok"."""
        return [r for r in self.records if r.status != "ok"]


def run_campaign(spec: CampaignSpec, out_dir: str | os.PathLike[str], *,
                 runner: JumpRunner | None = None, workers: int = 1, scheduler: Any = None,
                 progress: Callable[[int, int, JumpRecord], None] | None = None
                 ) -> CampaignResult:
    """Run the jobs of ``spec`` the journal in ``out_dir`` does not hold yet.

    ``progress(done, total, record)`` is called after each finished job (its record
    already in the journal). Returns every job's record, reused or new.
    """
    if runner is None:
        runner = FastRunner(spec.mismatch, spec.nodes_per_phase, spec.params_dir)
    out = Path(out_dir)  # created by the first journal line: a run that fails at once
    journal = Journal(out / JOURNAL_NAME, spec.config_key(runner.mode))
    jobs = spec.jobs()
    # A runner may say whether a journaled record still stands (its bag complete).
    complete = getattr(runner, "record_is_complete", None)
    todo = [job for job in jobs if not journal.done(job, complete)]
    reused = len(jobs) - len(todo)
    done = reused
    for record in execute_jobs(todo, runner, workers=workers, scheduler=scheduler):
        journal.append(record)
        done += 1
        if progress is not None:
            progress(done, len(jobs), record)
    return CampaignResult(spec, [journal.records[j.job_id] for j in jobs], len(todo), reused)


# --- statistics ----------------------------------------------------------------------------


def _stats(values: Sequence[float]) -> dict[str, float | None]:
    if not values:
        return {"mean": None, "std": None}
    array = np.asarray(values, dtype=float)
    return {"mean": float(np.mean(array)),
            "std": float(np.std(array, ddof=1)) if len(array) > 1 else 0.0}


def _distribution(values: Sequence[float]) -> dict[str, float] | None:
    if not values:
        return None
    p5, p25, p50, p75, p95 = np.percentile(np.asarray(values, dtype=float), [5, 25, 50, 75, 95])
    return {"min": float(min(values)), "p5": float(p5), "p25": float(p25),
            "median": float(p50), "p75": float(p75), "p95": float(p95),
            "max": float(max(values))}


def summarise(records: Iterable[JumpRecord]) -> list[dict[str, Any]]:
    """Per experimental group: counts, mean and std of the apex error, the mean absolute
    error and its std (how the paper reports it: 3.9 +/- 2.1 mm), the mean achieved /
    target ratio, and per target height the achieved apex and the distribution of the
    error (its spread under a mismatch)."""
    groups: dict[tuple[str, str], list[JumpRecord]] = {}
    for record in records:
        groups.setdefault((record.plan_terrain, record.exec_terrain), []).append(record)
    rows = []
    for (plan_terrain, exec_terrain), members in groups.items():
        measured = [r for r in members if r.error_m is not None]
        errors = [r.error_m for r in measured if r.error_m is not None]
        absolute = [abs(e) for e in errors]
        err, mae = _stats(errors), _stats(absolute)
        ratios = [r.achieved_apex_height_m / r.target_apex_height_m for r in measured
                  if r.achieved_apex_height_m is not None]
        per_height = []
        for target in sorted({r.target_apex_height_m for r in members}):
            at = [r for r in measured if r.target_apex_height_m == target]
            achieved = [r.achieved_apex_height_m for r in at
                        if r.achieved_apex_height_m is not None]
            stats = _stats(achieved)
            per_height.append({
                "target_apex_height_m": target, "jumps": len(at),
                "mean_achieved_apex_height_m": stats["mean"],
                "std_achieved_apex_height_m": stats["std"],
                "error_m": _distribution([a - target for a in achieved]),
            })
        rows.append({
            "group": group_label(plan_terrain, exec_terrain), "plan_terrain": plan_terrain,
            "exec_terrain": exec_terrain, "jumps": len(members), "measured": len(measured),
            "failed": len(members) - len(measured),
            "mean_error_m": err["mean"], "std_error_m": err["std"],
            "mae_m": mae["mean"], "abs_error_std_m": mae["std"],
            "mean_ratio": float(np.mean(ratios)) if ratios else None,
            "error_distribution_m": _distribution(errors),
            "per_height": per_height,
        })
    return rows


# --- outputs -------------------------------------------------------------------------------

CSV_COLUMNS = ("job_id", "group", "plan_terrain", "exec_terrain", "target_apex_height_m",
               "repeat", "status", "predicted_apex_height_m", "achieved_apex_height_m",
               "true_apex_height_m", "error_m", "bag", "settled", "factors", "message")


def _csv(records: Sequence[JumpRecord]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for r in records:
        data = r.summary_dict()
        data["factors"] = json.dumps(r.factors, sort_keys=True) if r.factors else ""
        writer.writerow(["" if data[c] is None else data[c] for c in CSV_COLUMNS])
    return buffer.getvalue()


def _mm(value: float | None, digits: int = 1) -> str:
    return "-" if value is None else f"{value * 1e3:.{digits}f}"


def error_table(groups: Sequence[dict[str, Any]]) -> list[list[str]]:
    """The error-by-group table (header first): what the paper's Fig. 5 caption reports."""
    rows = [["group", "jumps", "failed", "mean error mm", "MAE mm (+/- std)", "achieved/target"]]
    for g in groups:
        ratio = "-" if g["mean_ratio"] is None else f"{g['mean_ratio'] * 100:.0f} %"
        rows.append([g["group"], str(g["jumps"]), str(g["failed"]),
                     f"{_mm(g['mean_error_m'])} +/- {_mm(g['std_error_m'])}",
                     f"{_mm(g['mae_m'])} +/- {_mm(g['abs_error_std_m'])}", ratio])
    return rows


def _markdown(rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0])]
    lines += ["| " + " | ".join(row) + " |" for row in rows[1:]]
    return "\n".join(lines) + "\n"


def write_outputs(result: CampaignResult, out_dir: str | os.PathLike[str], *,
                  figures: bool = True) -> dict[str, Any]:
    """Write summary.json (``campaign``, ``jumps``, ``groups``), summary.csv, the error
    table (Markdown) and, with ``figures``, the Fig. 5 and Fig. 6 panels and the table
    as a PNG. Returns the summary written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    groups = summarise(result.records)
    jumps = [r.summary_dict() for r in result.records]
    summary: dict[str, Any] = {
        "format": FORMAT, "campaign": result.spec.to_dict(),
        "jumps": jumps,
        "groups": groups, "ran": result.ran, "reused": result.reused,
    }
    atomic_write_text(out / SUMMARY_JSON, json.dumps(summary, indent=1) + "\n")
    atomic_write_text(out / SUMMARY_CSV, _csv(result.records))
    table = error_table(groups)
    atomic_write_text(out / TABLE_MD, _markdown(table))
    files = [SUMMARY_JSON, SUMMARY_CSV, TABLE_MD]
    if figures:
        from terrain_jump.plots.campaign import (
            plot_achieved_vs_target,
            plot_motor_trajectories,
            plot_table,
        )

        groups_run = {(r.plan_terrain, r.exec_terrain) for r in result.records}
        reference = ({"paper: rigid plans on poppy seeds (measured)": PAPER_CONTROL_M}
                     if ("rigid", "poppy_seeds") in groups_run else None)
        plot_achieved_vs_target(jumps, out / FIGURE_ACHIEVED, reference=reference)
        trajectories: dict[str, list[tuple[float, list[float], list[float]]]] = {}
        for r in result.records:
            # Fig. 6: each plan executed on its own terrain, the first repeat.
            if r.trajectory and r.exec_terrain == r.plan_terrain and r.repeat == 0:
                trajectories.setdefault(r.plan_terrain, []).append(
                    (r.target_apex_height_m, r.trajectory["time_s"], r.trajectory["stroke_m"]))
        if trajectories:
            plot_motor_trajectories(trajectories, out / FIGURE_MOTOR)
            files.append(FIGURE_MOTOR)
        plot_table(table, out / FIGURE_TABLE)
        files += [FIGURE_ACHIEVED, FIGURE_TABLE]
    summary["files"] = [str(out / f) for f in files]
    return summary
