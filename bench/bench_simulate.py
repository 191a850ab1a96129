#!/usr/bin/env python3
"""Benchmark: wall time of simulating one ~0.5 s jump to rtol 1e-8 on each terrain.

    python bench/bench_simulate.py [--json] [--repeats 20] [--terrain NAME ...] [--no-stepped]

The jump: the robot stands still for 0.35 s, then a 10 Hz, 20 mm sine
(one cycle, sampled at 2 kHz like a drive's PVT stream) throws it; the run
ends 30 ms after the CoM apex, about 0.5 s of simulated time. A second case,
"plan-like", is the same thrust given as 31 + 31 nodes, the planner's
density (the simulator then crosses far fewer command pieces).

The first call of each case builds the CasADi integrators for its parameter
set (cached afterwards); it is timed separately from the warm calls. Prints a
table of wall-clock median / min / max over the warm repeats and the median
CPU time of this process (milliseconds; CPU time is the steadier figure on a
shared machine), or one JSON object with --json. Not a test: nothing here
passes or fails.

Stepped mode (unless --no-stepped): the same jumps run by a
:class:`~terrain_jump.simulation.plant.Plant` advanced in servo steps of 1 ms
and of 1/3 ms (3 kHz) to the whole run's end, the command appended in
segments of STEPPED_SEGMENT samples kept STEPPED_LEAD_S ahead of the step
(as a drive's buffer receives it), no dense samples recorded (as a rig runs).
Reported per simulated second: median wall and CPU time of the stepped runs,
the whole-command run's median, their ratio, the time per step, and how far
the stepped hop height is from the whole run's.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import sys
import time
from pathlib import Path

try:
    import terrain_jump  # noqa: F401  (installed by `make setup`)
except ModuleNotFoundError:  # run from a checkout without the venv
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "terrain_jump"))

import numpy as np

from terrain_jump.commands import HermiteCommand
from terrain_jump.params import ModelParams, load_model_params
from terrain_jump.simulation import Plant, clear_integrator_cache, simulator

TARGET_MS = 50.0
RTOL = 1e-8
HOLD_S = 0.35
AMPLITUDE_M = 0.020
FREQUENCY_HZ = 10.0
STEPS_S = {"1 ms": 1e-3, "1/3 ms": 1.0 / 3000.0}
STEPPED_SEGMENT = 10  # samples per appended segment (5 ms of the 2 kHz command)
STEPPED_LEAD_S = 0.01  # the command received stays this far ahead of the step


def jump_command(sample_rate_hz: float = 2000.0) -> HermiteCommand:
    """Stand still for HOLD_S, then one cycle of the sine."""
    w = 2.0 * np.pi * FREQUENCY_HZ
    duration = HOLD_S + 1.0 / FREQUENCY_HZ

    def position(t: np.ndarray) -> np.ndarray:
        return np.where(t < HOLD_S, 0.0, AMPLITUDE_M * np.sin(w * (t - HOLD_S)))

    def velocity(t: np.ndarray) -> np.ndarray:
        return np.where(t < HOLD_S, 0.0, AMPLITUDE_M * w * np.cos(w * (t - HOLD_S)))

    if sample_rate_hz > 0:
        return HermiteCommand.from_function(position, velocity, duration_s=duration,
                                            sample_rate_hz=sample_rate_hz)
    # plan-like: 31 nodes over the hold, 31 over the thrust (the planner's N)
    t = np.concatenate([np.linspace(0.0, HOLD_S, 31)[:-1],
                        HOLD_S + np.linspace(0.0, 1.0 / FREQUENCY_HZ, 31)])
    z, v = position(t), velocity(t)
    z[t == HOLD_S], v[t == HOLD_S] = 0.0, AMPLITUDE_M * w  # the thrust starts at the node
    return HermiteCommand.from_samples(t, z, v)


CASES = {
    "2kHz command": lambda: jump_command(2000.0),
    "plan-like (61 nodes)": lambda: jump_command(0),
}


def bench_case(terrain: str, case: str, repeats: int) -> dict[str, object]:
    params = load_model_params(terrain)
    command = CASES[case]()
    clear_integrator_cache()  # the first call builds the integrators
    t0 = time.perf_counter()
    result = simulator.simulate(params, command, rtol=RTOL)
    first = time.perf_counter() - t0
    warm, warm_cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        again = simulator.simulate(params, command, rtol=RTOL)
        warm.append(time.perf_counter() - t0)
        warm_cpu.append(time.process_time() - c0)
    assert again.hop_height_m == result.hop_height_m  # deterministic
    return {
        "terrain": terrain,
        "case": case,
        "simulated_s": float(result.time_s[-1] - result.time_s[0]),
        "samples": len(result.time_s),
        "events": [e.name for e in result.events],
        "hop_height_m": result.hop_height_m,
        "first_call_ms": first * 1e3,
        "warm_median_ms": statistics.median(warm) * 1e3,
        "warm_min_ms": min(warm) * 1e3,
        "warm_max_ms": max(warm) * 1e3,
        "warm_cpu_median_ms": statistics.median(warm_cpu) * 1e3,
        "repeats": repeats,
    }


def run_stepped(params: ModelParams, command: HermiteCommand, step_s: float,
                end_s: float) -> Plant:
    """Advance a plant in steps of step_s to end_s, the command fed segment by segment."""
    t, z, v = command.time_s, command.position_m, command.velocity_m_per_s
    plant = Plant(params, start_position_m=float(z[0]), start_time_s=float(t[0]))
    sent, k = 0, 0
    while True:
        k += 1
        target = min(float(t[0]) + k * step_s, end_s)
        while not plant.finished and plant.command_end_s < target + STEPPED_LEAD_S:
            last = min(sent + STEPPED_SEGMENT, len(t))
            plant.append(t[sent:last], z[sent:last], v[sent:last])
            sent = last
            if sent == len(t):
                plant.finish()
        plant.advance_to(target)
        if target >= end_s:
            return plant


def bench_stepped(terrain: str, case: str, repeats: int) -> list[dict[str, object]]:
    """Whole-command run against stepped runs at each servo period (per simulated second)."""
    params = load_model_params(terrain)
    command = CASES[case]()
    whole = simulator.simulate(params, command, rtol=RTOL)  # builds (or reuses) integrators
    t0, t_end = float(command.time_s[0]), float(whole.time_s[-1])
    span = t_end - t0
    whole_wall = []
    for _ in range(repeats):
        c = time.perf_counter()
        simulator.simulate(params, command, rtol=RTOL)
        whole_wall.append(time.perf_counter() - c)
    whole_ms = statistics.median(whole_wall) * 1e3 / span
    rows = []
    for label, step_s in STEPS_S.items():
        plant = run_stepped(params, command, step_s, t_end)  # builds the servo integrators
        wall, cpu = [], []
        for _ in range(repeats):
            c, p = time.perf_counter(), time.process_time()
            plant = run_stepped(params, command, step_s, t_end)
            wall.append(time.perf_counter() - c)
            cpu.append(time.process_time() - p)
        hop, ref = plant.hop_height_m, whole.hop_height_m
        stepped_ms = statistics.median(wall) * 1e3 / span
        rows.append({
            "terrain": terrain,
            "case": case,
            "step": label,
            "simulated_s": span,
            "whole_median_ms_per_s": whole_ms,
            "stepped_median_ms_per_s": stepped_ms,
            "stepped_cpu_median_ms_per_s": statistics.median(cpu) * 1e3 / span,
            "ratio_stepped_whole": stepped_ms / whole_ms,
            "us_per_step": statistics.median(wall) * 1e6 / math.ceil(span / step_s - 1e-9),
            "hop_difference_m": None if hop is None or ref is None else hop - ref,
            "same_events": [e.name for e in plant.events if e.time_s <= t_end]
            == [e.name for e in whole.events],
            "repeats": repeats,
        })
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=20, help="warm calls per case")
    parser.add_argument("--terrain", action="append", help="terrain(s) (default: both)")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    parser.add_argument("--no-stepped", action="store_true",
                        help="skip the stepped-plant comparison")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    terrains = args.terrain or ["rigid", "poppy_seeds"]
    rows = [bench_case(t, c, args.repeats) for t in terrains for c in CASES]
    stepped = [] if args.no_stepped else [
        row for t in terrains for c in CASES for row in bench_stepped(t, c, args.repeats)]
    if args.json:
        print(json.dumps({"rtol": RTOL, "target_warm_median_ms": TARGET_MS,
                          "python": platform.python_version(), "machine": platform.machine(),
                          "rows": rows, "stepped": stepped}, indent=1))
        return 0
    print(f"simulate(): ~0.5 s jump, rtol {RTOL:g}, {args.repeats} warm repeats "
          f"(target: warm median < {TARGET_MS:g} ms)")
    header = (f"{'terrain':<12} {'case':<21} {'sim s':>6} {'hop mm':>7} {'first ms':>9} "
              f"{'median ms':>10} {'min ms':>7} {'max ms':>7} {'cpu ms':>7}  ok")
    print(header)
    print("-" * len(header))
    for r in rows:
        hop = "-" if r["hop_height_m"] is None else f"{r['hop_height_m'] * 1e3:.2f}"
        ok = "yes" if r["warm_median_ms"] < TARGET_MS else "NO"
        print(f"{r['terrain']:<12} {r['case']:<21} {r['simulated_s']:>6.3f} {hop:>7} "
              f"{r['first_call_ms']:>9.1f} {r['warm_median_ms']:>10.1f} {r['warm_min_ms']:>7.1f} "
              f"{r['warm_max_ms']:>7.1f} {r['warm_cpu_median_ms']:>7.1f}  {ok}")
    if stepped:
        print()
        print(f"stepped Plant vs whole-command simulate(): ms per simulated second, medians of "
              f"{args.repeats} (command fed {STEPPED_SEGMENT} samples at a time, "
              f"{STEPPED_LEAD_S * 1e3:g} ms ahead)")
        header = (f"{'terrain':<12} {'case':<21} {'step':>6} {'whole':>7} {'stepped':>8} "
                  f"{'cpu':>7} {'ratio':>6} {'us/step':>8} {'hop diff um':>11}  events")
        print(header)
        print("-" * len(header))
        for r in stepped:
            diff = r["hop_difference_m"]
            hop = "-" if diff is None else f"{diff * 1e6:+.4f}"  # type: ignore[operator]
            print(f"{r['terrain']:<12} {r['case']:<21} {r['step']:>6} "
                  f"{r['whole_median_ms_per_s']:>7.1f} {r['stepped_median_ms_per_s']:>8.1f} "
                  f"{r['stepped_cpu_median_ms_per_s']:>7.1f} {r['ratio_stepped_whole']:>6.1f} "
                  f"{r['us_per_step']:>8.1f} {hop:>11}  "
                  f"{'same' if r['same_events'] else 'DIFFER'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
