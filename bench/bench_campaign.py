"""Wall time of a small fast campaign serially, over local processes and on a Dask
LocalCluster, and the per-jump cost (medians of each jump's own wall time).

    .venv/bin/python bench/bench_campaign.py [--heights 0.04,0.05,0.06,0.07] [--workers 2]
        [--rounds 1] [--json]

Every backend runs the same jobs from nothing (the serial run in a fresh process too,
so no backend profits from a plan another solved),
and the records of each are checked equal to the serial ones.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time

SERIAL_CHILD = """
import json, sys, time
from terrain_jump.analysis.campaign import CampaignSpec, execute_jobs, FastRunner
heights = tuple(float(h) for h in sys.argv[1].split(","))
spec = CampaignSpec(("rigid", "poppy_seeds"), ("rigid", "poppy_seeds"), heights)
start = time.perf_counter()
records = list(execute_jobs(spec.jobs(), FastRunner()))
wall = time.perf_counter() - start
print(json.dumps({"wall_s": wall, "jumps": [r.wall_time_s for r in records],
                  "cpu": [r.cpu_time_s for r in records],
                  "results": {r.job_id: r.result_dict() for r in records}}))
"""


def _parallel(heights: tuple[float, ...], workers: int, dask: bool) -> dict:
    from terrain_jump.analysis.campaign import CampaignSpec, FastRunner, execute_jobs

    spec = CampaignSpec(("rigid", "poppy_seeds"), ("rigid", "poppy_seeds"), heights)
    if dask:
        from dask.distributed import Client, LocalCluster

        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster, Client(cluster) as client:
            start = time.perf_counter()
            records = list(execute_jobs(spec.jobs(), FastRunner(), scheduler=client))
            wall = time.perf_counter() - start
    else:
        start = time.perf_counter()
        records = list(execute_jobs(spec.jobs(), FastRunner(), workers=workers))
        wall = time.perf_counter() - start
    return {"wall_s": wall, "jumps": [r.wall_time_s for r in records],
            "cpu": [r.cpu_time_s for r in records],
            "results": {r.job_id: r.result_dict() for r in records}}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--heights", default="0.04,0.05,0.06,0.07")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    heights = tuple(float(h) for h in args.heights.split(","))
    rows: dict[str, list[dict]] = {"serial": [], "processes": [], "dask": []}
    for _ in range(args.rounds):
        child = subprocess.run([sys.executable, "-c", SERIAL_CHILD, args.heights],
                               check=True, capture_output=True, text=True)
        rows["serial"].append(json.loads(child.stdout.splitlines()[-1]))
        rows["processes"].append(_parallel(heights, args.workers, dask=False))
        rows["dask"].append(_parallel(heights, args.workers, dask=True))
    serial_results = rows["serial"][0]["results"]
    report = {"jumps": len(serial_results), "workers": args.workers}
    for name, runs in rows.items():
        assert all(r["results"] == serial_results for r in runs), f"{name} differs from serial"
        wall = statistics.median(r["wall_s"] for r in runs)
        per_jump = statistics.median(t for r in runs for t in r["jumps"])
        cpu = statistics.median(t for r in runs for t in r["cpu"])
        report[name] = {"wall_s": round(wall, 2), "median_jump_s": round(per_jump, 2),
                        "median_jump_cpu_s": round(cpu, 2), "speed_up": None}
    base = report["serial"]["wall_s"]  # type: ignore[index]
    for name in rows:
        report[name]["speed_up"] = round(base / report[name]["wall_s"], 2)  # type: ignore
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        print(f"{report['jumps']} jumps, {args.workers} workers, results identical to serial")
        print(f"{'backend':>10} {'wall s':>8} {'median jump s':>14} {'(CPU s)':>8} "
              f"{'speed-up':>9}")
        for name in rows:
            r = report[name]  # type: ignore[index]
            print(f"{name:>10} {r['wall_s']:8.2f} {r['median_jump_s']:14.2f} "
                  f"{r['median_jump_cpu_s']:8.2f} {r['speed_up']:9.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
