"""Jump planning: solve the collocation NLP, verify by simulation, make a Plan.

``plan_jump`` is the one call a node, the CLI or a script makes. It

1. refuses at once a target outside the terrain's reachable range (no
   long failing solve);
2. solves the NLP of :mod:`terrain_jump.planning.nlp` from zeros (as the paper did) or
   warm-started from a cached neighbouring solution;
3. executes the plan's command in the forward simulator (the same model,
   integrated adaptively to 1e-6 instead of by the trapezoidal rule) and, if the hop
   misses the target by more than ``VERIFY_TOLERANCE``, re-solves warm with
   the NLP's target shifted by the miss: the trapezoidal rule at 31 nodes per
   phase is off by 1-3 % in hop height, which this removes. The same check
   looks at the force and stroke between nodes (the executed trajectory, with
   no current limit) and tightens the NLP's limits by any overshoot;
4. returns a :class:`terrain_jump.plan.Plan` with the predicted states,
   forces, solver statistics and the parameter set used.
"""

from __future__ import annotations

import math
import time
import uuid
from dataclasses import dataclass, field

import numpy as np

from terrain_jump import model
from terrain_jump.commands import HermiteCommand
from terrain_jump.errors import PlanningError
from terrain_jump.params import ModelParams
from terrain_jump.plan import Plan
from terrain_jump.planning import nlp
from terrain_jump.planning.request import DEFAULT_TIME_LIMIT_S, NODES_PER_PHASE_RANGE
from terrain_jump.simulation.simulator import SimulationResult, simulate

VERIFY_TOLERANCE = 0.002  # relative hop-height miss accepted without a correcting re-solve
MAX_CORRECTIONS = 3
# The check is 0.2 % of the hop (120 um at 60 mm); at 1e-6 the simulated hop is
# within 1e-7 m of an rtol 1e-10 run and the simulation 30-40 % faster than at 1e-8.
VERIFY_RTOL = 1e-6
VERIFY_ATOL = 1e-10
MIN_NODES, MAX_NODES = NODES_PER_PHASE_RANGE
MAX_TARGET_M = 10.0  # sanity bound, checked before any solve
LIMIT_BACKOFF = 0.998  # extra tightening when a limit is overshot between nodes

Guess = tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass
class PlanOutcome:
    """What a planning attempt produced (a plan only when it succeeded)."""

    success: bool
    message: str
    plan: Plan | None = None
    solution: nlp.NLPSolution | None = None
    simulation: SimulationResult | None = None
    total_time_s: float = 0.0
    solve_time_s: float = 0.0  # IPOPT time of all solves of this request
    iterations: int = 0
    corrections: int = 0
    target_offset_m: float = 0.0  # NLP target minus the requested one (collocation error)
    timings: dict[str, float] = field(default_factory=dict)


def check_nodes(nodes_per_phase: int, *, name: str = "nodes per phase", hint: str = "") -> None:
    """Refuse a node count outside [MIN_NODES, MAX_NODES]; ``name`` and ``hint`` word
    the message (a request field's name, what 0 stands for)."""
    if isinstance(nodes_per_phase, bool) or not isinstance(nodes_per_phase, (int, np.integer)):
        raise PlanningError(f"{name} must be an integer, got {nodes_per_phase!r}")
    if not MIN_NODES <= nodes_per_phase <= MAX_NODES:
        raise PlanningError(
            f"{name} must be in [{MIN_NODES}, {MAX_NODES}]{hint}, got {nodes_per_phase}"
        )


def check_target(target_apex_height_m: float, *, name: str = "target apex height") -> None:
    """Refuse a target that is not a finite height in (0, MAX_TARGET_M] metres.

    ``name`` is how the message calls the value (a request field's name, say).
    """
    value = target_apex_height_m
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
        raise PlanningError(f"{name} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise PlanningError(f"{name} must be finite, got {value!r}")
    if value <= 0.0:
        raise PlanningError(f"{name} must be > 0 m (the rise of the rod at apex), got {value!r}")
    if value > MAX_TARGET_M:
        raise PlanningError(
            f"{name} must be at most {MAX_TARGET_M:g} m (a hop of this robot is "
            f"centimetres), got {value!r}"
        )


def _limit_excess(
    params: ModelParams, simulation: SimulationResult, solution: nlp.NLPSolution
) -> tuple[float, float]:
    """Peak |F_m| and |z_m - z_r| of the executed plan (up to its apex), over the limits."""
    during = simulation.time_s <= solution.time_s[-1]
    force = float(np.max(np.abs(simulation.motor_force_n[during])))
    stroke = float(np.max(np.abs(simulation.state("z_m") - simulation.state("z_r"))[during]))
    return (force / params.limits.max_motor_force_n,
            stroke / params.limits.max_actuator_stroke_m)


def _command_of(solution: nlp.NLPSolution) -> HermiteCommand:
    return HermiteCommand.from_samples(solution.time_s, solution.command[0], solution.command[1])


def plan_jump(
    params: ModelParams,
    target_apex_height_m: float,
    *,
    nodes_per_phase: int = nlp.DEFAULT_NODES_PER_PHASE,
    guess: Guess | None = None,
    guess_id: str = "",
    time_limit_s: float = DEFAULT_TIME_LIMIT_S,
    max_iter: int = 1000,
    verify: bool = True,
    reachable: tuple[float, float] | None = None,
    target_offset_m: float = 0.0,
) -> PlanOutcome:
    """Plan a jump whose rod rises ``target_apex_height_m`` at the CoM apex.

    ``guess`` (primal, lam_x, lam_g of a solution of the same NLP) warm-starts
    IPOPT; otherwise the solve starts from zeros. ``target_offset_m`` is added
    to the NLP's hop-height condition from the start (a neighbour's correction,
    see :attr:`PlanOutcome.target_offset_m`), saving a correcting re-solve.
    ``reachable`` = (lowest,
    highest) hop heights of this terrain: a target outside is refused before
    any solve. ``time_limit_s`` caps the wall-clock time of IPOPT (all solves).
    """
    start = time.perf_counter()
    check_target(target_apex_height_m)
    check_nodes(nodes_per_phase)
    if not (math.isfinite(time_limit_s) and time_limit_s > 0.0):
        raise PlanningError(f"time limit must be > 0 s, got {time_limit_s!r}")
    terrain = params.terrain.name
    if reachable is not None:
        low, high = reachable
        if not low <= target_apex_height_m <= high:
            return PlanOutcome(
                False,
                f"target {target_apex_height_m * 1e3:.1f} mm is outside the reachable range "
                f"on {terrain}: {low * 1e3:.1f} to {high * 1e3:.1f} mm "
                f"(within the limits |F_m| <= {params.limits.max_motor_force_n:g} N, "
                f"|z_m - z_r| <= {params.limits.max_actuator_stroke_m * 1e3:g} mm)",
                total_time_s=time.perf_counter() - start,
            )
    problem = nlp.get_nlp(params, nodes_per_phase)
    if guess is not None and not problem.accepts(guess):
        guess, guess_id, target_offset_m = None, "", 0.0  # another formulation's solution
    timings: dict[str, float] = {}
    nlp_target = target_apex_height_m + target_offset_m
    total_solve = 0.0
    iterations = 0
    corrections = 0
    simulation: SimulationResult | None = None
    current_guess = guess
    limit_scale = (1.0, 1.0)
    solution: nlp.NLPSolution | None = None

    def failed(message: str) -> PlanOutcome:
        return PlanOutcome(
            False, message, solution=solution, simulation=simulation,
            total_time_s=time.perf_counter() - start, solve_time_s=total_solve,
            iterations=iterations, corrections=corrections, timings=timings,
        )

    while True:
        if total_solve >= time_limit_s:
            return failed(
                f"time limit of {time_limit_s:g} s reached before the plan hit its target "
                f"in simulation (IPOPT: Maximum_WallTime_Exceeded)"
            )
        t0 = time.perf_counter()
        # IPOPT's own wall-time limit applies to each solve (solvers are built per
        # limit, so the limit is the request's, not what remains of it).
        solution = problem.solve(
            nlp_target, guess=current_guess, max_iter=max_iter, time_limit_s=time_limit_s,
            limit_scale=limit_scale,
        )
        # IPOPT's time only; building a solver on first use is reported apart.
        timings[f"solve_{corrections}"] = solution.solve_time_s
        timings[f"build_{corrections}"] = time.perf_counter() - t0 - solution.solve_time_s
        total_solve += solution.solve_time_s
        iterations += solution.iterations
        if not solution.success:
            status = solution.status
            if status == "Maximum_WallTime_Exceeded":
                why = f"IPOPT hit the time limit of {time_limit_s:g} s ({status})"
            elif status == "Maximum_Iterations_Exceeded":
                why = f"IPOPT hit its iteration limit of {max_iter} ({status})"
            else:
                why = f"IPOPT did not converge ({status})"
            return failed(f"no plan for {target_apex_height_m * 1e3:.1f} mm on {terrain}: {why}")
        if not verify:
            break
        t0 = time.perf_counter()
        # Without the current limit, so a force beyond it between nodes shows.
        simulation = simulate(params, _command_of(solution), rtol=VERIFY_RTOL,
                              atol=VERIFY_ATOL, saturate_current=False)
        timings[f"verify_{corrections}"] = time.perf_counter() - t0
        hop = simulation.hop_height_m
        miss = (hop or 0.0) - target_apex_height_m
        force_excess, stroke_excess = _limit_excess(params, simulation, solution)
        if (abs(miss) <= VERIFY_TOLERANCE * target_apex_height_m
                and force_excess <= 1.0 and stroke_excess <= 1.0):
            break
        if corrections >= MAX_CORRECTIONS or hop is None:
            return failed(
                f"the plan for {target_apex_height_m * 1e3:.1f} mm on {terrain} reaches "
                f"{(hop or 0.0) * 1e3:.2f} mm in simulation after {corrections} corrections"
                f" (peak force {force_excess * params.limits.max_motor_force_n:.1f} N, "
                f"stroke {stroke_excess * params.limits.max_actuator_stroke_m * 1e3:.1f} mm)"
            )
        nlp_target -= miss
        if force_excess > 1.0:
            limit_scale = (limit_scale[0] / force_excess * LIMIT_BACKOFF, limit_scale[1])
        if stroke_excess > 1.0:
            limit_scale = (limit_scale[0], limit_scale[1] / stroke_excess * LIMIT_BACKOFF)
        corrections += 1
        current_guess = (solution.primal, solution.lam_x, solution.lam_g)

    predicted = (
        simulation.hop_height_m
        if simulation is not None and simulation.hop_height_m is not None
        else float(solution.states[2, -1] - solution.states[2, 0])
    )
    plan = _make_plan(
        params,
        solution,
        target_apex_height_m,
        predicted,
        solve_time_s=total_solve,
        iterations=iterations,
        warm_start_from=guess_id if guess is not None else "",
    )
    start_kind = "warm" if guess is not None else "cold"
    corrected = (
        f", {corrections} correction{'s' if corrections != 1 else ''}" if corrections else ""
    )
    message = (
        f"planned {target_apex_height_m * 1e3:.1f} mm on {terrain}: predicted "
        f"{predicted * 1e3:.2f} mm, {iterations} iterations, "
        f"{total_solve * 1e3:.0f} ms ({start_kind} start{corrected})"
    )
    return PlanOutcome(
        True,
        message,
        plan=plan,
        solution=solution,
        simulation=simulation,
        total_time_s=time.perf_counter() - start,
        solve_time_s=total_solve,
        iterations=iterations,
        corrections=corrections,
        target_offset_m=nlp_target - target_apex_height_m,
        timings=timings,
    )


def _make_plan(
    params: ModelParams,
    solution: nlp.NLPSolution,
    target: float,
    predicted: float,
    *,
    solve_time_s: float,
    iterations: int,
    warm_start_from: str,
) -> Plan:
    """Convert an NLP solution into a Plan (positions relative to the rest state)."""
    rest = model.rest_state(params)
    st = solution.states
    stamp = time.time()
    plan_id = (
        f"{params.terrain.name}-{target * 1e3:.1f}mm-{params.fingerprint()[:8]}-"
        f"{uuid.uuid4().hex[:8]}"
    )
    liftoff_index = solution.phase_start_index[-1]
    return Plan(
        id=plan_id,
        terrain=params.terrain.name,
        target_apex_height_m=float(target),
        predicted_apex_height_m=float(predicted),
        time=[float(v) for v in solution.time_s],
        z_d=[float(v) for v in solution.command[0]],
        zdot_d=[float(v) for v in solution.command[1]],
        phase_names=list(params.terrain.phase_schedule),
        phase_start_index=[int(v) for v in solution.phase_start_index],
        liftoff_time_s=float(solution.time_s[liftoff_index]),
        apex_time_s=float(solution.time_s[-1]),
        z_m=[float(v) for v in st[0] - rest[0]],
        z_r=[float(v) for v in st[2] - rest[2]],
        z_f=[float(v) for v in st[4]],
        zdot_m=[float(v) for v in st[1]],
        zdot_r=[float(v) for v in st[3]],
        zdot_f=[float(v) for v in st[5]],
        motor_force=[float(v) for v in solution.motor_force_n],
        ground_force=[float(v) for v in solution.ground_force_n],
        solver_status=solution.status,
        iterations=int(iterations),
        solve_time_s=float(solve_time_s),
        constraint_violation=float(solution.constraint_violation),
        objective=float(solution.objective),
        warm_start_from=warm_start_from,
        stamp_unix_s=stamp,
        parameters_yaml=params.to_yaml(),
    )


def command_of_plan(plan: Plan) -> HermiteCommand:
    """The actuator command a plan asks for (cubic Hermite through z_d, zdot_d)."""
    return HermiteCommand.from_samples(plan.time, plan.z_d, plan.zdot_d)
