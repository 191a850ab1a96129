"""Which unknowns reproduce the paper's control group? A study, run by hand.

The paper (section V) executed rigid-ground plans on poppy seeds: the 60 mm plan
reached 40 mm, the 90 mm plan 23 mm. With the shipped poppy_seeds profile the
simulator gives about -2 mm and 6 mm. The rigid plans do not depend on any granular
parameter, so the question is one of execution only: which scale factors of the
grains' static stiffness k_sh (eq 9), the cone term's sigma (eq 10), the drag factor
b (eq 11), and the drive's gain multiplier make the simulated execution of the two
rigid plans reach 40 and 23 mm?

    .venv/bin/python bench/calibrate_paper.py [--workers 2] [--json] [--quick]

Stages: (1) a log-spaced grid over (k_sh, sigma) at b = 1 and at b in {0.5, 2},
(2) bounded least squares (scipy) from the best grid points over k_sh, sigma, b,
(3) with the best factors as a granular profile, plan the poppy seeds group
(granular plans on the calibrated grains) to check it still plans and hits, and
the inversion (the 90 mm plan reaching less than the 60 mm one) over the grid.
Bounds (physically sensible for loose 1 mm seeds, a judgement): k_sh and sigma
x0.25 to x12, b x0.25 to x4, drive gain multiplier x0.8 to x1.2.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

import numpy as np

from terrain_jump.params import load_model_params
from terrain_jump.planning.planner import plan_jump
from terrain_jump.simulation.mismatch import apply_scale_factors
from terrain_jump.simulation.simulator import simulate

PAPER_MM = {0.06: 40.0, 0.09: 23.0}
KEYS = ("terrain.penetration_stiffness_n_per_m", "terrain.resistive_stress_n_per_m3",
        "terrain.drag_factor", "drive.gain_multiplier")
SHORT = {KEYS[0]: "k_sh", KEYS[1]: "sigma", KEYS[2]: "b", KEYS[3]: "gain"}
BOUNDS = {KEYS[0]: (0.25, 12.0), KEYS[1]: (0.25, 12.0), KEYS[2]: (0.25, 4.0),
          KEYS[3]: (0.8, 1.2)}

_COMMANDS: dict[float, object] = {}


def _commands() -> dict[float, object]:
    if not _COMMANDS:
        rigid = load_model_params("rigid")
        for target in PAPER_MM:
            outcome = plan_jump(rigid, target)
            assert outcome.plan is not None, outcome.message
            _COMMANDS[target] = outcome.plan.command()
    return _COMMANDS


def apexes_mm(factors: dict[str, float]) -> dict[float, float]:
    """The rigid plans' apex [mm] on poppy seeds scaled by ``factors`` (0: no jump)."""
    poppy = apply_scale_factors(load_model_params("poppy_seeds"), factors)
    out = {}
    for target, command in _commands().items():
        sim = simulate(poppy, command)  # type: ignore[arg-type]
        out[target] = 1e3 * (sim.hop_height_m if sim.hop_height_m is not None else 0.0)
    return out


def _point(factors: dict[str, float]) -> tuple[dict[str, float], dict[float, float]]:
    return factors, apexes_mm(factors)


def residuals_mm(apex: dict[float, float]) -> list[float]:
    """Simulated minus paper apex [mm] at 60 and 90 mm."""
    return [apex[t] - PAPER_MM[t] for t in sorted(PAPER_MM)]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--quick", action="store_true", help="a coarse grid only")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    start = time.perf_counter()
    levels = [1.0, 3.0, 6.0, 12.0] if args.quick else [0.5, 1.0, 2.0, 3.0, 4.5, 6.0, 8.0, 12.0]
    grid = [{KEYS[0]: k, KEYS[1]: s, KEYS[2]: b}
            for b in ([1.0] if args.quick else [0.5, 1.0, 2.0])
            for k, s in itertools.product(levels, levels)]
    with ProcessPoolExecutor(args.workers, mp_context=get_context("spawn")) as pool:
        points = list(pool.map(_point, grid))
    rows = []
    for factors, apex in points:
        res = residuals_mm(apex)
        rows.append({"factors": factors, "apex_mm": apex, "residual_mm": res,
                     "cost": math.hypot(*res), "inversion": apex[0.09] < apex[0.06]})
    rows.sort(key=lambda r: r["cost"])
    best_grid = rows[0]

    from scipy.optimize import least_squares

    fit_keys = KEYS[:4]
    lo = np.log([BOUNDS[k][0] for k in fit_keys])
    hi = np.log([BOUNDS[k][1] for k in fit_keys])

    def fun(x: np.ndarray) -> list[float]:
        factors = dict(zip(fit_keys, np.exp(x).tolist()))
        return residuals_mm(apexes_mm(factors))

    fits = []
    for row in rows[:2]:
        x0 = np.log([row["factors"].get(k, 1.0) for k in fit_keys])
        x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
        sol = least_squares(fun, x0, bounds=(lo, hi), diff_step=0.02, max_nfev=30)
        factors = dict(zip(fit_keys, np.exp(sol.x).tolist()))
        apex = apexes_mm(factors)
        fits.append({"factors": factors, "apex_mm": apex, "residual_mm": residuals_mm(apex),
                     "nfev": sol.nfev, "from": row["factors"]})
    fits.sort(key=lambda f: math.hypot(*f["residual_mm"]))
    best = fits[0]

    # The calibrated grains as the planner's terrain: do granular plans still work?
    calibrated = apply_scale_factors(load_model_params("poppy_seeds"),
                                     {k: v for k, v in best["factors"].items()
                                      if k.startswith("terrain.")})
    granular = {}
    for target in (0.03, 0.06, 0.09):
        outcome = plan_jump(calibrated, target)
        if outcome.plan is None:
            granular[target] = {"planned": False, "message": outcome.message}
            continue
        sim = simulate(calibrated, outcome.plan.command())
        granular[target] = {"planned": True, "apex_mm": 1e3 * (sim.hop_height_m or 0.0)}
    inversions = [r for r in rows if r["inversion"]]
    report = {
        "paper_mm": PAPER_MM, "shipped": apexes_mm({}),
        "grid_points": len(rows), "best_grid": best_grid, "fits": fits, "best": best,
        "granular_on_calibrated": granular,
        "inversion_points": [{"factors": r["factors"], "apex_mm": r["apex_mm"]}
                             for r in inversions],
        "max_inversion_mm": max((r["apex_mm"][0.06] - r["apex_mm"][0.09] for r in rows),
                                default=None),
        "time_s": time.perf_counter() - start,
    }
    if args.json:
        print(json.dumps(report, indent=1, default=str))
        return 0
    print(f"paper: 60 -> 40 mm, 90 -> 23 mm; shipped profile: "
          f"60 -> {report['shipped'][0.06]:.1f} mm, 90 -> {report['shipped'][0.09]:.1f} mm")
    print(f"grid of {len(rows)} points, best five:")
    for r in rows[:5]:
        f = ", ".join(f"{SHORT[k]} x{v:g}" for k, v in r["factors"].items())
        print(f"  {f}: 60 -> {r['apex_mm'][0.06]:.1f}, 90 -> {r['apex_mm'][0.09]:.1f} mm "
              f"(residuals {r['residual_mm'][0]:+.1f}, {r['residual_mm'][1]:+.1f})")
    for fit in fits:
        f = ", ".join(f"{SHORT[k]} x{v:.2f}" for k, v in fit["factors"].items())
        print(f"least squares: {f}: 60 -> {fit['apex_mm'][0.06]:.1f}, 90 -> "
              f"{fit['apex_mm'][0.09]:.1f} mm (residuals {fit['residual_mm'][0]:+.1f}, "
              f"{fit['residual_mm'][1]:+.1f} mm, {fit['nfev']} evaluations)")
    print(f"inversion (90 mm plan below the 60 mm one): {len(inversions)} of {len(rows)} "
          f"grid points; largest 60-minus-90 difference {report['max_inversion_mm']:+.1f} mm")
    for r in sorted(inversions, key=lambda r: r["apex_mm"][0.09] - r["apex_mm"][0.06])[:6]:
        f = ", ".join(f"{SHORT[k]} x{v:g}" for k, v in r["factors"].items())
        print(f"  inversion at {f}: 60 -> {r['apex_mm'][0.06]:.1f}, 90 -> "
              f"{r['apex_mm'][0.09]:.1f} mm")
    for target, g in granular.items():
        text = f"{g['apex_mm']:.1f} mm" if g["planned"] else f"no plan ({g['message']})"
        print(f"granular plan on the calibrated grains, {target * 1e3:.0f} mm: {text}")
    print(f"{report['time_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
