"""Calibration from recorded jumps: fit terrain or drive parameters to observed apexes.

The paper tuned its drag factor b (eq 11) to one jump by trial. Here every
recorded jump of the suite (one bag each: its ``/jump_plan`` and the observer's
``/apex``, or the raw ``/rod_track`` to detect it from) is re-simulated
(:func:`terrain_jump.simulation.simulator.simulate` on the plan's command) on the
chosen terrain's parameter set with the fitted parameters multiplied by factors
``x``, and ``x`` is found by least squares on the apex heights::

    r_i(x) = h_sim(plan_i; params scaled by x) - h_observed_i

(``scipy.optimize.least_squares``, bounded factors). The uncertainty is the
Gauss-Newton covariance from the Jacobian at the solution,
``cov = s^2 (J^T J)^-1``, with ``s`` the apex measurement's standard deviation
when given, else estimated from the residuals (``s^2 = sum r^2 / (m - n)``, which
needs more jumps than parameters). The fitted terrain becomes a new profile in
the ``params/terrains`` format; drive parameters live in ``robot.yaml``, so their
fit is reported (and written as a comment of the profile), not written into it.

Parameter names are those :mod:`terrain_jump.simulation.mismatch` accepts
(``terrain.drag_factor``, its alias ``terrain.b``, ``drive.P_P``...), and the bare
symbols ``b``, ``k_sh``, ``sigma``, ``P_P``, ``V_P``... for short.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy.optimize import least_squares

from terrain_jump import topics
from terrain_jump.analysis.jump_report import report_jump_bag
from terrain_jump.bags.errors import BagError
from terrain_jump.bags.messages import plan_from_message
from terrain_jump.bags.reader import bag_info, read_messages
from terrain_jump.errors import ParameterError, TerrainJumpError
from terrain_jump.files import atomic_write_text
from terrain_jump.observation.apex import ObservationError, detect_apex
from terrain_jump.params import ModelParams, TerrainParams
from terrain_jump.plan import Plan
from terrain_jump.simulation.mismatch import ALIASES, MismatchError, scalable_parameters
from terrain_jump.simulation.simulator import simulate

__all__ = [
    "CalibrationError", "CalibrationJump", "CalibrationResult", "FittedParameter",
    "calibrate", "find_bags", "load_calibration_jump", "profile_yaml", "resolve_parameter",
    "write_profile",
]

FACTOR_BOUNDS = (0.1, 10.0)  # a factor outside this is no calibration but another model
# Relative finite-difference step of the Jacobian: far above the simulator's
# tolerance (rtol 1e-8), small against the curvature of h(x).
DIFF_STEP = 1e-3
MAX_FUNCTION_EVALUATIONS = 200
# The simulated camera: the sim rig's (and the paper's) 1 kHz, frames of the ball at
# rest before motion, and the flight simulated long enough past the apex for the fit.
CAMERA_RATE_HZ = 1000.0
REST_FRAMES = 50
POST_APEX_S = 0.08


class CalibrationError(TerrainJumpError, ValueError):
    """Calibration input that cannot be used (a bag without a plan or apex, an unknown
    parameter, no bags at all)."""


@dataclass(frozen=True)
class CalibrationJump:
    """One recorded jump: its plan and the apex the camera saw (``apex_source``:
    "apex" when the observer's /apex was recorded, "rod_track" when re-detected)."""

    bag: Path
    plan: Plan
    observed_apex_height_m: float
    apex_source: str
    # The observer's apex fit (detect_apex's top_fraction, fit_gravity) from the bag's
    # metadata; empty: unknown, the simulated rod's peak stands for the measurement.
    apex_fit: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class FittedParameter:
    """One fitted parameter: its factor on the profile's value, the new value, and the
    standard errors (None when they cannot be estimated)."""

    name: str
    factor: float
    factor_std: float | None
    base_value: float
    value: float

    @property
    def value_std(self) -> float | None:
        """The standard error of the value."""
        return None if self.factor_std is None else self.factor_std * self.base_value

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {"name": self.name, "factor": self.factor, "factor_std": self.factor_std,
                "base_value": self.base_value, "value": self.value,
                "value_std": self.value_std}


@dataclass(frozen=True)
class CalibrationResult:
    """The fit: parameters, per-jump residuals (simulated minus observed apex [m])."""

    terrain: str
    parameters: list[FittedParameter]
    jumps: list[CalibrationJump]
    simulated_apex_height_m: list[float]
    residuals_m: list[float]
    rms_residual_m: float
    sigma_m: float | None  # the apex std the uncertainties assume (None: none estimable)
    sigma_source: str  # "given", "residuals" or "none"
    correlation: list[list[float]] | None
    success: bool
    message: str
    evaluations: int
    params: ModelParams = field(repr=False)  # the calibrated parameter set

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "terrain": self.terrain,
            "parameters": [p.as_dict() for p in self.parameters],
            "jumps": [{"bag": str(j.bag), "plan_id": j.plan.id, "plan_terrain": j.plan.terrain,
                       "target_apex_height_m": j.plan.target_apex_height_m,
                       "observed_apex_height_m": j.observed_apex_height_m,
                       "apex_source": j.apex_source, "simulated_apex_height_m": sim,
                       "residual_m": res}
                      for j, sim, res in zip(self.jumps, self.simulated_apex_height_m,
                                             self.residuals_m, strict=True)],
            "rms_residual_m": self.rms_residual_m, "sigma_m": self.sigma_m,
            "sigma_source": self.sigma_source, "correlation": self.correlation,
            "success": self.success, "message": self.message,
            "evaluations": self.evaluations,
        }


# --- input ---------------------------------------------------------------------------------


def resolve_parameter(name: str) -> str:
    """The canonical ``group.field`` of a parameter name, alias or bare symbol (``b``);
    CalibrationError lists the names known."""
    candidates = [name] if "." in name else [f"{g}.{name}" for g in ("terrain", "drive",
                                                                        "robot")]
    known = scalable_parameters()
    for candidate in candidates:
        canonical = ALIASES.get(candidate, candidate)
        if canonical in known:
            return canonical
    symbols = sorted({key.partition(".")[2] for key in ALIASES})
    raise CalibrationError(f"unknown parameter {name!r}; known: {', '.join(known)}; "
                           f"aliases: {', '.join(ALIASES)}; symbols: {', '.join(symbols)}")


def _is_bag(path: Path) -> bool:
    return (path / "metadata.yaml").is_file() or any(
        p.suffix == ".mcap" for p in path.iterdir() if p.is_file())


def find_bags(paths: Iterable[str | os.PathLike[str]]) -> list[Path]:
    """The bag directories named, a directory that is no bag standing for the bags
    directly inside it (sorted). CalibrationError for a path that does not exist or
    a directory without bags."""
    found: list[Path] = []
    for item in paths:
        path = Path(item)
        if not path.is_dir():
            raise CalibrationError(f"{path}: no such bag or directory" if not path.exists()
                                   else f"{path} is not a bag directory")
        if _is_bag(path):
            found.append(path)
            continue
        inside = sorted(p for p in path.iterdir() if p.is_dir() and _is_bag(p))
        if not inside:
            raise CalibrationError(f"{path} holds no bags (a bag is a directory with "
                                   f"metadata.yaml and its .mcap file)")
        found.extend(inside)
    if not found:
        raise CalibrationError("no bags given")
    return found


def load_calibration_jump(path: str | os.PathLike[str]) -> CalibrationJump:
    """The plan and observed apex of one jump bag: the recorded /apex, else the apex
    detected from /rod_track. CalibrationError when the bag has no plan or neither."""
    bag = Path(path)
    try:
        info = bag_info(bag)
        present = {t.name for t in info.topics if t.message_count}
        if topics.JUMP_PLAN_TOPIC not in present:
            raise CalibrationError(f"{bag} has no plan ({topics.JUMP_PLAN_TOPIC}): not a jump "
                                   f"of the suite, or recorded without its plan")
        wanted = [t for t in (topics.JUMP_PLAN_TOPIC, topics.APEX_TOPIC) if t in present]
        plan: Plan | None = None
        apex: float | None = None
        for item in read_messages(bag, wanted):
            if item.topic == topics.JUMP_PLAN_TOPIC and plan is None:
                plan = plan_from_message(item.message)
            elif item.topic == topics.APEX_TOPIC:
                apex = float(item.message.apex_height)
        assert plan is not None  # the plan topic has messages
        source = "apex"
        if apex is None:
            if topics.ROD_TRACK_TOPIC not in present:
                raise CalibrationError(f"{bag} has no apex: neither {topics.APEX_TOPIC} nor "
                                       f"{topics.ROD_TRACK_TOPIC} was recorded")
            # The observer's fit on the raw tracking, with the observer's parameters.
            try:
                apex = report_jump_bag(bag).apex.apex_height_m
            except ObservationError as exc:
                raise CalibrationError(f"{bag} has no apex: {topics.APEX_TOPIC} was not "
                                       f"recorded and none is found in "
                                       f"{topics.ROD_TRACK_TOPIC}: {exc}") from None
            source = "rod_track"
    except BagError as exc:
        raise CalibrationError(f"cannot read {bag}: {exc}") from None
    if not math.isfinite(apex):
        raise CalibrationError(f"{bag}: the recorded apex is not a number ({apex})")
    try:
        plan.validate()
    except TerrainJumpError as exc:
        raise CalibrationError(f"{bag}: its plan cannot be simulated: {exc}") from None
    return CalibrationJump(bag, plan, apex, source, _observer_fit(info.custom_data))


def _observer_fit(custom_data: dict[str, str]) -> dict[str, Any]:
    try:
        observer = json.loads(custom_data.get("observer_parameters", "{}"))
    except ValueError:
        return {}
    if not isinstance(observer, dict):
        return {}
    fit: dict[str, Any] = {}
    top = observer.get("apex_top_fraction")
    if isinstance(top, (int, float)) and not isinstance(top, bool):
        fit["top_fraction"] = float(top)
    gravity = observer.get("apex_fit_gravity")
    if isinstance(gravity, bool):
        fit["fit_gravity"] = gravity
    return fit


# --- the fit -------------------------------------------------------------------------------


def _base_value(params: ModelParams, name: str) -> float:
    group_name, _, field_name = name.partition(".")
    group = {"robot": params.robot, "drive": params.drive, "limits": params.limits,
             "terrain": params.terrain.added_mass}[group_name]
    return float(getattr(group, field_name))


def _simulated_apex(params: ModelParams, jump: CalibrationJump) -> float:
    """The apex the camera would have measured of the simulated jump.

    The observer's number is a ballistic fit to the ball on the rod, which the
    actuator still moves near the apex: neither the CoM apex (``hop_height_m``)
    nor the rod's peak, but a few tenths of a mm from either. So the simulated rod
    is sampled as the camera samples it and put through the same fit; without the
    fit's parameters, the rod's peak stands for the measurement.
    """
    result = simulate(params, jump.plan.command(), post_apex_s=POST_APEX_S)
    if result.hop_height_m is None or result.rod_peak_height_m is None:
        return 0.0  # no flight: the camera sees no rise
    if not jump.apex_fit:
        return float(result.rod_peak_height_m)
    t = np.asarray(result.time_s, dtype=float)
    z_r = np.asarray(result.state("z_r"), dtype=float)
    z_r = z_r - z_r[0]  # the camera's heights are above the rest height
    step = 1.0 / CAMERA_RATE_HZ
    grid = np.arange(-REST_FRAMES, int(t[-1] / step) + 1) * step
    heights = np.interp(grid, t, z_r, left=0.0)  # at rest (0) before motion
    try:
        return detect_apex(grid, heights, **jump.apex_fit).apex_height_m
    except ObservationError:
        return float(result.rod_peak_height_m)


def calibrate(jumps: Sequence[CalibrationJump], params: ModelParams, names: Sequence[str], *,
              apex_sigma_m: float | None = None,
              bounds: tuple[float, float] = FACTOR_BOUNDS) -> CalibrationResult:
    """Fit factors on ``names`` (canonical or aliases) of ``params`` to the jumps' apexes.

    ``apex_sigma_m``: the apex measurement's standard deviation, for the uncertainties
    (default: estimated from the residuals when there are more jumps than parameters).
    """
    if not jumps:
        raise CalibrationError("no jumps to calibrate on")
    if not names:
        raise CalibrationError("no parameter to fit (give --param)")
    canonical = [resolve_parameter(n) for n in names]
    if len(set(canonical)) != len(canonical):
        raise CalibrationError(f"a parameter is given twice: {list(names)} -> {canonical}")
    if params.terrain.added_mass is None:
        granular = [n for n in canonical if n.startswith("terrain.")]
        if granular:
            raise CalibrationError(f"{', '.join(granular)}: the terrain "
                                   f"{params.terrain.name!r} is rigid and has no terrain "
                                   f"parameters to fit")
    if apex_sigma_m is not None and not (math.isfinite(apex_sigma_m) and apex_sigma_m > 0.0):
        raise CalibrationError(f"apex_sigma_m must be a positive number, got {apex_sigma_m}")
    low, high = bounds
    bases = [_base_value(params, n) for n in canonical]
    zero = [n for n, v in zip(canonical, bases, strict=True) if v == 0.0]
    if zero:
        raise CalibrationError(f"{', '.join(zero)} is 0 in the profile: a factor cannot "
                               f"move it")
    observed = np.array([j.observed_apex_height_m for j in jumps])

    def scaled(x: np.ndarray) -> ModelParams:
        return params.scaled(dict(zip(canonical, (float(v) for v in x), strict=True)))

    def residuals(x: np.ndarray) -> np.ndarray:
        world = scaled(x)
        return np.array([_simulated_apex(world, j) for j in jumps]) - observed

    try:
        fit = least_squares(residuals, np.ones(len(canonical)), bounds=(low, high),
                            diff_step=DIFF_STEP, x_scale=1.0,
                            max_nfev=MAX_FUNCTION_EVALUATIONS)
    except (ParameterError, MismatchError) as exc:
        raise CalibrationError(f"the fit left the parameters' ranges: {exc}") from None
    x = np.asarray(fit.x, dtype=float)
    res = np.asarray(fit.fun, dtype=float)
    m, n = len(jumps), len(canonical)
    if apex_sigma_m is not None:
        sigma: float | None = apex_sigma_m
        source = "given"
    elif m > n:
        sigma = float(math.sqrt(float(res @ res) / (m - n)))
        source = "residuals"
    else:
        sigma, source = None, "none"
    stds: list[float | None] = [None] * n
    correlation: list[list[float]] | None = None
    jac = np.asarray(fit.jac, dtype=float)
    if sigma is not None and np.linalg.matrix_rank(jac) == n:
        cov = sigma**2 * np.linalg.inv(jac.T @ jac)
        std = np.sqrt(np.diag(cov))
        stds = [float(s) for s in std]
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = cov / np.outer(std, std)
        correlation = [[float(v) if math.isfinite(v) else 0.0 for v in row] for row in corr]
    fitted = [FittedParameter(name, float(f), s, base, float(f) * base)
              for name, f, s, base in zip(canonical, x, stds, bases, strict=True)]
    world = scaled(x)
    return CalibrationResult(
        terrain=params.terrain.name, parameters=fitted, jumps=list(jumps),
        simulated_apex_height_m=[float(v) for v in res + observed],
        residuals_m=[float(v) for v in res],
        rms_residual_m=float(math.sqrt(float(np.mean(res**2)))), sigma_m=sigma,
        sigma_source=source, correlation=correlation, success=bool(fit.success),
        message=str(fit.message), evaluations=int(fit.nfev), params=world)


# --- output --------------------------------------------------------------------------------


def _terrain_dict(terrain: TerrainParams) -> dict[str, Any]:
    data: dict[str, Any] = {"name": terrain.name, "model": terrain.model,
                            "description": terrain.description,
                            "phase_schedule": list(terrain.phase_schedule)}
    if terrain.added_mass is not None:
        data["added_mass"] = {k: float(v) for k, v in vars(terrain.added_mass).items()}
    return data


def profile_yaml(result: CalibrationResult, name: str | None = None) -> str:
    """The calibrated terrain as a profile (``params/terrains`` format), named ``name``
    (default ``<terrain>_calibrated``), the fit in its header comment."""
    profile_name = name or f"{result.terrain}_calibrated"
    fitted = ", ".join(f"{p.name} x {p.factor:.4f}" for p in result.parameters)
    terrain = replace(result.params.terrain, name=profile_name,
                      description=f"{result.params.terrain.description} Calibrated from "
                      f"{len(result.jumps)} recorded jumps ({fitted}).")
    lines = [f"# Calibrated from {len(result.jumps)} recorded jumps on {result.terrain} by "
             "`terrain-jump calibrate` (least squares on the apex heights).",
             f"# RMS apex residual {result.rms_residual_m * 1e3:.3f} mm."]
    for p in result.parameters:
        std = "" if p.factor_std is None else f" +/- {p.factor_std:.4f}"
        lines.append(f"# {p.name}: factor {p.factor:.4f}{std} -> {p.value:.6g}")
        if not p.name.startswith("terrain."):
            lines.append("#   (a drive/robot parameter: it belongs in robot.yaml, not here)")
    body = yaml.safe_dump({"terrain": _terrain_dict(terrain)}, sort_keys=False)
    return "\n".join(lines) + "\n" + body


def write_profile(result: CalibrationResult, path: str | os.PathLike[str],
                  name: str | None = None) -> Path:
    """Write :func:`profile_yaml` to ``path`` atomically; the profile is named ``name``,
    else the file's stem when that is a valid terrain name (so ``load_terrain`` finds
    it under ``terrains/``), else ``<terrain>_calibrated``."""
    stem = Path(path).stem
    if name is None and re.fullmatch(r"[a-z][a-z0-9_]*", stem):
        name = stem
    return atomic_write_text(path, profile_yaml(result, name))
