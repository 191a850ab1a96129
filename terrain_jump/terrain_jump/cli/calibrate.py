"""``terrain-jump calibrate``: fit terrain or drive parameters to recorded jumps.

    terrain-jump calibrate --terrain poppy_seeds --param b [--param k_sh ...]
                           BAG_OR_DIR... [--apex-sigma M] [--json] [--out PROFILE.yaml]

Each bag (a directory of bags stands for the bags in it) gives a plan and the
apex the camera saw; the plans are re-simulated on the terrain's parameter set
with the named parameters scaled, and the factors fitted by least squares on the
apex heights (:mod:`terrain_jump.analysis.calibration`). Prints the fit with its
standard errors and the residual of every jump; ``--out`` writes the calibrated
terrain as a new profile (``params/terrains`` format).

Exit codes: 0 fitted, 1 the fit did not converge, 2 bad input (an unknown
parameter, a bag without a plan or apex, a directory without bags).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from terrain_jump.analysis.calibration import (
    CalibrationError,
    CalibrationResult,
    calibrate,
    find_bags,
    load_calibration_jump,
    resolve_parameter,
    write_profile,
)
from terrain_jump.cli.args import output_file_problem, output_path, positive_float
from terrain_jump.cli.exits import EXIT_FAILED, EXIT_OK, report_error
from terrain_jump.errors import TerrainJumpError
from terrain_jump.params import load_model_params, terrain_names
from terrain_jump.resources import default_params_dir

PROG = "terrain-jump calibrate"


def add_parser(subparsers: Any) -> None:
    """Register ``calibrate``."""
    parser = subparsers.add_parser(
        "calibrate", help="fit terrain or drive parameters to recorded jumps (least squares "
        "on the apex heights)",
        description="Re-simulate the plans of recorded jump bags on a terrain's parameters "
        "with the named parameters scaled, and fit the factors by least squares on the "
        "observed apex heights. Prints the fit with its standard errors and the residual of "
        "every jump; --out writes the calibrated terrain profile. Exit code: 0 fitted, 1 no "
        "convergence, 2 bad input.")
    parser.add_argument("bags", nargs="+", metavar="BAG_OR_DIR",
                        help="jump bags, or directories holding them")
    parser.add_argument("--terrain", required=True, metavar="NAME",
                        help="the terrain the jumps were executed on (its profile is the "
                        "starting point)")
    parser.add_argument("--param", action="append", required=True, metavar="NAME",
                        help="a parameter to fit (repeatable): group.field, an alias as in "
                        "mismatch files (terrain.b) or a bare symbol (b, k_sh, sigma, P_P, "
                        "V_P)")
    parser.add_argument("--params-dir", type=Path, default=None, metavar="DIR",
                        help="directory with robot.yaml and terrains/ (default: the repo's "
                        "params/)")
    parser.add_argument("--apex-sigma", type=positive_float, default=None, metavar="M",
                        help="[m] the apex measurement's standard deviation for the "
                        "uncertainties (default: estimated from the residuals)")
    parser.add_argument("--out", type=output_path, default=None, metavar="PROFILE.yaml",
                        help="write the calibrated terrain profile here")
    parser.add_argument("--name", default=None, metavar="NAME",
                        help="the new profile's name (default: the --out file's stem)")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    parser.set_defaults(func=run_calibrate)


def _text(result: CalibrationResult) -> str:
    lines = [f"calibration on {result.terrain}: {len(result.jumps)} jumps, "
             f"{result.evaluations} evaluations ({result.message})"]
    for p in result.parameters:
        std = "" if p.factor_std is None else f" +/- {p.factor_std:.4f}"
        lines.append(f"  {p.name}: factor {p.factor:.4f}{std}  ({p.base_value:.6g} -> "
                     f"{p.value:.6g})")
    if result.sigma_m is None:
        lines.append("  no uncertainty: as many parameters as jumps (give --apex-sigma)")
    else:
        lines.append(f"  apex sigma {result.sigma_m * 1e3:.3f} mm ({result.sigma_source})")
    lines.append(f"  RMS residual {result.rms_residual_m * 1e3:.3f} mm")
    for jump, sim, res in zip(result.jumps, result.simulated_apex_height_m,
                              result.residuals_m, strict=True):
        lines.append(f"  {jump.bag.name}: target {jump.plan.target_apex_height_m * 1e3:.1f} mm,"
                     f" observed {jump.observed_apex_height_m * 1e3:.2f} mm, fitted "
                     f"{sim * 1e3:.2f} mm, residual {res * 1e3:+.3f} mm")
    return "\n".join(lines)


def run_calibrate(args: argparse.Namespace) -> int:
    """Load the bags, fit, print, write the profile."""
    params_dir = args.params_dir or default_params_dir()
    known = terrain_names(params_dir)
    if args.terrain not in known:
        return report_error(PROG, f"unknown terrain {args.terrain!r}; known terrains: "
                            f"{', '.join(known)}")
    if args.out is not None:
        problem = output_file_problem(args.out, "--out", suffixes=(".yaml", ".yml"))
        if problem:
            return report_error(PROG, problem)
    try:
        names = [resolve_parameter(n) for n in args.param]
        params = load_model_params(args.terrain, params_dir)
        jumps = [load_calibration_jump(bag) for bag in find_bags(args.bags)]
        result = calibrate(jumps, params, names, apex_sigma_m=args.apex_sigma)
    except (CalibrationError, TerrainJumpError) as exc:
        return report_error(PROG, str(exc))
    if args.out is not None:
        try:
            write_profile(result, args.out, args.name)
        except (CalibrationError, TerrainJumpError, ValueError) as exc:
            return report_error(PROG, str(exc))
    if args.json:
        data = result.as_dict()
        data["profile"] = None if args.out is None else str(args.out)
        print(json.dumps(data, indent=2))
    else:
        print(_text(result))
        if args.out is not None:
            print(f"profile written to {args.out}")
    return EXIT_OK if result.success else EXIT_FAILED
