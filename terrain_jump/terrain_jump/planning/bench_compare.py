"""Side-by-side planner benchmark: this tree's planner against another checkout's.

Machines differ several-fold in speed and a shared machine's load changes by the
minute, so a speed-up is only meaningful as a ratio measured in one run. Each tree's
code runs in its own worker process (``python -c`` with that tree's package first on
``sys.path``; the same interpreter and libraries), the trees alternating per round and
terrain (ABBA order), so both see the same load. Per terrain and target a worker
measures, after a warm-up request that builds every solver and integrator:

* ``cold_ms``: the NLP solved from zeros (IPOPT time only, as ``bench plan``'s cold);
* ``request_cold_ms``: a request through the planning service from a cache holding only
  the reachable range;
* ``request_warm_ms``: a request once the target ``WARM_STEP_M`` lower is cached (the
  round trip a warm ``/plan_jump`` request costs, verification and landing included,
  without the ROS transport, which is the same for both).

The worker uses only what both trees have (PlanningService, PlanRequest,
nlp.get_nlp), so any checkout since the pipeline split can be compared.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from terrain_jump.planning.bench import DEFAULT_TARGETS, WARM_STEP_M

__all__ = ["WORKER_SOURCE", "format_comparison", "run_comparison"]

REACHABLE_M = (0.005, 0.15)  # stored as the range so no request searches for it

# Runs in the worker: argv = [terrain, nodes, params_dir, targets (comma-separated)].
WORKER_SOURCE = r"""
import json, sys, tempfile, time
from pathlib import Path
from terrain_jump.params import load_model_params
from terrain_jump.planning import nlp
from terrain_jump.planning.request import PlanRequest
from terrain_jump.planning.service import PlanningService

terrain, nodes, params_dir = sys.argv[1], int(sys.argv[2]), Path(sys.argv[3])
targets = [float(t) for t in sys.argv[4].split(",")]
low, high, warm_step = (float(v) for v in sys.argv[5:8])
problem = nlp.get_nlp(load_model_params(terrain, params_dir), nodes)

def request(target, lower=None):
    with tempfile.TemporaryDirectory() as tmp:
        service = PlanningService(params_dir=params_dir, default_terrain=terrain,
                                  default_nodes_per_phase=nodes, cache_dir=Path(tmp))
        service.cache_for(terrain, nodes).store_reachable(low, high)
        if lower is not None:
            service.plan(PlanRequest(lower, terrain, nodes))
        t0 = time.perf_counter()
        response = service.plan(PlanRequest(target, terrain, nodes))
        return 1e3 * (time.perf_counter() - t0), bool(response.success)

request(targets[0], targets[0] - warm_step)  # builds every solver and integrator
problem.solve(targets[0])
rows = []
for target in targets:
    cold = problem.solve(target)
    rc_ms, rc_ok = request(target)
    rw_ms, rw_ok = request(target, round(target - warm_step, 6))
    rows.append({"target_m": target, "cold_ms": 1e3 * cold.solve_time_s,
                 "cold_ok": bool(cold.success), "request_cold_ms": rc_ms,
                 "request_cold_ok": rc_ok, "request_warm_ms": rw_ms,
                 "request_warm_ok": rw_ok})
print(json.dumps(rows))
"""


def _worker(tree: Path, terrain: str, targets: list[float], nodes: int,
            params_dir: Path) -> list[dict[str, Any]]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(tree / "terrain_jump"), *filter(None, [env.get("PYTHONPATH")])])
    argv = [sys.executable, "-c", WORKER_SOURCE, terrain, str(nodes), str(params_dir),
            ",".join(f"{t:.6f}" for t in targets), str(REACHABLE_M[0]), str(REACHABLE_M[1]),
            str(WARM_STEP_M)]
    done = subprocess.run(argv, env=env, capture_output=True, text=True, check=False,
                          cwd=str(tree))
    if done.returncode != 0:
        raise RuntimeError(f"the benchmark worker of {tree} failed: {done.stderr[-2000:]}")
    rows: list[dict[str, Any]] = json.loads(done.stdout.strip().splitlines()[-1])
    return rows


def run_comparison(*, other_tree: Path, terrains: list[str], repeats: int = 3,
                   nodes: int = 31, params_dir: Path | None = None,
                   progress: Any = None,
                   targets_m: dict[str, list[float]] | None = None) -> dict[str, Any]:
    """Per terrain, ``repeats`` rounds of both trees' workers over the paper's targets
    (or ``targets_m[terrain]``), the trees alternating (ABBA order); medians per target
    over the rounds, then over the targets."""
    from terrain_jump.resources import default_params_dir

    this_tree = Path(__file__).resolve().parents[3]
    trees = {"this": this_tree, "other": Path(other_tree).resolve()}
    params = params_dir or default_params_dir()
    summary: dict[str, Any] = {}
    rows: list[dict[str, Any]] = []
    for terrain in terrains:
        targets = (targets_m or {}).get(terrain) or DEFAULT_TARGETS.get(
            terrain, DEFAULT_TARGETS["rigid"])
        runs: dict[str, list[list[dict[str, Any]]]] = {"this": [], "other": []}
        for r in range(repeats):
            order = ["this", "other"] if r % 2 == 0 else ["other", "this"]
            for name in order:
                t0 = time.perf_counter()
                runs[name].append(_worker(trees[name], terrain, targets, nodes, params))
                if progress is not None:
                    progress(f"{terrain} round {r + 1}/{repeats} {name}: "
                             f"{time.perf_counter() - t0:.0f} s")
        per: dict[str, dict[str, float]] = {}
        for name, rounds in runs.items():
            for key in ("cold_ms", "request_cold_ms", "request_warm_ms"):
                medians = [statistics.median(run[k][key] for run in rounds)
                           for k in range(len(targets))]
                per.setdefault(name, {})[key] = statistics.median(medians)
                for k, value in enumerate(medians):
                    if key == "cold_ms":
                        rows.append({"terrain": terrain, "tree": name,
                                     "target_m": targets[k]})
                    row = next(x for x in rows if x["terrain"] == terrain
                               and x["tree"] == name and x["target_m"] == targets[k])
                    row[key] = value
            per[name]["failed"] = sum(
                not (run[k]["request_cold_ok"] and run[k]["request_warm_ok"])
                for run in rounds for k in range(len(targets)))
        summary[terrain] = {
            **{f"{name}_{key}": value for name, d in per.items() for key, value in d.items()},
            "warm_ratio": per["this"]["request_warm_ms"] / per["other"]["request_warm_ms"],
            "request_cold_ratio": (per["this"]["request_cold_ms"]
                                   / per["other"]["request_cold_ms"]),
            "cold_ratio": per["this"]["cold_ms"] / per["other"]["cold_ms"],
            "targets": len(targets),
        }
    return {"trees": {k: str(v) for k, v in trees.items()}, "repeats": repeats,
            "nodes_per_phase": nodes, "summary": summary, "rows": rows,
            "when": time.strftime("%Y-%m-%d %H:%M:%S")}


def format_comparison(result: dict[str, Any]) -> str:
    """The comparison as a text table (medians over the targets of the paper's ranges)."""
    trees = result["trees"]
    lines = [
        f"planner side by side: this = {trees['this']}, other = {trees['other']}; "
        f"N = {result['nodes_per_phase']}, medians over {result['repeats']} alternating "
        f"rounds, then over the targets ({result['when']})",
        f"{'terrain':<12} {'':>6} {'warm request':>12} {'cold request':>12} "
        f"{'cold NLP':>9} {'failed':>6}",
    ]
    for terrain, s in result["summary"].items():
        for name in ("other", "this"):
            lines.append(
                f"{terrain:<12} {name:>6} {s[f'{name}_request_warm_ms']:10.1f}ms "
                f"{s[f'{name}_request_cold_ms']:10.1f}ms {s[f'{name}_cold_ms']:7.1f}ms "
                f"{s[f'{name}_failed']:>6}")
        lines.append(f"{terrain:<12} {'ratio':>6} {s['warm_ratio']:12.2f} "
                     f"{s['request_cold_ratio']:12.2f} {s['cold_ratio']:9.2f}")
    return "\n".join(lines)
