"""The campaign's ROS runner: each job through the real pipeline, one bag per jump.

:class:`RosRunner` implements :class:`terrain_jump.analysis.campaign.JumpRunner`
(``mode`` "ros"). For a job it plans with ``/plan_jump`` on the job's plan terrain,
executes with ``/execute_jump`` (``allow_other_rig`` when the plan was made for
another terrain than the rig's: the paper's control group), and waits for the
observer's ``/apex`` and ``/jump_bag`` of that plan; the record's achieved apex is
the observer's fit, its ``bag`` the jump's bag.

The rig's terrain is the executor node's ``terrain`` parameter, so the runner
starts a sim suite (``terrain-jump launch sim`` as a child process, the launcher
supervising the three nodes) per exec terrain and per set of sim mismatch factors,
and stops it when the next job needs another one (jobs come ordered by exec
terrain within a plan terrain, so that is a few starts per campaign). The
mismatch's draw for the job becomes the sim rig's ``*_scale`` parameters
(:data:`terrain_jump.hardware.sim.MISMATCH_FACTORS`); a factor the rig has no
parameter for, and ``camera_noise_m`` (the rig's camera has its own pixel noise),
are refused before anything starts: :func:`check_mismatch`.

Jobs run serially here (one rig): the runner holds the suite's process and its
clients, so it is not for worker processes. ``close()`` stops the suite.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
import yaml

from terrain_jump import topics
from terrain_jump.analysis.campaign import TRAJECTORY_POINTS, CampaignError, Job, JumpRecord
from terrain_jump.bags.errors import BagError
from terrain_jump.bags.reader import bag_info, read_messages
from terrain_jump.errors import TerrainJumpError
from terrain_jump.hardware.sim import MISMATCH_FACTORS
from terrain_jump.params import load_model_params
from terrain_jump.simulation.mismatch import MismatchSpec, apply_scale_factors

__all__ = ["RosRunner", "check_mismatch", "measured_stroke", "sim_parameters"]

# Canonical mismatch key -> the sim rig's parameter that scales it.
_SIM_PARAMETER = {canonical: name for name, canonical in MISMATCH_FACTORS.items()}
SUITE_START_TIMEOUT_S = 120.0  # three node processes on a loaded 2-core machine
STOP_TIMEOUT_S = 60.0
OBSERVER_SETTLE_S = 2.0  # the observer's subscriptions matching the executor's topics
JUMP_TIMEOUT_S = 120.0  # a whole jump and its bag (a sim rig paced on the wall clock)
OBSERVER_WAIT_S = 10.0  # for /apex and /jump_bag after the result


def measured_stroke(bag: str | os.PathLike[str], end_s: float) -> dict[str, list[float]] | None:
    """The measured actuator stroke (z_m - z_r) of a jump's bag from /actuator_state,
    to ``end_s`` (the apex: the launch, as the paper's Fig. 6 shows it), thinned as the
    fast runner's; None when the bag has none."""
    times: list[float] = []
    strokes: list[float] = []
    try:
        for item in read_messages(bag, [topics.ACTUATOR_STATE_TOPIC]):
            times.extend(float(v) for v in item.message.time)
            strokes.extend(float(v) for v in item.message.actuator_position)
    except (BagError, OSError):
        return None
    if len(times) < 2:
        return None
    t = np.asarray(times)
    order = np.argsort(t, kind="stable")
    t, z = t[order], np.asarray(strokes)[order]
    keep = np.concatenate(([True], np.diff(t) > 0.0)) & (t <= end_s)
    t, z = t[keep], z[keep]
    if len(t) > TRAJECTORY_POINTS:
        grid = np.linspace(t[0], t[-1], TRAJECTORY_POINTS)
        z, t = np.interp(grid, t, z), grid
    return {"time_s": [round(float(v), 6) for v in t],
            "stroke_m": [round(float(v), 7) for v in z]}


def check_mismatch(mismatch: MismatchSpec) -> None:
    """CampaignError unless every factor of ``mismatch`` is one the sim rig can apply."""
    unsupported = [key for key, _ in mismatch.factors if key not in _SIM_PARAMETER]
    if unsupported:
        raise CampaignError(
            f"the ROS mode cannot apply the mismatch of {', '.join(unsupported)}: the sim "
            f"rig scales only {', '.join(sorted(_SIM_PARAMETER))}; run it with --fast")
    if mismatch.camera_noise_m:
        raise CampaignError("the ROS mode cannot apply camera_noise_m (the sim rig's camera "
                            "has its own pixel noise, executor parameter sim.camera_noise_px); "
                            "run it with --fast")


def sim_parameters(factors: dict[str, float], granular: bool) -> dict[str, float]:
    """The sim rig's ``*_scale`` parameters for one draw of factors (terrain factors
    left out on rigid ground, as :func:`apply_scale_factors` leaves them)."""
    return {_SIM_PARAMETER[key]: round(float(value), 12) for key, value in sorted(
        factors.items()) if granular or not key.startswith("terrain.")}


@dataclass
class RosRunner:
    """Runs jobs through a sim suite of its own (see the module)."""

    out_dir: Path
    domain: int
    mismatch: MismatchSpec = field(default_factory=MismatchSpec)
    nodes_per_phase: int = 0  # 0: the planner node's default
    params_dir: str | None = None
    realtime: bool = True  # the sim rig paced on the wall clock, as the suite ships it
    launch_stream: IO[str] | None = None  # where the launcher's lines go (default: a log)
    mode: str = "ros"
    _suite: subprocess.Popen[bytes] | None = field(default=None, init=False, repr=False)
    _suite_key: tuple[Any, ...] | None = field(default=None, init=False, repr=False)
    _clients: tuple[Any, Any] | None = field(default=None, init=False, repr=False)
    _log: Any = field(default=None, init=False, repr=False)
    suites_started: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        check_mismatch(self.mismatch)

    @property
    def bag_dir(self) -> Path:
        """Where the observer writes the jumps' bags."""
        return self.out_dir / "bags"

    # --- the suite -------------------------------------------------------------------
    def _override(self, exec_terrain: str, sim: dict[str, float]) -> str:
        executor: dict[str, Any] = {"terrain": exec_terrain,
                                    "sim": {"realtime": self.realtime, **sim}}
        if self.params_dir is not None:
            executor["params_dir"] = str(Path(self.params_dir).resolve())
        planner: dict[str, Any] = {}
        if self.params_dir is not None:
            planner["params_dir"] = str(Path(self.params_dir).resolve())
        data: dict[str, Any] = {
            "executor_node": {"ros__parameters": executor},
            "observer_node": {"ros__parameters": {"bag_dir": str(self.bag_dir.resolve())}},
        }
        if planner:
            data["planner_node"] = {"ros__parameters": planner}
        return yaml.safe_dump(data, sort_keys=False)

    def _ensure_suite(self, exec_terrain: str, sim: dict[str, float]) -> None:
        key = (exec_terrain, tuple(sorted(sim.items())))
        if self._suite is not None and self._suite_key == key and self._suite.poll() is None:
            return
        self._stop_suite()
        from terrain_jump.ros.clients import ExecuteJumpClient, PlanJumpClient

        logs = self.out_dir / "ros_logs"
        logs.mkdir(parents=True, exist_ok=True)
        self.bag_dir.mkdir(parents=True, exist_ok=True)
        override = logs / f"override_{self.suites_started}.yaml"
        override.write_text(self._override(exec_terrain, sim), encoding="utf-8")
        env = dict(os.environ, ROS_DOMAIN_ID=str(self.domain))
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        if self.launch_stream is None:
            self._log = open(logs / "launch.log", "ab")  # noqa: SIM115 (lives with the suite)
            out: Any = self._log
        else:
            out = self.launch_stream
        self._suite = subprocess.Popen(
            [sys.executable, "-m", "terrain_jump.cli", "launch", "sim", "--params",
             str(override), "--log-dir", str(logs)], env=env, stdout=out,
            stderr=subprocess.STDOUT)
        self._suite_key = key
        self.suites_started += 1
        planner = PlanJumpClient(node_name="campaign_planner_client", domain=self.domain)
        executor = ExecuteJumpClient(node_name="campaign_executor_client", domain=self.domain)
        self._clients = (planner, executor)

        def died() -> bool:
            return self._suite is None or self._suite.poll() is not None

        try:
            planner.wait_for_service(SUITE_START_TIMEOUT_S, should_stop=died)
            executor.wait_for_server(SUITE_START_TIMEOUT_S, should_stop=died)
            executor.wait_for_observer(SUITE_START_TIMEOUT_S, should_stop=died)
        except TerrainJumpError as exc:
            code = None if self._suite is None else self._suite.poll()
            self._stop_suite()
            raise CampaignError(f"the suite for {exec_terrain} did not come up "
                                f"({exc}; launcher exit {code}; logs in {logs})") from None
        time.sleep(OBSERVER_SETTLE_S)

    def _stop_suite(self) -> None:
        clients, self._clients = self._clients, None
        if clients is not None:
            for client in clients:
                client.close()
        suite, self._suite = self._suite, None
        self._suite_key = None
        if suite is not None and suite.poll() is None:
            suite.send_signal(signal.SIGINT)  # as Ctrl-C: the launcher stops its nodes
            try:
                suite.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                suite.kill()
                suite.wait()
        if self._log is not None:
            self._log.close()
            self._log = None

    def close(self) -> None:
        """Stop the suite (idempotent)."""
        self._stop_suite()

    def __enter__(self) -> RosRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- one job ---------------------------------------------------------------------
    def __call__(self, job: Job) -> JumpRecord:
        """Plan, execute and observe one job (see the module)."""
        start = time.perf_counter()
        rng = job.rng(self.mismatch.seed)
        factors = self.mismatch.draw(rng)  # the same draw as the fast runner's
        world = load_model_params(job.exec_terrain, self.params_dir)
        apply_scale_factors(world, factors)  # a draw out of range fails here, clearly
        self._ensure_suite(job.exec_terrain, sim_parameters(factors,
                                                            world.terrain.is_granular))
        assert self._clients is not None
        planner, executor = self._clients
        from terrain_jump.ros.clients import NoServiceError

        try:
            answer = planner.call(planner.request(job.target_apex_height_m, job.plan_terrain,
                                                  nodes_per_phase=self.nodes_per_phase),
                                  JUMP_TIMEOUT_S)
        except NoServiceError as exc:
            raise CampaignError(f"planning: {exc}") from None
        plan = answer.plan() if answer.success else None
        if plan is None:
            return JumpRecord(job.job_id, job.plan_terrain, job.exec_terrain,
                              job.target_apex_height_m, job.repeat, "plan_failed",
                              answer.message, factors=factors,
                              wall_time_s=time.perf_counter() - start)
        goal = executor.goal(answer.response.plan,
                             allow_other_rig=job.plan_terrain != job.exec_terrain)
        try:
            outcome = executor.execute(goal, JUMP_TIMEOUT_S, observer_wait_s=OBSERVER_WAIT_S)
        except NoServiceError as exc:
            raise CampaignError(f"executing: {exc}") from None
        if not outcome.success:
            raise CampaignError(f"the executor: {outcome.message}")
        if outcome.observed_apex is None or not outcome.bag:
            raise CampaignError(f"the observer announced no apex or no bag for {plan.id} "
                                f"(apex: {outcome.observed_apex is not None}, bag: "
                                f"{outcome.bag or 'none'})")
        return JumpRecord(
            job.job_id, job.plan_terrain, job.exec_terrain, job.target_apex_height_m,
            job.repeat, "ok", outcome.message, factors=factors,
            predicted_apex_height_m=plan.predicted_apex_height_m,
            achieved_apex_height_m=float(outcome.observed_apex.apex_height),
            true_apex_height_m=None, bag=str(outcome.bag),
            wall_time_s=time.perf_counter() - start,
            trajectory=measured_stroke(outcome.bag,
                                       float(outcome.observed_apex.apex_time)))

    def record_is_complete(self, record: JumpRecord) -> bool:
        """A journaled "ok" record stands while its bag is there and whole (a bag that
        was removed or torn: the jump runs again)."""
        if record.status != "ok":
            return True
        if not record.bag:
            return False
        try:
            bag_info(record.bag)
        except (BagError, OSError):
            return False
        return True
