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
  service (refused before any solve);
* ``request cold``: one request through the planning service from a cache that
  holds the reachable range alone (what a fresh service answers; continuation when
  the target is far from the cold-start anchor), its time and all its iterations;
* ``request warm``: the same request once the target 5 mm lower is cached.

Targets: the paper's ranges (``range_mode="paper"``: rigid 30-100 mm, poppy seeds
30-90 mm, 5 mm steps) or the whole reachable range as the service finds it
(``range_mode="whole"``: 10 mm steps from its lowest to its highest target).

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
WHOLE_STEP_M = 0.01
RANGE_MODES = ("paper", "whole")


def whole_range_targets(terrain: str, params_dir: Path | None, nodes: int,
                        cache_dir: Path) -> tuple[list[float], tuple[float, float]]:
    """Targets every WHOLE_STEP_M over the terrain's reachable range (found in
    ``cache_dir``), its ends included, and the range."""
    service = PlanningService(params_dir=_params_dir(params_dir), default_terrain=terrain,
                              default_nodes_per_phase=nodes, cache_dir=cache_dir)
    found = service.find_reachable_range(terrain, nodes)
    if found is None:
        return [], (0.0, 0.0)
    low, high = found
    targets = [low]
    t = round(WHOLE_STEP_M * (int(low / WHOLE_STEP_M) + 1), 6)
    while t < high - 1e-9:
        targets.append(t)
        t = round(t + WHOLE_STEP_M, 6)
    targets.append(high)
    return targets, found


def _request_figures(terrain: str, target: float, reachable: tuple[float, float], *,
                     params_dir: Path | None, nodes: int) -> dict[str, Any]:
    """A request from a cache holding only the range (cold), then, in a second such
    cache that holds the target 5 mm lower, the same request (warm)."""
    out: dict[str, Any] = {}
    for kind in ("cold", "warm"):
        with tempfile.TemporaryDirectory() as tmp:
            service = PlanningService(params_dir=_params_dir(params_dir),
                                      default_terrain=terrain, default_nodes_per_phase=nodes,
                                      cache_dir=Path(tmp))
            service.cache_for(terrain, nodes).store_reachable(*reachable)
            if kind == "warm":
                lower = round(target - WARM_STEP_M, 6)
                if lower < reachable[0]:  # at the range's bottom: the one 5 mm higher
                    lower = round(target + WARM_STEP_M, 6)
                service.plan(PlanRequest(lower, terrain, nodes))
            response = service.plan(PlanRequest(target, terrain, nodes))
        out[f"request_{kind}_ms"] = 1e3 * response.total_time_s
        out[f"request_{kind}_iterations"] = response.iterations
        out[f"request_{kind}_ok"] = response.success
    return out


def run(
    *,
    terrains: list[str],
    repeats: int = 3,
    params_dir: Path | None = None,
    nodes: int = nlp.DEFAULT_NODES_PER_PHASE,
    with_plan: bool = True,
    progress: Any = None,
    range_mode: str = "paper",
) -> dict[str, Any]:
    """Run the benchmark; returns rows per terrain and target plus summaries."""
    if range_mode not in RANGE_MODES:
        raise ValueError(f"range_mode must be one of {RANGE_MODES}, got {range_mode!r}")
    rows: list[dict[str, Any]] = []
    summary: dict[str, Any] = {}
    ranges: dict[str, tuple[float, float]] = {}
    for terrain in terrains:
        params = load_model_params(terrain, params_dir)
        problem = nlp.get_nlp(params, nodes)
        problem.solver(warm=False, max_iter=1000, time_limit_s=5.0)  # build outside timing
        problem.solver(warm=True, max_iter=1000, time_limit_s=5.0)
        problem.solver(warm=False, max_iter=1000, time_limit_s=5.0, scaling="capped")
        with tempfile.TemporaryDirectory() as tmp:
            whole, reachable = whole_range_targets(terrain, params_dir, nodes, Path(tmp))
        ranges[terrain] = reachable
        if range_mode == "whole":
            targets = whole
        else:
            targets = DEFAULT_TARGETS.get(terrain, DEFAULT_TARGETS["rigid"])
        # One request first, so that no row pays for building the solvers it uses.
        _request_figures(terrain, targets[0], reachable, params_dir=params_dir, nodes=nodes)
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
            row.update(_request_figures(terrain, target, reachable, params_dir=params_dir,
                                        nodes=nodes))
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
            "reachable_m": list(reachable),
            "request_cold_median_ms": statistics.median(r["request_cold_ms"] for r in mine),
            "request_warm_median_ms": statistics.median(r["request_warm_ms"] for r in mine),
            "request_cold_max_iterations": max(r["request_cold_iterations"] for r in mine),
            "request_warm_max_iterations": max(r["request_warm_iterations"] for r in mine),
            "requests_ok": sum(bool(r["request_cold_ok"] and r["request_warm_ok"])
                               for r in mine),
        }
        if with_plan:
            summary[terrain]["plan_median_ms"] = statistics.median(r["plan_ms"] for r in mine)
            summary[terrain]["plans_ok"] = sum(bool(r["plan_success"]) for r in mine)
    return {"rows": rows, "summary": summary, "repeats": repeats, "nodes_per_phase": nodes,
            "range_mode": range_mode, "when": time.strftime("%Y-%m-%d %H:%M:%S")}


def _params_dir(params_dir: Path | None) -> Path:
    from terrain_jump.resources import default_params_dir

    return params_dir or default_params_dir()


def format_table(result: dict[str, Any]) -> str:
    """The benchmark as a text table."""
    lines = [
        f"planner benchmark ({result.get('range_mode', 'paper')} range): N = "
        f"{result['nodes_per_phase']} nodes per phase, medians over "
        f"{result['repeats']} repeats ({result['when']})",
        f"{'terrain':<12} {'target':>6} {'cold ms':>8} {'it':>4} {'cold status':<20} "
        f"{'obj':>8} {'warm ms':>8} {'it':>4} {'warm obj':>8} {'plan ms':>8} {'corr':>4} "
        f"{'req cold ms':>11} {'it':>4} {'req warm ms':>11} {'it':>4}",
    ]
    for r in result["rows"]:
        warm_ms = f"{r['warm_ms']:8.1f}" if r["warm_ms"] is not None else f"{'-':>8}"
        warm_it = f"{r['warm_iterations']:4d}" if r["warm_iterations"] is not None else f"{'-':>4}"
        warm_obj = f"{r['warm_objective'] * 100:8.4f}" if r["warm_objective"] else f"{'-':>8}"
        plan = (f"{r['plan_ms']:8.0f} {r['plan_corrections']:4d}" if "plan_ms" in r
                else f"{'-':>8} {'-':>4}")
        request = " ".join(
            f"{r[f'request_{k}_ms']:10.0f}{'' if r[f'request_{k}_ok'] else '!'}"
            f"{' ' if r[f'request_{k}_ok'] else ''} {r[f'request_{k}_iterations']:4d}"
            for k in ("cold", "warm"))
        lines.append(
            f"{r['terrain']:<12} {r['target_m'] * 1e3:6.1f} {r['cold_ms']:8.1f} "
            f"{r['cold_iterations']:4d} {r['cold_status'][:20]:<20} "
            f"{r['cold_objective'] * 100:8.4f} {warm_ms} {warm_it} {warm_obj} {plan} {request}"
        )
    lines.append("(objectives in 1e-2 m^2/s; req: a request through the planning service "
                 "from a cache holding the range alone (cold) or also the target 5 mm lower "
                 "(warm), all its iterations; ! = not planned)")
    lines.append("")
    lines.append(f"{'terrain':<12} {'cold median':>11} {'cold max':>9} {'converged':>9} "
                 f"{'warm median':>11} {'refuse':>8} {'plan median':>11} {'range mm':>13} "
                 f"{'req cold':>9} {'req warm':>9} {'max it':>9} {'planned':>8}")
    for terrain, s in result["summary"].items():
        plan = f"{s['plan_median_ms']:9.0f}ms" if "plan_median_ms" in s else f"{'-':>11}"
        lines.append(
            f"{terrain:<12} {s['cold_median_ms']:9.1f}ms {s['cold_max_ms']:7.1f}ms "
            f"{s['cold_converged']:>4}/{s['targets']:<4} {s['warm_median_ms']:9.1f}ms "
            f"{s['refuse_median_ms']:6.2f}ms {plan} "
            f"{s['reachable_m'][0] * 1e3:5.1f}-{s['reachable_m'][1] * 1e3:5.1f}  "
            f"{s['request_cold_median_ms']:7.0f}ms {s['request_warm_median_ms']:7.0f}ms "
            f"{s['request_cold_max_iterations']:4d}/{s['request_warm_max_iterations']:<4d} "
            f"{s['requests_ok']:>3}/{s['targets']:<3}"
        )
    return "\n".join(lines)
