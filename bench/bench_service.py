"""/plan_jump service overhead: `python bench/bench_service.py [--json] [--repeats 20]`.

Starts the sim suite (the launcher API, as `terrain-jump launch`; a DDS domain
of its own, a fresh solution cache in a temporary directory, filled by the
node's own prefill, which the bench waits for), then times requests from a
client in this process over localhost DDS. Run it with `.venv/bin/python`
(it re-executes itself with the workspace environment).

What "overhead" means here, precisely:

* round trip = client wall time from just before `call_async` to the
  response being available in this process (rclpy executor spinning on it);
* core time = `PlanningService.plan(...).total_time_s` for the SAME request
  against the SAME cache directory, run in this process right after the DDS
  call (the node does not return its own total time; it logs it to 10 ms
  only, shown as a cross-check). Core time includes IPOPT, the NLP set-up,
  the verification simulation and the cache look-up/store;
* overhead = round trip - core time, per request pair; the table gives
  medians. It is what the node and DDS add: request transport and
  dispatch to the executor thread, the node's request conversion, the
  Plan -> JumpPlan conversion, publishing on /jump_plan, response
  serialization and transport, and the client's wake-up.

Cases:

(a) refused before any solve: unknown terrain, NaN / negative height,
    nodes out of range, and a target above the terrain's reachable range
    (cached by the prefill): the core time is microseconds, so the round
    trip is the pure service overhead;
(b) successful warm requests (warm-started from the prefilled cache), on
    both terrains, at 60 and 80 mm.

The issue's target: overhead < 10 ms.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

PREFILL_TIMEOUT_S = 600.0


def say(text: str) -> None:
    print(f"[bench] {text}", file=sys.stderr, flush=True)


def median(xs: list[float]) -> float:
    return statistics.median(xs) if xs else math.nan


REFUSED_CASES: list[tuple[str, dict[str, Any]]] = [
    ("refused: unknown terrain", {"target": 0.06, "terrain": "moon_dust"}),
    ("refused: negative height", {"target": -0.01, "terrain": "rigid"}),
    ("refused: NaN height", {"target": math.nan, "terrain": "rigid"}),
    ("refused: nodes out of range", {"target": 0.06, "terrain": "rigid", "nodes": 1000}),
    ("refused: above reachable", {"target": 0.5, "terrain": "rigid"}),
]
# Targets on the prefill's grid, so the node and the in-process replay warm-start
# from the same cached solution (each keeps its own in-memory cache index, so an
# off-grid target stored by one is not seen by the other).
WARM_CASES: list[tuple[str, dict[str, Any]]] = [
    ("warm: rigid 60 mm", {"target": 0.06, "terrain": "rigid"}),
    ("warm: rigid 80 mm", {"target": 0.08, "terrain": "rigid"}),
    ("warm: poppy_seeds 60 mm", {"target": 0.06, "terrain": "poppy_seeds"}),
    ("warm: poppy_seeds 80 mm", {"target": 0.08, "terrain": "poppy_seeds"}),
]

# Near a cached target but never the same twice (0.1 mm further each repeat): a
# warm solve with its verification, where the cases above are exact repeats, which
# the service answers from the cache without a solve.
NEAR_CASES: list[tuple[str, dict[str, Any]]] = [
    ("warm near: rigid 60 mm + k*0.1", {"target": 0.06, "terrain": "rigid", "step": 1e-4}),
    ("warm near: poppy_seeds 60 mm + k*0.1",
     {"target": 0.06, "terrain": "poppy_seeds", "step": 1e-4}),
]

_LOG_TOTAL = re.compile(r"plan_jump apex .*: planned .*; ([0-9.]+) s in all")


def wait_for_prefill(log: Path, suite_down: threading.Event) -> float:
    t0 = time.monotonic()
    last = ""
    while time.monotonic() - t0 < PREFILL_TIMEOUT_S:
        if suite_down.is_set():
            raise RuntimeError("the suite stopped while the prefill ran")
        text = log.read_text(errors="replace") if log.exists() else ""
        if "prefill: done" in text:
            return time.monotonic() - t0
        lines = [ln for ln in text.splitlines() if "prefill: " in ln]
        if lines and lines[-1] != last:
            last = lines[-1]
            say("  " + last.split("prefill: ", 1)[1])
        time.sleep(0.5)
    raise RuntimeError(f"the prefill did not finish within {PREFILL_TIMEOUT_S:.0f} s")


def bench(args: argparse.Namespace, tmp: Path, domain: int, suite_down: threading.Event) -> dict:
    from rclpy.serialization import serialize_message

    from terrain_jump.planning.request import PlanRequest
    from terrain_jump.planning.service import PlanningService
    from terrain_jump.resources import default_params_dir
    from terrain_jump.ros import conversions
    from terrain_jump.ros.clients import PlanJumpClient
    from terrain_jump.ros.harness import check_single_server

    log = tmp / "logs" / "latest" / "planner_node.log"
    core = PlanningService(params_dir=default_params_dir(), cache_dir=tmp / "cache",
                           default_time_limit_s=2.0)
    results: dict[str, Any] = {}
    with PlanJumpClient(node_name="bench_service", domain=domain) as client:
        client.wait_for_service(60.0, should_stop=suite_down.is_set)
        check_single_server(client, domain)
        say("service up; waiting for the node's cache prefill (fresh cache: about a minute)")
        results["prefill_s"] = wait_for_prefill(log, suite_down)
        say(f"prefill done in {results['prefill_s']:.0f} s")

        def one(case: dict[str, Any], k: int = 0) -> tuple[Any, Any]:
            target = case["target"] + k * case.get("step", 0.0)
            req = client.request(target, case["terrain"],
                                 nodes_per_phase=case.get("nodes", 0))
            r = client.call(req, 60.0, should_stop=suite_down.is_set)
            c = core.plan(PlanRequest(target, case["terrain"], case.get("nodes", 0)))
            return r, c

        # Warm-up: the first solve of a kind builds its solver, in both processes.
        for _, case in REFUSED_CASES + WARM_CASES + NEAR_CASES:
            for j in range(2):
                one(case, -1 - j)
        log_seen = len(_LOG_TOTAL.findall(log.read_text(errors="replace")))

        rows = []
        for label, case in REFUSED_CASES + WARM_CASES + NEAR_CASES:
            rtt, core_t, ipopt, its_dds, its_core, over, ok = [], [], [], [], [], [], []
            matched: list[float] = []
            messages = set()
            for k in range(args.repeats):
                r, c = one(case, k + 1)
                rtt.append(r.round_trip_s)
                core_t.append(c.total_time_s)
                over.append(r.round_trip_s - c.total_time_s)
                ok.append(r.success)
                messages.add(re.sub(r"[0-9.]+ ms", "X ms", r.message)[:120])
                if r.success:
                    ipopt.append(r.response.plan.solve_time)
                    its_dds.append(int(r.response.plan.iterations))
                    its_core.append(c.plan.iterations if c.plan else -1)
                    # the pair compares like with like only if both did the same solve
                    same = (c.plan is not None
                            and c.plan.iterations == r.response.plan.iterations
                            and c.plan.warm_start_from == r.response.plan.warm_start_from)
                    if same:
                        matched.append(r.round_trip_s - c.total_time_s)
                else:
                    matched.append(r.round_trip_s - c.total_time_s)
            totals = [float(x) for x in _LOG_TOTAL.findall(log.read_text(errors="replace"))]
            from_log = totals[log_seen:]
            log_seen = len(totals)
            row = {
                "case": label,
                "n": args.repeats,
                "success": sum(ok),
                "round_trip_ms": median(rtt) * 1e3,
                "round_trip_min_ms": min(rtt) * 1e3,
                "core_ms": median(core_t) * 1e3,
                "ipopt_ms": median(ipopt) * 1e3 if ipopt else None,
                "overhead_all_pairs_ms": median(over) * 1e3,
                "matched_pairs": len(matched),
                "overhead_ms": median(matched) * 1e3 if matched else None,
                "overhead_max_ms": max(matched) * 1e3 if matched else None,
                "overhead_vs_node_log_ms": (
                    (median(rtt) - median(from_log)) * 1e3 if len(from_log) == len(rtt) else None
                ),
                "iterations_dds": its_dds,
                "iterations_core": its_core,
                "messages": sorted(messages),
            }
            rows.append(row)
            say(f"{label}: round trip {row['round_trip_ms']:.1f} ms, overhead "
                f"{row['overhead_ms'] or math.nan:.2f} ms ({len(matched)} matched pairs)")
        results["rows"] = rows

        # The conversion part of the overhead, in this process: a successful
        # response's JumpPlan built from a Plan, and serialized.
        plan = core.plan(PlanRequest(0.06, "poppy_seeds")).plan
        conv, ser = [], []
        for _ in range(max(args.repeats, 50)):
            t0 = time.perf_counter()
            resp = conversions.plan_response(True, "x", plan)
            t1 = time.perf_counter()
            serialize_message(resp)
            t2 = time.perf_counter()
            conv.append(t1 - t0)
            ser.append(t2 - t1)
        results["plan_to_msg_ms"] = median(conv) * 1e3
        results["serialize_response_ms"] = median(ser) * 1e3
        results["plan_samples"] = len(plan.time)
    return results


def format_table(results: dict) -> str:
    head = (f"{'case':<28} {'n':>3} {'ok':>3} {'round trip':>11} {'core':>9} {'IPOPT':>8} "
            f"{'pairs':>5} {'overhead':>9} {'max':>8} {'vs log':>8}")
    lines = [head, "-" * len(head)]

    def ms(v: float | None, w: int = 9) -> str:
        return f"{'-':>{w}}" if v is None else f"{v:>{w - 3}.2f} ms"

    for r in results["rows"]:
        lines.append(
            f"{r['case']:<28} {r['n']:>3} {r['success']:>3} {ms(r['round_trip_ms'], 11)} "
            f"{ms(r['core_ms'])} {ms(r['ipopt_ms'], 8)} {r['matched_pairs']:>5} "
            f"{ms(r['overhead_ms'])} "
            f"{ms(r['overhead_max_ms'], 8)} {ms(r['overhead_vs_node_log_ms'], 8)}"
        )
    lines += [
        "",
        "medians over n requests; round trip = client call to response over localhost DDS;",
        "core = PlanningService.plan total time of the same request in this process (IPOPT +",
        "NLP set-up + verification simulation + cache); overhead = median of round trip - core",
        "over the pairs that did the same solve (same iterations and warm start; pairs = how",
        "many); max = largest of them; vs log = median round trip - median total the node",
        "logged (10 ms resolution). Target: overhead < 10 ms.",
        f"in-process parts of the overhead: Plan -> JumpPlan response "
        f"{results['plan_to_msg_ms']:.2f} ms, serializing it "
        f"{results['serialize_response_ms']:.2f} ms ({results['plan_samples']} samples)",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=20, help="requests per case (default 20)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")

    from terrain_jump.suite import workspace

    workspace.ensure_ros_environment()  # re-executes this script when needed
    from terrain_jump.ros.harness import SuiteError, free_domain_id, run_with_suite

    found, note = free_domain_id(None)
    if found is None:
        print(f"bench_service: {note}", file=sys.stderr)
        return 2
    domain = found
    if note:
        say(note)
    tmp = Path(tempfile.mkdtemp(prefix="bench_service_"))
    override = (
        "planner_node:\n  ros__parameters:\n"
        f"    cache_dir: {json.dumps(str(tmp / 'cache'))}\n"
        "    prefill_cache: true\n"
    )
    say(f"starting the sim suite on ROS_DOMAIN_ID={domain} (logs and cache in {tmp})")
    try:
        run = run_with_suite(lambda down: bench(args, tmp, domain, down), log_root=tmp / "logs",
                             domain=domain, params_override=override, launch_stream=sys.stderr)
    except SuiteError as exc:
        print(f"bench_service: {exc}", file=sys.stderr)
        return 2
    if run.error is not None or run.result is None:
        print(f"bench_service: failed: {run.error!r}; logs in {run.run_dir}", file=sys.stderr)
        return 1
    results = run.result
    results["domain_id"] = domain
    results["suite_stopped_cleanly"] = run.launcher_exit == 0
    if args.json:
        print(json.dumps(results, indent=1))
    else:
        print(format_table(results))
    return 0 if run.launcher_exit == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
