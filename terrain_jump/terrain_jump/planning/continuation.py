"""Many plans at once: height sweeps by continuation, and the reachable range.

Continuation warm-starts each target from its neighbour's solution, so the
strategy morphs smoothly with height (paper Fig. 6) and stays in one family
of local optima. Families cross as the height changes, so :func:`sweep` runs
continuation upward and downward and keeps, per target, the lower-effort
solution; a cold start from zeros may land in another family, which it
reports when asked to compare.

The reachable range is found the way the planning service plans a request
from an empty cache (:func:`plan_by_continuation`): a cold start at the
anchor REACH_START_M, warm steps along a REACH_STEP_M grid, each solve capped
at STEP_MAX_ITER iterations and a request at REQUEST_ITERATION_BUDGET, then
bisection on verified plans above the highest grid point. So every target of
the range plans as the service receives it, in few iterations, whatever the
cache holds and however loaded the machine. (Maximising the hop inside the
NLP is no substitute: the optimiser then exploits the trapezoidal rule's
error and "reaches" heights the simulated robot does not.)
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from contextlib import nullcontext
from dataclasses import dataclass

from terrain_jump.params import ModelParams
from terrain_jump.planning import nlp
from terrain_jump.planning.outcome import NO_HINTS, WarmHints
from terrain_jump.planning.planner import PlanOutcome, plan_jump
from terrain_jump.planning.solution_cache import Guess, SolutionCache

MIN_HOP_HEIGHT_M = 0.005  # below this a "jump" is a grazing contact, not a plan
REACH_START_M = 0.03
REACH_STEP_M = 0.01
REACH_RESOLUTION_M = 0.001
REACH_CEILING_M = 0.4
GRID_LOWEST = -2  # the lowest continuation grid point, REACH_START_M - 2 steps (10 mm)
# A continuation step converges in a few to ~60 iterations (with its corrections); a
# solve that needs more has left the chain's family of optima, and its time would
# depend on the machine's load: it counts as a failed step.
STEP_MAX_ITER = 100
# Iterations one request may spend, continuation steps included. The range search
# stops climbing where the chain from the anchor would cost more than the budget less
# a final step's reserve, so that every target in the range plans from an empty cache
# within it (the highest rigid target: about 230 iterations).
REQUEST_ITERATION_BUDGET = 300
FINAL_STEP_RESERVE = 60
# Objectives further apart than this (relative) are different strategy families.
FAMILY_TOLERANCE = 0.01

Progress = Callable[[str], None]


@dataclass
class SweepEntry:
    """One target of a sweep."""

    target_m: float
    outcome: PlanOutcome  # by continuation (warm from the neighbour)
    cold: PlanOutcome | None = None  # from zeros, when compared

    @property
    def other_family(self) -> bool:
        """True when the cold start converged to a different local optimum."""
        if self.cold is None or not (self.outcome.success and self.cold.success):
            return False
        assert self.outcome.plan is not None and self.cold.plan is not None
        a, b = self.outcome.plan.objective, self.cold.plan.objective
        return abs(a - b) > FAMILY_TOLERANCE * max(abs(a), abs(b), 1e-12)


def plan_from_neighbour(
    params: ModelParams,
    target_m: float,
    neighbour: PlanOutcome | None,
    *,
    nodes_per_phase: int,
    time_limit_s: float,
) -> PlanOutcome:
    """Plan ``target_m`` warm from a neighbour's successful outcome (its solution and
    its NLP-target offset), or from zeros; a failed warm start gets a second chance
    from zeros."""
    warm = neighbour is not None and neighbour.success and neighbour.solution is not None
    if warm:
        assert neighbour is not None and neighbour.solution is not None
        s = neighbour.solution
        outcome = plan_jump(
            params, target_m, nodes_per_phase=nodes_per_phase,
            guess=(s.primal, s.lam_x, s.lam_g),
            guess_id=neighbour.plan.id if neighbour.plan is not None else "",
            time_limit_s=time_limit_s, hints=neighbour.hints,
        )
        if outcome.success:
            return outcome
    return plan_jump(params, target_m, nodes_per_phase=nodes_per_phase,
                     time_limit_s=time_limit_s)


def _continuation_pass(
    params: ModelParams,
    heights_m: Sequence[float],
    *,
    nodes_per_phase: int,
    time_limit_s: float,
    progress: Progress | None,
    label: str,
    should_stop: Callable[[], bool] | None,
) -> dict[float, PlanOutcome]:
    """One pass over ``heights_m`` in the given order, each warm from the previous success."""
    outcomes: dict[float, PlanOutcome] = {}
    previous: PlanOutcome | None = None  # the last success
    for k, target in enumerate(heights_m):
        if should_stop is not None and should_stop():
            break
        outcome = plan_from_neighbour(params, target, previous,
                                      nodes_per_phase=nodes_per_phase, time_limit_s=time_limit_s)
        outcomes[target] = outcome
        if outcome.success:
            previous = outcome
        if progress is not None:
            status = "ok" if outcome.success else "FAILED"
            progress(f"[{label} {k + 1}/{len(heights_m)}] {params.terrain.name} "
                     f"{target * 1e3:6.1f} mm: {status} - {outcome.message}")
    return outcomes


def _objective(outcome: PlanOutcome | None) -> float:
    if outcome is None or not outcome.success or outcome.plan is None:
        return float("inf")
    return outcome.plan.objective


def sweep(
    params: ModelParams,
    heights_m: Sequence[float],
    *,
    nodes_per_phase: int = nlp.DEFAULT_NODES_PER_PHASE,
    compare_cold: bool = False,
    both_directions: bool = True,
    time_limit_s: float = 5.0,
    cache: SolutionCache | None = None,
    progress: Progress | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> list[SweepEntry]:
    """Plan every height by continuation and keep the lower-effort family.

    Continuation runs upward from a cold start at the lowest target and, with
    ``both_directions``, downward from a cold start at the highest: families of
    local optima cross as the height changes, so each target keeps the pass
    with the lower objective. With ``compare_cold`` every target is also
    solved from zeros, to show where a cold start lands in another family.
    """
    ordered = sorted(heights_m)
    passes = [_continuation_pass(params, ordered, nodes_per_phase=nodes_per_phase,
                                 time_limit_s=time_limit_s, progress=progress, label="up",
                                 should_stop=should_stop)]
    if both_directions and len(ordered) > 1:
        passes.append(_continuation_pass(params, ordered[::-1], nodes_per_phase=nodes_per_phase,
                                         time_limit_s=time_limit_s, progress=progress,
                                         label="down", should_stop=should_stop))
    entries: list[SweepEntry] = []
    for target in ordered:
        candidates = [p[target] for p in passes if target in p]
        if not candidates:
            break
        best = min(candidates, key=_objective)
        cold = None
        if compare_cold:
            cold = plan_jump(params, target, nodes_per_phase=nodes_per_phase,
                             time_limit_s=time_limit_s)
        entry = SweepEntry(target, best, cold)
        entries.append(entry)
        solution = best.solution if best.success else None
        if solution is not None and cache is not None:
            cache.store(target, (solution.primal, solution.lam_x, solution.lam_g),
                        solution.objective, best.hints)
        if progress is not None and compare_cold:
            verdict = "other family" if entry.other_family else "same family"
            progress(f"[cold] {params.terrain.name} {target * 1e3:6.1f} mm: "
                     f"{'ok' if cold and cold.success else 'FAILED'}, {verdict}")
    return entries


@dataclass
class Step:
    """A verified solution to continue from: its target, IPOPT point, where it came from,
    and the hints its planning learnt."""

    target_m: float
    guess: Guess
    source: str
    hints: WarmHints = NO_HINTS


@dataclass
class ChainResult:
    """The outcome of planning a target by continuation along the grid, and its cost."""

    outcome: PlanOutcome | None  # None: no solve ran (the budget was already spent)
    iterations: int  # all solves of the chain, the last one included
    steps: int  # grid points solved on the way (cached ones not counted)
    start: Step | None  # where the last solve started from
    message: str = ""  # why the chain stopped short, when it did
    final_iterations: int = 0  # of the last step, to the target itself
    out_of_time: bool = False  # stopped by the time limit (else by the iteration budget)


def grid_point(k: int) -> float:
    """The k-th continuation grid point [m] (k = 0 is the cold-start anchor)."""
    return round(REACH_START_M + k * REACH_STEP_M, 6)


def grid_index(target_m: float, top_m: float | None = None) -> int:
    """The grid point a target is planned from: the next one beyond it, away from the
    anchor (its family of optima extends back toward the anchor, where the one on the
    anchor's side may have ended: on poppy seeds the 100 mm family ends at 100 mm, the
    110 mm one reaches down to it), not below the lowest grid point and not above
    ``top_m`` (the range's top)."""
    x = (target_m - REACH_START_M) / REACH_STEP_M
    k = math.ceil(x - 1e-9) if x >= 0 else math.floor(x + 1e-9)
    k = max(GRID_LOWEST, k)
    if top_m is not None:
        while k > GRID_LOWEST and grid_point(k) > top_m + 1e-9:
            k -= 1
    return k


def _step_from(outcome: PlanOutcome, target_m: float, source: str) -> Step:
    s = outcome.solution
    assert s is not None
    return Step(target_m, (s.primal, s.lam_x, s.lam_g), source, outcome.hints)


def _cached_step(cache: SolutionCache | None, target_m: float, terrain: str) -> Step | None:
    if cache is None:
        return None
    hit = cache.nearest(target_m)
    if hit is None or abs(hit.target_m - target_m) > 1e-7:
        return None
    return Step(hit.target_m, hit.guess, f"cache:{terrain}:{hit.target_m * 1e3:.1f}mm",
                hit.hints)


def solve_step(
    params: ModelParams,
    target_m: float,
    starts: Sequence[Step],
    *,
    nodes_per_phase: int,
    time_limit_s: float,
    max_iter: int = STEP_MAX_ITER,
    verify: bool = True,
) -> PlanOutcome:
    """One continuation step: ``target_m`` warm from each of ``starts`` in turn, then
    from zeros (as the anchor always is), each solve capped at ``max_iter`` iterations
    (a step that needs more is off the chain). The first success is returned, else the
    first failure; ``iterations`` counts every attempt."""
    failures: list[PlanOutcome] = []
    for start in [*starts, None]:
        outcome = plan_jump(
            params, target_m, nodes_per_phase=nodes_per_phase,
            guess=None if start is None else start.guess,
            guess_id="" if start is None else start.source,
            time_limit_s=time_limit_s, max_iter=max_iter, verify=verify,
            hints=None if start is None else start.hints,
        )
        spent = sum(f.iterations for f in failures)
        if outcome.success:
            return _with_iterations(outcome, outcome.iterations + spent)
        failures.append(outcome)
    return _with_iterations(failures[0], sum(f.iterations for f in failures))


def _with_iterations(outcome: PlanOutcome, iterations: int) -> PlanOutcome:
    """``outcome`` with the iterations of all attempts of its step."""
    outcome.iterations = iterations
    return outcome


def plan_by_continuation(
    params: ModelParams,
    target_m: float,
    *,
    nodes_per_phase: int,
    cache: SolutionCache | None,
    use_cache: bool = True,
    top_m: float | None = None,
    iteration_budget: int = REQUEST_ITERATION_BUDGET,
    time_limit_s: float = 5.0,
    spent_s: float = 0.0,
) -> ChainResult:
    """Plan ``target_m`` the way the reachable range was found: from a cold start at the
    anchor (REACH_START_M), warm along the grid (REACH_STEP_M) to the grid point just
    beyond the target (:func:`grid_index`), then to the target warm from that grid
    point, or from the one before it, or cold (:func:`solve_step`). Grid solutions are taken
    from ``cache`` when ``use_cache`` (else recomputed) and stored there.

    Each solve is capped at STEP_MAX_ITER iterations and the chain at
    ``iteration_budget`` (checked between steps). ``time_limit_s`` caps IPOPT's time
    over the chain and the ``spent_s`` already spent by the request (as it caps the
    solves of one plan): a guard for the caller, checked between steps too.
    """
    terrain = params.terrain.name
    k_end = grid_index(target_m, top_m)
    ks = list(range(0, k_end + 1)) if k_end >= 0 else list(range(0, k_end - 1, -1))
    used, steps = 0, 0
    previous: Step | None = None
    inner: Step | None = None  # the grid point before ``previous``

    solve_s = spent_s

    def out_of_time() -> bool:
        return solve_s >= time_limit_s

    def spent(by_time: bool) -> str:
        if by_time:
            return f"the time limit of {time_limit_s:g} s (IPOPT time) spent"
        return f"the request's iteration budget of {iteration_budget} spent"

    for k in ks:
        g = grid_point(k)
        cached = _cached_step(cache, g, terrain) if use_cache else None
        if cached is not None:
            inner, previous = previous, cached
            continue
        if used >= iteration_budget or out_of_time():
            return ChainResult(None, used, steps, previous,
                               f"{spent(out_of_time())} on the way, at {g * 1e3:.0f} mm",
                               out_of_time=out_of_time())
        # Each solve gets the whole request's limit (one IPOPT solver per limit; the
        # deadline between steps is the guard): iterations, not seconds, decide.
        # A grid point is only a stepping stone: unverified (the NLP's own solution, its
        # target offset 0), which saves the simulations; the target itself is verified.
        outcome = solve_step(params, g, [] if previous is None else [previous],
                             nodes_per_phase=nodes_per_phase, time_limit_s=time_limit_s,
                             verify=False)
        used += outcome.iterations
        solve_s += outcome.solve_time_s
        steps += 1
        if not outcome.success or outcome.solution is None:
            if previous is None:
                return ChainResult(outcome, used, steps, None,
                                   f"no plan at the anchor {g * 1e3:.0f} mm")
            break  # continue to the target from the last grid point that planned
        if cache is not None:  # a warm start for later requests (no hints: unverified)
            s = outcome.solution
            cache.store(g, (s.primal, s.lam_x, s.lam_g), s.objective)
        inner, previous = previous, _step_from(outcome, g,
                                               f"continuation:{terrain}:{g * 1e3:.1f}mm")
    if used >= iteration_budget or out_of_time():
        return ChainResult(None, used, steps, previous, spent(out_of_time()),
                           out_of_time=out_of_time())
    starts = [st for st in (previous, inner) if st is not None]
    outcome = solve_step(params, target_m, starts, nodes_per_phase=nodes_per_phase,
                         time_limit_s=time_limit_s)
    used += outcome.iterations
    return ChainResult(outcome, used, steps, previous, final_iterations=outcome.iterations)


def find_reachable_range(
    params: ModelParams,
    *,
    nodes_per_phase: int = nlp.DEFAULT_NODES_PER_PHASE,
    cache: SolutionCache | None = None,
    progress: Progress | None = None,
    should_stop: Callable[[], bool] | None = None,
    time_limit_s: float = 3.0,
    solve_lock: threading.Lock | None = None,
) -> tuple[float, float] | None:
    """(lowest, highest) hop height with a verified plan, to REACH_RESOLUTION_M.

    Found by planning each probe exactly as the service plans a request from an empty
    cache (:func:`plan_by_continuation`): upward over the grid points while each plans
    and the chain from the anchor to it costs at most REQUEST_ITERATION_BUDGET less
    FINAL_STEP_RESERVE iterations, then bisection above the highest grid point that
    plans (within the whole budget), then the grid points below the anchor and the
    lowest hop. A target that only hundreds of iterations reach (a time that depends
    on the machine's load) is not advertised.

    None when even the anchor has no plan, or when stopped. The result is stored in
    ``cache`` if given, with the grid's stepping stones. ``solve_lock`` is held around
    each probe (so other users of the same solvers get turns in between).
    """
    from tempfile import TemporaryDirectory

    with TemporaryDirectory() as scratch:
        # The grid's stepping stones are needed even without a cache to keep them in.
        store = cache if cache is not None else SolutionCache(
            scratch, params, nodes_per_phase, structure=nlp.get_nlp(
                params, nodes_per_phase).structure)
        return _find_range(params, nodes_per_phase, store, cache is not None, progress,
                           should_stop, time_limit_s, solve_lock)


def _find_range(
    params: ModelParams,
    nodes_per_phase: int,
    cache: SolutionCache,
    keep_range: bool,
    progress: Progress | None,
    should_stop: Callable[[], bool] | None,
    time_limit_s: float,
    solve_lock: threading.Lock | None,
) -> tuple[float, float] | None:
    grid_cost = 0  # iterations of the grid steps solved so far

    def probe(target: float, top_m: float | None = None) -> tuple[bool, int, int]:
        """Whether ``target`` plans as a request would, the iterations of the grid steps
        this probe solved and of its final step."""
        nonlocal grid_cost
        with solve_lock or nullcontext():
            chain = plan_by_continuation(
                params, target, nodes_per_phase=nodes_per_phase, cache=cache, top_m=top_m,
                iteration_budget=10 * REQUEST_ITERATION_BUDGET, time_limit_s=time_limit_s)
        stepping = chain.iterations - chain.final_iterations
        # The probe's own solution is not stored: the next probes must see the cache a
        # request from an empty cache would build (the grid's stepping stones alone).
        ok = chain.outcome is not None and chain.outcome.success
        if progress is not None:
            progress(f"reachability {params.terrain.name} (N={nodes_per_phase}): "
                     f"{target * 1e3:.1f} mm {'ok' if ok else 'no plan'} "
                     f"({chain.iterations} it)")
        return ok, stepping, chain.final_iterations

    def stopped() -> bool:
        return should_stop is not None and should_stop()

    ok, stepping, final = probe(REACH_START_M)
    if not ok:
        return None
    # The iterations a request from an empty cache spends on the grid up to ``top_k``.
    cost_to_top = stepping
    top_k, failed_at = 0, None
    while grid_point(top_k + 1) <= REACH_CEILING_M:
        if stopped():
            return None
        ok, stepping, final = probe(grid_point(top_k + 1))
        if not ok or cost_to_top + stepping + final > (
                REQUEST_ITERATION_BUDGET - FINAL_STEP_RESERVE):
            failed_at = grid_point(top_k + 1)
            break
        cost_to_top += stepping
        top_k += 1
    high = grid_point(top_k)
    if failed_at is not None:
        lo, hi = high, failed_at
        while hi - lo > REACH_RESOLUTION_M:
            if stopped():
                return None
            mid = round(0.5 * (lo + hi), 6)
            ok, stepping, final = probe(mid, top_m=high)
            if ok and cost_to_top + stepping + final <= REQUEST_ITERATION_BUDGET:
                lo = mid
            else:
                hi = mid
        high = lo
    low, cost_down = REACH_START_M, 0
    for k in range(-1, GRID_LOWEST - 1, -1):
        if stopped():
            return None
        ok, stepping, final = probe(grid_point(k))
        if not ok or cost_down + stepping + final > REQUEST_ITERATION_BUDGET:
            break
        cost_down += stepping
        low = grid_point(k)
    if low == grid_point(GRID_LOWEST):
        ok, stepping, final = probe(MIN_HOP_HEIGHT_M)
        if ok and cost_down + stepping + final <= REQUEST_ITERATION_BUDGET:
            low = MIN_HOP_HEIGHT_M
    if keep_range:
        cache.store_reachable(low, high)
    return low, high
