"""Planner benchmark: cold and warm solve times, iterations and objectives.

Per terrain and target, over ``repeats`` runs (medians; the machine is
shared and noisy, so compare ratios within one run):

* ``cold``: the NLP solved from zeros, as the paper did (IPOPT time only:
  the solver is built before timing);
* ``warm``: the NLP solved from the solution for the target 5 mm lower (what
  the solution cache gives a typical request);
* ``plan``: a whole verified plan from zeros (solve, simulate, correct), what
  a request without a cache costs;
* ``refuse``: a request outside the reachable range, through the planning
  service (refused before any solve).

Objectives are printed beside times: an option that buys speed by landing in
a worse local optimum is not a speed-up.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from terrain_jump.params import load_model_params
from terrain_jump.planning import nlp
from terrain_jump.planning.planner import plan_jump
from terrain_jump.planning.request import PlanRequest
from terrain_jump.planning.service import PlanningService

DEFAULT_TARGETS = {
    "rigid": [round(0.03 + 0.005 * k, 3) for k in range(15)],  # 30..100 mm
    "poppy_seeds": [round(0.03 + 0.005 * k, 3) for k in range(13)],  # 30..90 mm
}
WARM_STEP_M = 0.005


def run(
    *,
    terrains: list[str],
    repeats: int = 3,
    params_dir: Path | None = None,
    nodes: int = nlp.DEFAULT_NODES_PER_PHASE,
    with_plan: bool = True,
    progress: Any = None,
) -> dict[str, Any]:
    """Run the benchmark; returns rows per terrain and target plus summaries."""
    rows: list[dict[str, Any]] = []
    summary: dict[str, Any] = {}
    for terrain in terrains:
        params = load_model_params(terrain, params_dir)
        problem = nlp.get_nlp(params, nodes)
        problem.solver(warm=False, max_iter=1000, time_limit_s=5.0)  # build outside timing
        problem.solver(warm=True, max_iter=1000, time_limit_s=5.0)
        problem.solver(warm=False, max_iter=1000, time_limit_s=5.0, scaling="capped")
        targets = DEFAULT_TARGETS.get(terrain, DEFAULT_TARGETS["rigid"])
        for target in targets:
            cold_times, cold_iters = [], []
            cold = None
            for _ in range(repeats):
                cold = problem.solve(target)
                cold_times.append(cold.solve_time_s)
                cold_iters.append(cold.iterations)
            assert cold is not None
            neighbour = problem.solve(round(target - WARM_STEP_M, 6))
            warm_times, warm_iters = [], []
            warm = None
            if neighbour.success:
                guess = (neighbour.primal, neighbour.lam_x, neighbour.lam_g)
                for _ in range(repeats):
                    warm = problem.solve(target, guess=guess)
                    warm_times.append(warm.solve_time_s)
                    warm_iters.append(warm.iterations)
            row: dict[str, Any] = {
                "terrain": terrain,
                "target_m": target,
                "cold_ms": 1e3 * statistics.median(cold_times),
                "cold_iterations": int(statistics.median(cold_iters)),
                "cold_status": cold.status,
                "cold_objective": cold.objective,
                "warm_ms": 1e3 * statistics.median(warm_times) if warm_times else None,
                "warm_iterations": int(statistics.median(warm_iters)) if warm_iters else None,
                "warm_status": warm.status if warm else "no neighbour",
                "warm_objective": warm.objective if warm else None,
            }
            if with_plan:
                outcome = plan_jump(params, target, nodes_per_phase=nodes)
                row["plan_ms"] = 1e3 * (outcome.total_time_s)
                row["plan_success"] = outcome.success
                row["plan_corrections"] = outcome.corrections
                row["plan_predicted_m"] = (
                    outcome.plan.predicted_apex_height_m if outcome.plan else None
                )
            rows.append(row)
            if progress is not None:
                progress(f"{terrain} {target * 1e3:.1f} mm: cold {row['cold_ms']:.0f} ms "
                         f"({row['cold_iterations']} it), warm "
                         f"{row['warm_ms'] or float('nan'):.0f} ms")
        # refusal of an unreachable target through the service
        with tempfile.TemporaryDirectory() as tmp:
            service = PlanningService(params_dir=_params_dir(params_dir),
                                      default_terrain=terrain, cache_dir=Path(tmp))
            service.cache_for(terrain, nodes).store_reachable(0.005, max(targets) + 0.05)
            service.plan(PlanRequest(1.0, terrain))  # warm up
            refuse = []
            for _ in range(max(repeats, 5)):
                response = service.plan(PlanRequest(1.0, terrain))
                refuse.append(response.total_time_s)
        mine = [r for r in rows if r["terrain"] == terrain]
        summary[terrain] = {
            "cold_median_ms": statistics.median(r["cold_ms"] for r in mine),
            "cold_max_ms": max(r["cold_ms"] for r in mine),
            "cold_converged": sum(r["cold_status"] == "Solve_Succeeded" for r in mine),
            "warm_median_ms": statistics.median(r["warm_ms"] for r in mine if r["warm_ms"]),
            "refuse_median_ms": 1e3 * statistics.median(refuse),
            "targets": len(mine),
        }
        if with_plan:
            summary[terrain]["plan_median_ms"] = statistics.median(r["plan_ms"] for r in mine)
            summary[terrain]["plans_ok"] = sum(bool(r["plan_success"]) for r in mine)
    return {"rows": rows, "summary": summary, "repeats": repeats, "nodes_per_phase": nodes,
            "when": time.strftime("%Y-%m-%d %H:%M:%S")}


def _params_dir(params_dir: Path | None) -> Path:
    from terrain_jump.resources import default_params_dir

    return params_dir or default_params_dir()


def format_table(result: dict[str, Any]) -> str:
    """The benchmark as a text table."""
    lines = [
        f"planner benchmark: N = {result['nodes_per_phase']} nodes per phase, medians over "
        f"{result['repeats']} repeats ({result['when']})",
        f"{'terrain':<12} {'target':>6} {'cold ms':>8} {'it':>4} {'cold status':<20} "
        f"{'obj':>8} {'warm ms':>8} {'it':>4} {'warm obj':>8} {'plan ms':>8} {'corr':>4}",
    ]
    for r in result["rows"]:
        warm_ms = f"{r['warm_ms']:8.1f}" if r["warm_ms"] is not None else f"{'-':>8}"
        warm_it = f"{r['warm_iterations']:4d}" if r["warm_iterations"] is not None else f"{'-':>4}"
        warm_obj = f"{r['warm_objective'] * 100:8.4f}" if r["warm_objective"] else f"{'-':>8}"
        plan = (f"{r['plan_ms']:8.0f} {r['plan_corrections']:4d}" if "plan_ms" in r
                else f"{'-':>8} {'-':>4}")
        lines.append(
            f"{r['terrain']:<12} {r['target_m'] * 1e3:6.1f} {r['cold_ms']:8.1f} "
            f"{r['cold_iterations']:4d} {r['cold_status'][:20]:<20} "
            f"{r['cold_objective'] * 100:8.4f} {warm_ms} {warm_it} {warm_obj} {plan}"
        )
    lines.append("(objectives in 1e-2 m^2/s)")
    lines.append("")
    lines.append(f"{'terrain':<12} {'cold median':>11} {'cold max':>9} {'converged':>9} "
                 f"{'warm median':>11} {'refuse':>8} {'plan median':>11}")
    for terrain, s in result["summary"].items():
        plan = f"{s['plan_median_ms']:9.0f}ms" if "plan_median_ms" in s else f"{'-':>11}"
        lines.append(
            f"{terrain:<12} {s['cold_median_ms']:9.1f}ms {s['cold_max_ms']:7.1f}ms "
            f"{s['cold_converged']:>4}/{s['targets']:<4} {s['warm_median_ms']:9.1f}ms "
            f"{s['refuse_median_ms']:6.2f}ms {plan}"
        )
    return "\n".join(lines)
