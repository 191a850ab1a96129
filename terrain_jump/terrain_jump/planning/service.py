"""The planning service: what the /plan_jump node wraps, free of ROS.

It turns a request (target, terrain, options; 0 / empty meaning "default")
into a response (status, message, plan), never raising for a bad request.
It owns the parameter sets of the known terrains, their solution caches (warm
starts) and reachable ranges, and serialises solves (IPOPT solvers are not
shared between threads).
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from terrain_jump.errors import ParameterError, TerrainJumpError
from terrain_jump.params import ModelParams, load_model_params, terrain_names
from terrain_jump.plan import Plan
from terrain_jump.planning import continuation, nlp
from terrain_jump.planning.outcome import PlanOutcome, PlanStatus
from terrain_jump.planning.planner import Neighbour, out_of_range, plan_jump
from terrain_jump.planning.request import (
    DEFAULT_TIME_LIMIT_S,
    MAX_NODES,
    MIN_NODES,
    PlanRequest,
    RequestError,
    ResolvedRequest,
)
from terrain_jump.planning.solution_cache import SolutionCache, default_cache_dir

__all__ = ["PlanRequest", "PlanResponse", "PlanningService"]

PREFILL_STEP_M = 0.005
# Failures after which the target itself may be the cause (not the clock): a failed
# direct attempt is followed by continuation along the range search's grid, and the
# message names the unknown reachable range.
_MAYBE_UNREACHABLE = frozenset({PlanStatus.SOLVER_FAILED, PlanStatus.VERIFICATION_FAILED})
# The direct attempt (from the nearest cached solution, or from zeros) is capped at
# this many iterations per solve: inside the range a cold start needs at most about
# 40 (rigid 5-202 mm, poppy seeds 5-100 mm) and a warm one fewer; a target that needs
# more is left to continuation, whose steps converge in a few.
DIRECT_MAX_ITER = 60
# Verified plans kept in memory per service, served again for an identical request.
_PLAN_MEMORY = 256


@dataclass
class PlanResponse:
    """Outcome of a request: a plan only when its status is PLANNED."""

    status: PlanStatus
    message: str
    plan: Plan | None = None
    total_time_s: float = 0.0
    iterations: int = 0  # IPOPT iterations of every solve the request ran (0: none ran)

    @property
    def success(self) -> bool:
        """True when the response carries a verified plan."""
        return self.status is PlanStatus.PLANNED


class PlanningService:
    """Plans jumps for the terrains of a params directory."""

    def __init__(
        self,
        *,
        params_dir: Path,
        default_terrain: str = "poppy_seeds",
        default_nodes_per_phase: int = nlp.DEFAULT_NODES_PER_PHASE,
        default_time_limit_s: float = DEFAULT_TIME_LIMIT_S,
        cache_dir: Path | None = None,
    ):
        self.params_dir = Path(params_dir)
        self.cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()
        known = self.known_terrains()
        if default_terrain not in known:
            raise ParameterError(
                f"default terrain {default_terrain!r} is not in {self.params_dir / 'terrains'}; "
                f"known terrains: {', '.join(known) or 'none'}"
            )
        if not MIN_NODES <= default_nodes_per_phase <= MAX_NODES:
            raise ParameterError(
                f"default nodes per phase must be in [{MIN_NODES}, {MAX_NODES}], "
                f"got {default_nodes_per_phase}"
            )
        if not (math.isfinite(default_time_limit_s) and default_time_limit_s > 0):
            raise ParameterError(f"default time limit must be > 0 s, got {default_time_limit_s}")
        self.default_terrain = default_terrain
        self.default_nodes = default_nodes_per_phase
        self.default_time_limit_s = default_time_limit_s
        self._params: dict[str, ModelParams] = {}
        self._caches: dict[tuple[str, int], SolutionCache] = {}
        self._plans: dict[tuple[str, int, float], Plan] = {}  # verified, for exact hits
        self._solve_lock = threading.Lock()  # one IPOPT solve at a time
        self._tables_lock = threading.Lock()  # guards _params and _caches

    # --- lookups --------------------------------------------------------

    def known_terrains(self) -> list[str]:
        """Terrain profile names available in the params directory."""
        return terrain_names(self.params_dir)

    def params_for(self, terrain: str) -> ModelParams:
        """The (cached) parameter set of a terrain; raises for an unknown or bad profile."""
        with self._tables_lock:
            if terrain not in self._params:
                self._params[terrain] = load_model_params(terrain, self.params_dir)
            return self._params[terrain]

    def cache_for(self, terrain: str, nodes: int) -> SolutionCache:
        """The solution cache of a terrain's parameter set and node count."""
        params = self.params_for(terrain)
        with self._tables_lock:
            key = (terrain, nodes)
            if key not in self._caches:
                structure = nlp.get_nlp(params, nodes).structure  # built once, then cached
                self._caches[key] = SolutionCache(self.cache_dir, params, nodes,
                                                  structure=structure)
            return self._caches[key]

    def reachable_range(
        self, terrain: str, nodes: int | None = None
    ) -> tuple[float, float] | None:
        """The cached reachable range of a terrain, or None if not computed yet."""
        return self.cache_for(terrain, nodes or self.default_nodes).load_reachable()

    def find_reachable_range(
        self,
        terrain: str,
        nodes: int | None = None,
        *,
        recompute: bool = False,
        progress: Callable[[str], None] | None = None,
        should_stop: Callable[[], bool] | None = None,
    ) -> tuple[float, float] | None:
        """The reachable range of a terrain: from the cache, or found (seconds) and cached.

        None when even the lowest hop has no plan, or when stopped.
        """
        nodes = nodes or self.default_nodes
        cache = self.cache_for(terrain, nodes)
        if not recompute:
            known = cache.load_reachable()
            if known is not None:
                return known
        return continuation.find_reachable_range(
            self.params_for(terrain), nodes_per_phase=nodes, cache=cache,
            progress=progress, should_stop=should_stop, solve_lock=self._solve_lock,
        )

    def known_range(
        self, terrain: str, nodes: int
    ) -> tuple[tuple[float, float] | None, int | None]:
        """The reachable range that applies to ``nodes`` and the node count it was found
        for: its own if cached, else that of the default node count (the NLP's
        discretisation moves the range little; a request above it is refused with a
        word that it is another node count's), else that of the nearest node count in
        use, else (None, None)."""
        with self._tables_lock:
            opened = (terrain, nodes) in self._caches
        # Opening a node count's cache builds its NLP (seconds at 201 nodes): not done
        # just to find that it has no range of its own on disk.
        if opened or self._range_on_disk(terrain, nodes):
            own = self.cache_for(terrain, nodes).load_reachable()
            if own is not None:
                return own, nodes
        if nodes != self.default_nodes:
            other = self.cache_for(terrain, self.default_nodes).load_reachable()
            if other is not None:
                return other, self.default_nodes
        with self._tables_lock:  # any other node count in use, the nearest first
            in_use = sorted((abs(n - nodes), n) for (t, n) in self._caches if t == terrain)
        for _, n in in_use:
            other = self.cache_for(terrain, n).load_reachable()
            if other is not None:
                return other, n
        return None, None

    def _range_on_disk(self, terrain: str, nodes: int) -> bool:
        """True when some cache directory of this parameter set and node count (of any
        formulation) holds a reachable range."""
        prefix = f"{terrain}-{self.params_for(terrain).fingerprint()}-n{nodes}"
        return any(self.cache_dir.glob(f"{prefix}/reachable.json")) or any(
            self.cache_dir.glob(f"{prefix}-*/reachable.json"))

    # --- planning -------------------------------------------------------

    def plan(
        self, request: PlanRequest, *, should_stop: Callable[[], bool] | None = None
    ) -> PlanResponse:
        """Serve one request; never raises for bad input. ``should_stop`` (asked at every
        IPOPT iteration) ends the solve early when it turns True (a node shutting down)."""
        start = time.perf_counter()
        try:
            response = self._plan(request, should_stop)
        except RequestError as exc:
            response = PlanResponse(exc.status, str(exc))
        except TerrainJumpError as exc:  # a broken parameter file, say: named in the message
            response = PlanResponse(PlanStatus.INTERNAL_ERROR, str(exc))
        except Exception as exc:  # a bug must not take the service down
            response = PlanResponse(PlanStatus.INTERNAL_ERROR,
                                    f"internal error while planning: {exc!r}")
        response.total_time_s = time.perf_counter() - start
        return response

    def resolve(self, request: PlanRequest) -> ResolvedRequest:
        """``request`` checked and with this service's defaults filled in; raises
        :class:`~terrain_jump.planning.request.RequestError` naming the field at fault."""
        return request.resolve(
            known_terrains=self.known_terrains(), default_terrain=self.default_terrain,
            default_nodes_per_phase=self.default_nodes,
            default_time_limit_s=self.default_time_limit_s,
        )

    def _plan(
        self, request: PlanRequest, should_stop: Callable[[], bool] | None = None
    ) -> PlanResponse:
        job = self.resolve(request)
        target, terrain, nodes = job.target_apex_height_m, job.terrain, job.nodes_per_phase
        params = self.params_for(terrain)
        reachable, known_at = self.known_range(terrain, nodes)
        refusal = out_of_range(params, target, reachable)
        if refusal is not None:  # refused at once: no waiting for the solve lock
            if known_at != nodes:
                refusal += (f"; that is the range at {known_at} nodes per phase, the one at "
                            f"{nodes} is not known yet: {_reach_hint(terrain, nodes)} finds it")
            return PlanResponse(PlanStatus.OUT_OF_RANGE, refusal)
        cache = self.cache_for(terrain, nodes)
        key = (terrain, nodes, target)
        if not job.cold_start:
            with self._tables_lock:
                known = self._plans.get(key)
            if known is not None:
                return _served(known)
        # Continuation never steps above the range's top (grid points there fail).
        top = reachable[1] if known_at == nodes and reachable is not None else None

        with self._solve_lock:
            near = None if job.cold_start else _cached_neighbour(cache, job)
            outcome = _run(params, job, None if near is None else near[0],
                           max_iter=DIRECT_MAX_ITER, should_stop=should_stop)
            iterations, via = outcome.iterations, ""
            stopped = should_stop is not None and should_stop()
            if (outcome.status in _MAYBE_UNREACHABLE and not stopped
                    and outcome.solve_time_s < job.time_limit_s):
                # Continuation along the range search's grid, with the whole budget: the
                # direct attempt's iterations (at most a few capped solves) come on top.
                chain = continuation.plan_by_continuation(
                    params, target, nodes_per_phase=nodes, cache=cache,
                    use_cache=not job.cold_start, top_m=top,
                    iteration_budget=continuation.REQUEST_ITERATION_BUDGET,
                    time_limit_s=job.time_limit_s, spent_s=outcome.solve_time_s)
                iterations += chain.iterations
                if chain.outcome is not None and chain.outcome.success:
                    outcome = chain.outcome
                    via = (f"; by continuation along the reach grid ({chain.steps} grid "
                           f"steps solved, {iterations} iterations in all)")
                else:  # the direct attempt's answer is about the target itself: kept
                    why = chain.message or (
                        "" if chain.outcome is None else chain.outcome.message)
                    via = f"; continuation did not reach it either: {why}"
        _store(cache, target, outcome)
        message = outcome.message + via
        if outcome.success and outcome.plan is not None:
            with self._tables_lock:
                self._remember(key, outcome.plan)
        if known_at != nodes and outcome.status in _MAYBE_UNREACHABLE:
            what = ("" if reachable is None else
                    f"; at {known_at} nodes per phase it is {reachable[0] * 1e3:.1f} to "
                    f"{reachable[1] * 1e3:.1f} mm")
            also = ", as does the planner node at start-up" if nodes == self.default_nodes else ""
            message += (f" (the reachable range on {terrain} at {nodes} nodes per phase is "
                        f"not known yet{what}: {_reach_hint(terrain, nodes)} finds it{also})")
        return PlanResponse(outcome.status, message, outcome.plan, iterations=iterations)

    def _remember(self, key: tuple[str, int, float], plan: Plan) -> None:
        """Keep a verified plan for an identical later request (oldest dropped first)."""
        self._plans.pop(key, None)
        self._plans[key] = plan
        while len(self._plans) > _PLAN_MEMORY:
            self._plans.pop(next(iter(self._plans)))

    # --- background work ------------------------------------------------

    def prefill_cache(
        self,
        *,
        progress: Callable[[str], None] | None = None,
        should_stop: Callable[[], bool] | None = None,
        terrains: list[str] | None = None,
    ) -> None:
        """Find each terrain's reachable range and fill its cache every 5 mm.

        Long (seconds per terrain): run it in a background thread. Each solve
        takes the solve lock, so requests are served in between.
        """
        for terrain in terrains or self.known_terrains():
            if should_stop is not None and should_stop():
                return
            try:
                params = self.params_for(terrain)
            except TerrainJumpError as exc:
                if progress is not None:
                    progress(f"skipping terrain {terrain!r}: {exc}")
                continue
            cache = self.cache_for(terrain, self.default_nodes)
            reachable = self.find_reachable_range(terrain, progress=progress,
                                                  should_stop=should_stop)
            if reachable is None:
                continue
            low, high = reachable
            done = {round(t, 5) for t in cache.targets()}
            heights = []
            h = max(0.01, round(low, 3))
            while h <= high + 1e-9:
                if round(h, 5) not in done:
                    heights.append(round(h, 5))
                h += PREFILL_STEP_M
            for target in heights:
                if should_stop is not None and should_stop():
                    return
                with self._solve_lock:
                    hit = cache.nearest(target)
                    outcome = plan_jump(
                        params, target, nodes_per_phase=self.default_nodes,
                        guess=None if hit is None else hit.guess,
                        hints=None if hit is None else hit.hints, should_stop=should_stop,
                    )
                _store(cache, target, outcome)
                if outcome.success and outcome.plan is not None:
                    with self._tables_lock:
                        self._remember((terrain, self.default_nodes, target), outcome.plan)
                if progress is not None:
                    progress(f"cache {terrain} {target * 1e3:.1f} mm: "
                             f"{'ok' if outcome.success else outcome.message}")


def _cached_neighbour(
    cache: SolutionCache, job: ResolvedRequest
) -> tuple[Neighbour, float] | None:
    """The cached solution nearest the request's target, to warm-start from, and its
    target [m]."""
    hit = cache.nearest(job.target_apex_height_m)
    if hit is None:
        return None
    return Neighbour(hit.guess, f"cache:{job.terrain}:{hit.target_m * 1e3:.1f}mm",
                     hit.hints), hit.target_m


def _run(params: ModelParams, job: ResolvedRequest, neighbour: Neighbour | None, *,
         max_iter: int, should_stop: Callable[[], bool] | None = None) -> PlanOutcome:
    """The planning pipeline for a resolved request, from ``neighbour`` or from zeros."""
    return plan_jump(
        params, job.target_apex_height_m, nodes_per_phase=job.nodes_per_phase,
        guess=None if neighbour is None else neighbour.guess,
        guess_id="" if neighbour is None else neighbour.source,
        time_limit_s=job.time_limit_s, max_iter=max_iter,
        hints=None if neighbour is None else neighbour.hints, should_stop=should_stop,
    )


def _reach_hint(terrain: str, nodes: int) -> str:
    """The command that finds the reachable range of a terrain at a node count."""
    return f"`terrain-jump reach --terrain {terrain} --nodes {nodes}`"


def _served(plan: Plan) -> PlanResponse:
    """An identical earlier request's verified plan, served again without a solve (a
    new id and stamp: it is a new answer; iterations and solve time 0)."""
    served = dataclasses.replace(
        plan, id=f"{plan.id.rsplit('-', 1)[0]}-{uuid.uuid4().hex[:8]}", iterations=0,
        solve_time_s=0.0, stamp_unix_s=time.time(),
        warm_start_from=f"cache:plan:{plan.id}")
    return PlanResponse(
        PlanStatus.PLANNED,
        f"planned {plan.target_apex_height_m * 1e3:.1f} mm on {plan.terrain}: served from "
        f"the cache (the verified plan of an identical request, predicted "
        f"{plan.predicted_apex_height_m * 1e3:.2f} mm), no solve", served)


def _store(cache: SolutionCache, target_m: float, outcome: PlanOutcome) -> None:
    """Keep a planned outcome's solution (and the hints it learnt) for warm starts."""
    if outcome.success and outcome.solution is not None:
        s = outcome.solution
        cache.store(target_m, (s.primal, s.lam_x, s.lam_g), s.objective, outcome.hints)
