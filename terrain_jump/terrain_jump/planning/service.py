"""The planning service: what the /plan_jump node wraps, free of ROS.

It turns a request (target, terrain, options; 0 / empty meaning "default")
into a response (success, message, plan), never raising for a bad request.
It owns the parameter sets of the known terrains, their solution caches (warm
starts) and reachable ranges, and serialises solves (IPOPT solvers are not
shared between threads).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from terrain_jump.errors import ParameterError, PlanningError, TerrainJumpError
from terrain_jump.params import ModelParams, load_model_params, terrain_names
from terrain_jump.plan import Plan
from terrain_jump.planning import continuation, nlp
from terrain_jump.planning.planner import (
    MAX_NODES,
    MIN_NODES,
    check_nodes,
    check_target,
    plan_jump,
)
from terrain_jump.planning.request import DEFAULT_TIME_LIMIT_S
from terrain_jump.planning.solution_cache import SolutionCache, default_cache_dir

PREFILL_STEP_M = 0.005


@dataclass(frozen=True)
class PlanRequest:
    """A planning request; 0 / empty fields take the service's defaults."""

    target_apex_height_m: float
    terrain: str = ""
    nodes_per_phase: int = 0
    cold_start: bool = False
    time_limit_s: float = 0.0


@dataclass
class PlanResponse:
    """Outcome of a request: a plan only when ``success``."""

    success: bool
    message: str
    plan: Plan | None = None
    total_time_s: float = 0.0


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

    # --- planning -------------------------------------------------------

    def plan(self, request: PlanRequest) -> PlanResponse:
        """Serve one request; never raises for bad input."""
        start = time.perf_counter()
        try:
            response = self._plan(request)
        except TerrainJumpError as exc:
            response = PlanResponse(False, str(exc))
        except Exception as exc:  # a bug must not take the service down
            response = PlanResponse(False, f"internal error while planning: {exc!r}")
        response.total_time_s = time.perf_counter() - start
        return response

    def _plan(self, request: PlanRequest) -> PlanResponse:
        target = request.target_apex_height_m
        check_target(target, name="target_apex_height")
        terrain = request.terrain or self.default_terrain
        known = self.known_terrains()
        if terrain not in known:
            raise PlanningError(f"unknown terrain {terrain!r}; known terrains: {', '.join(known)}")
        nodes = request.nodes_per_phase or self.default_nodes
        check_nodes(nodes, name="nodes_per_phase", hint=f" (0: default {self.default_nodes})")
        time_limit = request.time_limit_s or self.default_time_limit_s
        if not (math.isfinite(time_limit) and time_limit > 0.0):
            raise PlanningError(f"time_limit must be > 0 s (0: default), got {time_limit!r}")
        params = self.params_for(terrain)
        cache = self.cache_for(terrain, nodes)
        reachable = cache.load_reachable()
        if reachable is not None and not reachable[0] <= target <= reachable[1]:
            outcome = plan_jump(params, target, nodes_per_phase=nodes, reachable=reachable)
            return PlanResponse(False, outcome.message)
        guess = None
        guess_id = ""
        offset = 0.0
        if not request.cold_start:
            hit = cache.nearest(target)
            if hit is not None:
                guess, offset = hit.guess, hit.target_offset_m
                guess_id = f"cache:{terrain}:{hit.target_m * 1e3:.1f}mm"
        with self._solve_lock:
            outcome = plan_jump(
                params, target, nodes_per_phase=nodes, guess=guess, guess_id=guess_id,
                time_limit_s=time_limit, target_offset_m=offset,
            )
            if not outcome.success and guess is not None and "time limit" not in outcome.message:
                # the cached neighbour led nowhere: try from zeros once
                outcome = plan_jump(params, target, nodes_per_phase=nodes,
                                    time_limit_s=time_limit)
        if outcome.success and outcome.solution is not None:
            s = outcome.solution
            cache.store(target, (s.primal, s.lam_x, s.lam_g), s.objective,
                        outcome.target_offset_m)
        message = outcome.message
        if not outcome.success and reachable is None and "time limit" not in message:
            message += (f" (the reachable range on {terrain} is not known yet: "
                        f"`terrain-jump reach --terrain {terrain}` finds it, as does the "
                        f"planner node at start-up)")
        return PlanResponse(outcome.success, message, outcome.plan)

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
                        target_offset_m=0.0 if hit is None else hit.target_offset_m,
                    )
                if outcome.success and outcome.solution is not None:
                    s = outcome.solution
                    cache.store(target, (s.primal, s.lam_x, s.lam_g), s.objective,
                                outcome.target_offset_m)
                if progress is not None:
                    progress(f"cache {terrain} {target * 1e3:.1f} mm: "
                             f"{'ok' if outcome.success else outcome.message}")
