"""Many plans at once: height sweeps by continuation, and the reachable range.

Continuation warm-starts each target from its neighbour's solution, so the
strategy morphs smoothly with height (paper Fig. 6) and stays in one family
of local optima. Families cross as the height changes, so :func:`sweep` runs
continuation upward and downward and keeps, per target, the lower-effort
solution; a cold start from zeros may land in another family, which it
reports when asked to compare.

The reachable range is found the same way, on verified plans: continuation
upward in steps, then bisection between the highest plan that hits its target
in simulation and the lowest that does not. (Maximising the hop inside the
NLP is no substitute: the optimiser then exploits the trapezoidal rule's
error and "reaches" heights the simulated robot does not.)
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from contextlib import nullcontext
from dataclasses import dataclass

from terrain_jump.params import ModelParams
from terrain_jump.planning import nlp
from terrain_jump.planning.planner import PlanOutcome, plan_jump
from terrain_jump.planning.solution_cache import SolutionCache

MIN_HOP_HEIGHT_M = 0.005  # below this a "jump" is a grazing contact, not a plan
REACH_START_M = 0.03
REACH_STEP_M = 0.01
REACH_RESOLUTION_M = 0.001
REACH_CEILING_M = 0.4
REACH_MISSES = 2  # failed steps in a row that end the upward search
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
            time_limit_s=time_limit_s, target_offset_m=neighbour.target_offset_m,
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
                        solution.objective, best.target_offset_m)
        if progress is not None and compare_cold:
            verdict = "other family" if entry.other_family else "same family"
            progress(f"[cold] {params.terrain.name} {target * 1e3:6.1f} mm: "
                     f"{'ok' if cold and cold.success else 'FAILED'}, {verdict}")
    return entries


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

    None when even the first step (REACH_START_M) has no plan, or when stopped.
    The result is stored in ``cache`` if given. ``solve_lock`` is held around
    each solve (so other users of the same solvers get turns in between).
    """
    def attempt(target: float, neighbour: PlanOutcome | None) -> PlanOutcome:
        with solve_lock or nullcontext():
            outcome = plan_from_neighbour(params, target, neighbour,
                                          nodes_per_phase=nodes_per_phase,
                                          time_limit_s=time_limit_s)
        if progress is not None:
            progress(f"reachability {params.terrain.name}: {target * 1e3:.1f} mm "
                     f"{'ok' if outcome.success else 'no plan'}")
        if outcome.success and cache is not None and outcome.solution is not None:
            s = outcome.solution
            cache.store(target, (s.primal, s.lam_x, s.lam_g), s.objective,
                        outcome.target_offset_m)
        return outcome

    first = attempt(REACH_START_M, None)
    if not first.success:
        return None
    best_ok, best = REACH_START_M, first
    failed_at: float | None = None  # the first failure above the highest success
    misses = 0
    target = REACH_START_M
    while target < REACH_CEILING_M:
        if should_stop is not None and should_stop():
            return None
        target = round(target + REACH_STEP_M, 6)
        outcome = attempt(target, best)
        if outcome.success:
            best_ok, best, failed_at, misses = target, outcome, None, 0
            continue
        # One failed step is not the end of the range (a solve can fail where a
        # higher target converges): stop after REACH_MISSES failures in a row.
        failed_at = target if failed_at is None else failed_at
        misses += 1
        if misses >= REACH_MISSES:
            break
    if failed_at is not None:
        lo, hi = best_ok, failed_at
        while hi - lo > REACH_RESOLUTION_M:
            if should_stop is not None and should_stop():
                return None
            mid = round(0.5 * (lo + hi), 6)
            outcome = attempt(mid, best)
            if outcome.success:
                lo, best = mid, outcome
            else:
                hi = mid
        best_ok = lo
    low = MIN_HOP_HEIGHT_M
    if cache is not None:
        cache.store_reachable(low, best_ok)
    return low, best_ok
