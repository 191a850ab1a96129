"""``terrain-jump simulate``: execute a plan (or a test command) open loop in the model.

    terrain-jump simulate PLAN.json [--terrain NAME] [--until rest|apex] [--json]
                          [--plot FILE.png]
    terrain-jump simulate --command sine:amplitude=20mm,frequency=10,cycles=1 --terrain rigid

By default the run goes on through the landing until the robot is at rest and
reports the landing's peak forces and the settled state; ``--until apex`` stops
at the jump's apex (plus the rod's own peak), as the planner's hop check does.

A plan's z_d / zdot_d samples are executed as the drive would (cubic Hermite
between samples); ``--terrain`` may differ from the plan's own terrain (a
rigid-ground plan executed on grains is the paper's control experiment) and
defaults to it. ``--scale KEY=FACTOR`` multiplies a model parameter (model
mismatch, repeatable); ``--no-current-limit`` lets F_m exceed the drive's
peak current.

Every input is checked before anything is simulated or written: a bad input
prints one ``terrain-jump simulate: error: ...`` line on stderr and exits 2.
"""

from __future__ import annotations

import argparse
import json
import math
import re
from pathlib import Path
from typing import Any

from terrain_jump.cli.exits import EXIT_OK, UsageError, exit_code_for, report_error
from terrain_jump.commands import HermiteCommand
from terrain_jump.errors import TerrainJumpError

PROG = "terrain-jump simulate"

_SINE_KEYS = {"amplitude", "frequency", "cycles", "rate"}
_LENGTH_UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
# Sane sizes: a jump lasts a fraction of a second; beyond these a run takes minutes
# or gigabytes. A stroke of this robot is centimetres.
MAX_COMMAND_DURATION_S = 10.0
MAX_COMMAND_SAMPLES = 200_000
MAX_AMPLITUDE_M = 0.5
MAX_SCALE_FACTOR = 1000.0
MIN_RTOL = 1e-12


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``simulate`` subcommand to the ``terrain-jump`` parser."""
    parser = subparsers.add_parser(
        "simulate",
        help="simulate a plan or a test command on a terrain",
        description="Execute an actuator command open loop in the hopper + drive + terrain "
        "model, from rest, and report the jump (hop height = CoM-apex rise of the rod).",
        epilog="Command syntax: sine:amplitude=A,frequency=F[,cycles=N][,rate=HZ] with A in "
        "metres or with a unit (20mm), F in Hz, N cycles (default 1), rate the sampling rate "
        "of the command in Hz (default 2000). Scale keys are group.field, e.g. "
        "terrain.drag_factor, robot.spring_stiffness_n_per_m, drive.position_gain_per_s.",
    )
    parser.add_argument("plan", nargs="?", metavar="PLAN.json",
                        help="plan file written by the planner (or give --command)")
    parser.add_argument("--command", dest="command_spec", metavar="SPEC",
                        help="a test command instead of a plan, e.g. "
                        "sine:amplitude=20mm,frequency=10,cycles=1")
    parser.add_argument("--terrain", metavar="NAME",
                        help="terrain profile to execute on (default: the plan's terrain; "
                        "required with --command)")
    parser.add_argument("--scale", action="append", default=[], metavar="KEY=FACTOR",
                        help="multiply a model parameter (model mismatch); repeatable")
    parser.add_argument("--no-current-limit", action="store_true",
                        help="do not saturate the motor force at the drive's peak current")
    parser.add_argument("--params-dir", metavar="DIR", help="parameter directory "
                        "(default: $TERRAIN_JUMP_PARAMS or the repository's params/)")
    parser.add_argument("--rtol", type=float, default=1e-8, help="integrator relative tolerance")
    parser.add_argument("--until", choices=("rest", "apex"), default="rest",
                        help="run through the landing to rest (default), or stop at the "
                        "jump's apex")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object instead of the text report")
    parser.add_argument("--plot", metavar="FILE.png",
                        help="draw z_m, z_r, z_f, z_d and F_m over time, phases shaded")
    parser.set_defaults(func=run)
    return parser


# --- parsing helpers (pure, tested directly) -----------------------------------


def _number(text: str, what: str) -> float:
    if not re.fullmatch(_NUMBER, text.strip()):
        raise UsageError(f"{what} must be a number, got {text!r}")
    value = float(text)
    if not math.isfinite(value):
        raise UsageError(f"{what} must be finite, got {text!r}")
    return value


def _length(text: str, what: str) -> float:
    match = re.fullmatch(rf"\s*({_NUMBER})\s*([a-z]*)\s*", text)
    if match is None or match.group(2) not in ("", *_LENGTH_UNITS):
        raise UsageError(
            f"{what} must be a length in metres or with a unit ({', '.join(_LENGTH_UNITS)}), "
            f"got {text!r}"
        )
    return float(match.group(1)) * _LENGTH_UNITS.get(match.group(2) or "m", 1.0)


def parse_command_spec(spec: str) -> HermiteCommand:
    """``sine:amplitude=..,frequency=..[,cycles=..][,rate=..]`` -> a command."""
    kind, sep, rest = spec.partition(":")
    if kind.strip() != "sine" or not sep:
        raise UsageError(
            f"--command must look like sine:amplitude=A,frequency=F[,cycles=N], got {spec!r}"
        )
    values: dict[str, str] = {}
    for item in rest.split(","):
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or not key or not value.strip():
            raise UsageError(f"--command: expected key=value, got {item!r} in {spec!r}")
        if key not in _SINE_KEYS:
            raise UsageError(
                f"--command: unknown key {key!r}; sine takes {', '.join(sorted(_SINE_KEYS))}"
            )
        if key in values:
            raise UsageError(f"--command: {key!r} given twice")
        values[key] = value
    missing = sorted({"amplitude", "frequency"} - set(values))
    if missing:
        raise UsageError(f"--command: missing {', '.join(missing)} in {spec!r}")
    amplitude = _length(values["amplitude"], "--command amplitude")
    frequency = _number(values["frequency"], "--command frequency")
    cycles = _number(values.get("cycles", "1"), "--command cycles")
    rate = _number(values.get("rate", "2000"), "--command rate")
    if frequency <= 0 or cycles <= 0 or rate <= 0:
        raise UsageError("--command: frequency, cycles and rate must be > 0")
    if not math.isfinite(amplitude) or abs(amplitude) > MAX_AMPLITUDE_M:
        raise UsageError(f"--command: amplitude must be at most {MAX_AMPLITUDE_M:g} m, "
                         f"got {values['amplitude']!r}")
    duration_s = cycles / frequency
    if duration_s > MAX_COMMAND_DURATION_S:
        raise UsageError(f"--command: {cycles:g} cycles at {frequency:g} Hz last "
                         f"{duration_s:g} s, at most {MAX_COMMAND_DURATION_S:g} s")
    if duration_s * rate > MAX_COMMAND_SAMPLES:
        raise UsageError(f"--command: {duration_s:g} s at {rate:g} Hz is "
                         f"{duration_s * rate:.3g} samples, at most {MAX_COMMAND_SAMPLES}")
    if rate < 8 * frequency:
        raise UsageError(
            f"--command: rate {rate:g} Hz is too coarse for a {frequency:g} Hz sine "
            f"(needs >= {8 * frequency:g} Hz)"
        )
    return HermiteCommand.sine(
        amplitude_m=amplitude, frequency_hz=frequency, cycles=cycles, sample_rate_hz=rate
    )


def parse_scales(items: list[str]) -> dict[str, float]:
    """``KEY=FACTOR`` strings -> {key: factor} (validation of the key is ModelParams')."""
    factors: dict[str, float] = {}
    for item in items:
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or not key:
            raise UsageError(f"--scale expects KEY=FACTOR, got {item!r}")
        if key in factors:
            raise UsageError(f"--scale: {key!r} given twice")
        factor = _number(value, f"--scale {key}")
        if factor < 0:
            raise UsageError(f"--scale {key}: factor must be >= 0, got {value!r}")
        if factor > MAX_SCALE_FACTOR:
            raise UsageError(f"--scale {key}: factor must be at most {MAX_SCALE_FACTOR:g}, "
                             f"got {value!r}")
        factors[key] = factor
    return factors


def _check_output_path(path_text: str) -> Path:
    from terrain_jump.cli.args import PLOT_SUFFIXES, output_file_problem

    problem = output_file_problem(path_text, "--plot", suffixes=PLOT_SUFFIXES)
    if problem:
        raise UsageError(problem)
    return Path(path_text)


# --- the subcommand ---------------------------------------------------------


def _prepare(args: argparse.Namespace) -> tuple[Any, HermiteCommand, str, Path | None]:
    """Validate every input; returns (params, command, source description, plot path)."""
    from terrain_jump.params import load_model_params
    from terrain_jump.plan import load_plan

    if (args.plan is None) == (args.command_spec is None):
        raise UsageError("give either a PLAN.json file or --command SPEC (exactly one)")
    plot_path = _check_output_path(args.plot) if args.plot is not None else None
    if not (MIN_RTOL <= args.rtol < 1e-2):
        raise UsageError(f"--rtol must be in [{MIN_RTOL:g}, 0.01), got {args.rtol!r}")
    factors = parse_scales(args.scale)
    terrain = args.terrain
    if args.plan is not None:
        plan = load_plan(args.plan)
        command = plan.command()
        terrain = terrain or plan.terrain
        source = f"plan {plan.id!r} ({args.plan}, made for {plan.terrain})"
    else:
        command = parse_command_spec(args.command_spec)
        if not terrain:
            raise UsageError("--terrain NAME is required with --command")
        source = f"command {args.command_spec}"
    params = load_model_params(terrain, args.params_dir)
    if factors:
        params = params.scaled(factors)
        params.check_ranges("--scale")  # a scaled value the model cannot take (a 0 stiffness)
    return params, command, source, plot_path


def run(args: argparse.Namespace) -> int:
    """Entry point of ``terrain-jump simulate`` (returns the exit code)."""
    try:
        params, command, source, plot_path = _prepare(args)
    except (UsageError, TerrainJumpError) as exc:
        return report_error(PROG, str(exc))

    from terrain_jump.simulation.simulator import simulate

    try:
        result = simulate(params, command, rtol=args.rtol,
                          saturate_current=not args.no_current_limit, until=args.until)
    except TerrainJumpError as exc:  # bad input exits 2, a simulation that failed 1
        return report_error(PROG, str(exc), exit_code_for(exc))

    if plot_path is not None:
        from terrain_jump.plots.simulation import plot_simulation

        title = f"{params.terrain.name}: {result.message}"
        limit = None if args.no_current_limit else params.drive.peak_force_n
        plot_simulation(result, plot_path, title=title, motor_force_limit_n=limit)

    summary = result.summary()
    limits = params.limits
    beyond = beyond_limits(summary, max_motor_force_n=limits.max_motor_force_n,
                           max_actuator_stroke_m=limits.max_actuator_stroke_m,
                           min_rod_foot_distance_m=limits.min_rod_foot_distance_m)
    if args.json:
        out = {
            **summary,
            "terrain": params.terrain.name,
            "source": source,
            "scale": parse_scales(args.scale),
            "current_limit": not args.no_current_limit,
            "motor_force_limit_n": params.drive.peak_force_n,
            "task_limits": {"max_motor_force_n": limits.max_motor_force_n,
                            "max_actuator_stroke_m": limits.max_actuator_stroke_m,
                            "min_rod_foot_distance_m": limits.min_rod_foot_distance_m},
            "beyond_limits": beyond,
            "parameters_fingerprint": params.fingerprint(),
            "plot": str(plot_path) if plot_path is not None else None,
        }
        print(json.dumps(out, indent=1))
    else:
        print(format_report(summary, terrain=params.terrain.name, source=source,
                            force_limit_n=None if args.no_current_limit
                            else params.drive.peak_force_n,
                            stroke_limit_m=limits.max_actuator_stroke_m,
                            task_force_limit_n=limits.max_motor_force_n,
                            min_distance_m=limits.min_rod_foot_distance_m))
        if plot_path is not None:
            print(f"plot: {plot_path}")
    return EXIT_OK


def _mm(value: object) -> str:
    return "-" if value is None else f"{float(value) * 1e3:.2f} mm"  # type: ignore[arg-type]


def _ms(value: object) -> str:
    return "-" if value is None else f"{float(value) * 1e3:.2f} ms"  # type: ignore[arg-type]


def beyond_limits(
    summary: dict[str, Any], *, max_motor_force_n: float, max_actuator_stroke_m: float,
    min_rod_foot_distance_m: float,
) -> list[str]:
    """The task limits (params' ``limits:``, those a plan is made under) a run went beyond."""
    out = []
    if summary["peak_motor_force_n"] > max_motor_force_n:
        out.append("max_motor_force_n")
    if summary["max_actuator_stroke_m"] > max_actuator_stroke_m:
        out.append("max_actuator_stroke_m")
    if summary["min_rod_foot_distance_m"] < min_rod_foot_distance_m:
        out.append("min_rod_foot_distance_m")
    return out


def _left_ground(summary: dict[str, Any]) -> str:
    """yes (a jump), "foot only" (a liftoff without an apex above it) or no."""
    if summary["left_ground"]:
        return "yes"
    if any(e["name"] == "liftoff" for e in summary.get("events", [])):
        return "the foot only (no jump)"
    return "no"


def format_report(
    summary: dict[str, Any], *, terrain: str, source: str, force_limit_n: float | None,
    stroke_limit_m: float | None = None, task_force_limit_n: float | None = None,
    min_distance_m: float | None = None,
) -> str:
    """The human-readable report of one run; a value beyond its task limit is flagged."""
    limit = f" (limit {force_limit_n:.2f} N)" if force_limit_n else " (no current limit)"
    if task_force_limit_n is not None and summary["peak_motor_force_n"] > task_force_limit_n:
        limit += f"  BEYOND the task limit of {task_force_limit_n:.2f} N"
    stroke = ""
    if stroke_limit_m is not None:
        over = summary["max_actuator_stroke_m"] > stroke_limit_m
        stroke = f"  ({'BEYOND the limit' if over else 'limit'} {stroke_limit_m * 1e3:.2f} mm)"
    distance = ""
    if min_distance_m is not None:
        under = summary["min_rod_foot_distance_m"] < min_distance_m
        distance = f"  ({'BELOW the limit' if under else 'limit'} {min_distance_m * 1e3:.2f} mm)"
    lines = [
        f"terrain:            {terrain}",
        f"executed:           {source}",
        f"result:             {summary['message']}",
        f"left ground:        {_left_ground(summary)}",
        f"hop height:         {_mm(summary['hop_height_m'])}  (CoM-apex rise of the rod)",
        f"rod peak height:    {_mm(summary['rod_peak_height_m'])}",
        f"liftoff time:       {_ms(summary['liftoff_time_s'])}",
        f"apex time:          {_ms(summary['apex_time_s'])}",
        f"peak motor force:   {summary['peak_motor_force_n']:.2f} N{limit}",
        f"max stroke:         {_mm(summary['max_actuator_stroke_m'])}{stroke}",
        f"min rod-foot dist.: {_mm(summary['min_rod_foot_distance_m'])}{distance}",
    ]
    if summary.get("until") == "rest":
        settled = summary.get("settled")
        lines += [
            f"landing time:       {_ms(summary['landing_time_s'])}",
            f"landing peak F_m:   {_n(summary['landing_peak_motor_force_n'])}",
            f"landing peak F_g:   {_n(summary['landing_peak_ground_force_n'])}  (ground "
            "force after the impact)",
            f"at rest from:       {_ms(summary['rest_time_s'])}",
        ]
        if settled is not None:
            lines += [
                f"settled stroke:     {_mm(settled['stroke_m'])}",
                f"settled rod height: {_mm(settled['rod_height_m'])}  (above its start)",
                f"settled foot:       {_mm(settled['foot_height_m'])}",
            ]
    return "\n".join(lines)


def _n(value: object) -> str:
    return "-" if value is None else f"{float(value):.2f} N"  # type: ignore[arg-type]
