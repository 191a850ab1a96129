"""Jump planning as a pipeline of named stages, and ``plan_jump``, which runs them.

``plan_jump`` is the one call a node, the CLI or a script makes. It refuses at
once a target outside the terrain's reachable range (no long failing solve),
then runs these stages, each a function of one input and one output, so that
the executor and experiments can run one of them alone:

1. :func:`initial_guess`: where IPOPT starts, from zeros (as the paper did) or
   from a neighbouring solution (a cached one, say), dropping a neighbour of
   another formulation;
2. :func:`solve_nlp`: one IPOPT solve of :mod:`terrain_jump.planning.nlp`, its
   IPOPT status mapped to a :class:`~terrain_jump.planning.outcome.PlanStatus`;
3. :func:`verify_solution`: the solution's command executed in the forward simulator
   (the same model, integrated adaptively to 1e-6 instead of by the trapezoidal
   rule, with no current limit), giving the hop's miss and the peak force and stroke
   between nodes;
4. :func:`correct_aim`: when the hop misses by more than ``VERIFY_TOLERANCE`` or a
   limit is overshot, the NLP's target shifted by the miss and its limits tightened
   by the overshoot (the trapezoidal rule at 31 nodes per phase is off by 1-3 % in
   hop height, which this removes), for a warm re-solve;
5. :func:`package_plan`: a :class:`terrain_jump.plan.Plan` with the predicted states,
   forces, solver statistics and the parameter set used.
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from terrain_jump import model
from terrain_jump.commands import HermiteCommand
from terrain_jump.params import ModelParams
from terrain_jump.plan import Plan
from terrain_jump.planning import nlp
from terrain_jump.planning.outcome import PlanOutcome, PlanStatus
from terrain_jump.planning.request import (
    DEFAULT_TIME_LIMIT_S,
    check_nodes,
    check_target,
    check_time_limit,
)
from terrain_jump.simulation.simulator import SimulationResult, simulate

__all__ = [
    "Aim",
    "CorrectionInput",
    "GuessInput",
    "Neighbour",
    "PackageInput",
    "PlanOutcome",
    "SolveInput",
    "Solved",
    "StartPoint",
    "Verification",
    "VerifyInput",
    "correct_aim",
    "initial_guess",
    "out_of_range",
    "package_plan",
    "plan_jump",
    "solve_nlp",
    "verify_solution",
]

VERIFY_TOLERANCE = 0.002  # relative hop-height miss accepted without a correcting re-solve
MAX_CORRECTIONS = 3
# The check is 0.2 % of the hop (120 um at 60 mm); at 1e-6 the simulated hop is
# within 1e-7 m of an rtol 1e-10 run and the simulation 30-40 % faster than at 1e-8.
VERIFY_RTOL = 1e-6
VERIFY_ATOL = 1e-10
LIMIT_BACKOFF = 0.998  # extra tightening when a limit is overshot between nodes

Guess = tuple[np.ndarray, np.ndarray, np.ndarray]  # primal, lam_x, lam_g of an NLP solution


# --- refusal before any solve ----------------------------------------------------------


def out_of_range(
    params: ModelParams, target_apex_height_m: float, reachable: tuple[float, float] | None
) -> str | None:
    """Why ``target_apex_height_m`` is outside ``reachable`` = (lowest, highest) hop
    height on this terrain, or None when it is inside (or the range is not known)."""
    if reachable is None:
        return None
    low, high = reachable
    if low <= target_apex_height_m <= high:
        return None
    return (
        f"target {target_apex_height_m * 1e3:.1f} mm is outside the reachable range "
        f"on {params.terrain.name}: {low * 1e3:.1f} to {high * 1e3:.1f} mm "
        f"(within the limits |F_m| <= {params.limits.max_motor_force_n:g} N, "
        f"|z_m - z_r| <= {params.limits.max_actuator_stroke_m * 1e3:g} mm)"
    )


# --- stage 1: initial guess ---------------------------------------------------------------


@dataclass(frozen=True)
class Neighbour:
    """A solution to warm-start from: of a nearby target, and of the same NLP."""

    guess: Guess
    source: str = ""  # recorded as the plan's warm_start_from ("cache:rigid:50.0mm", a plan id)
    target_offset_m: float = 0.0  # its NLP target minus its requested one (collocation error)


@dataclass(frozen=True)
class GuessInput:
    """The NLP to start and the neighbour offered (None: start from zeros)."""

    problem: nlp.JumpNLP
    neighbour: Neighbour | None = None


@dataclass(frozen=True)
class StartPoint:
    """Where the first solve starts."""

    guess: Guess | None  # None: from zeros, the paper's cold start
    source: str = ""
    target_offset_m: float = 0.0  # added to the NLP's target from the first solve on
    dropped: bool = False  # a neighbour was offered but is of another formulation

    @property
    def warm(self) -> bool:
        """True when the solve starts from a neighbour's solution."""
        return self.guess is not None


def initial_guess(step: GuessInput) -> StartPoint:
    """Start from the neighbour's solution and its target offset (which saves a
    correcting re-solve), or from zeros when there is none or when it has another NLP's
    shapes (another node count, schedule or formulation)."""
    neighbour = step.neighbour
    if neighbour is None:
        return StartPoint(None)
    if not step.problem.accepts(neighbour.guess):
        return StartPoint(None, dropped=True)
    return StartPoint(neighbour.guess, neighbour.source, neighbour.target_offset_m)


# --- stage 2: solve ----------------------------------------------------------------------


@dataclass(frozen=True)
class Aim:
    """What the NLP is asked for: its hop-height condition [m] and the (force, stroke)
    factors (<= 1) tightening its limits."""

    nlp_target_m: float
    limit_scale: tuple[float, float] = (1.0, 1.0)


@dataclass(frozen=True)
class SolveInput:
    """One IPOPT solve: the NLP, what it aims at, where it starts, and its caps."""

    problem: nlp.JumpNLP
    aim: Aim
    guess: Guess | None = None
    max_iter: int = 1000
    # IPOPT's own wall-time limit applies to each solve (solvers are built per limit,
    # so it is the request's limit, not what remains of it).
    time_limit_s: float = DEFAULT_TIME_LIMIT_S
    should_stop: Callable[[], bool] | None = None  # asked every IPOPT iteration


@dataclass(frozen=True)
class Solved:
    """One solve's solution and what its IPOPT status means."""

    solution: nlp.NLPSolution
    build_time_s: float  # building the solver on first use (not part of IPOPT's time)
    failure: PlanStatus | None = None  # None: converged; else TIME_LIMIT or SOLVER_FAILED
    reason: str = ""  # why it failed, in words (empty when converged)

    @property
    def converged(self) -> bool:
        """True when IPOPT converged."""
        return self.failure is None


def solve_nlp(step: SolveInput) -> Solved:
    """Solve the NLP once; a failed solve is mapped to TIME_LIMIT (IPOPT's wall clock)
    or SOLVER_FAILED (iteration limit, infeasible, any other status)."""
    t0 = time.perf_counter()
    solution = step.problem.solve(
        step.aim.nlp_target_m, guess=step.guess, max_iter=step.max_iter,
        time_limit_s=step.time_limit_s, limit_scale=step.aim.limit_scale,
        should_stop=step.should_stop,
    )
    build_time_s = time.perf_counter() - t0 - solution.solve_time_s
    if solution.success:
        return Solved(solution, build_time_s)
    status = solution.status
    if status == "Maximum_WallTime_Exceeded":
        return Solved(solution, build_time_s, PlanStatus.TIME_LIMIT,
                      f"IPOPT hit the time limit of {step.time_limit_s:g} s ({status})")
    if status == "User_Requested_Stop":
        return Solved(solution, build_time_s, PlanStatus.SOLVER_FAILED,
                      f"the solve was stopped: the planner is shutting down ({status})")
    if status == "Maximum_Iterations_Exceeded":
        why = f"IPOPT hit its iteration limit of {step.max_iter} ({status})"
    else:
        why = f"IPOPT did not converge ({status})"
    return Solved(solution, build_time_s, PlanStatus.SOLVER_FAILED, why)


# --- stage 3: verify ---------------------------------------------------------------------


@dataclass(frozen=True)
class VerifyInput:
    """A converged solution and the hop height it must reach in simulation."""

    params: ModelParams
    solution: nlp.NLPSolution
    target_apex_height_m: float


@dataclass(frozen=True)
class Verification:
    """How the solution's command does in the forward simulator."""

    simulation: SimulationResult
    target_apex_height_m: float
    hop_height_m: float | None  # None: the robot never left the ground
    force_excess: float  # peak |F_m| up to the apex over its limit (> 1: overshot)
    stroke_excess: float  # peak |z_m - z_r| up to the apex over its limit
    time_s: float = 0.0  # wall-clock time of the simulation

    @property
    def miss_m(self) -> float:
        """Simulated hop minus target [m] (a hop that never left the ground counts 0)."""
        return (self.hop_height_m or 0.0) - self.target_apex_height_m

    @property
    def within_limits(self) -> bool:
        """True when force and stroke stay within their limits between nodes too."""
        return self.force_excess <= 1.0 and self.stroke_excess <= 1.0

    @property
    def passed(self) -> bool:
        """True when the hop is within VERIFY_TOLERANCE of its target, within the limits."""
        return (abs(self.miss_m) <= VERIFY_TOLERANCE * self.target_apex_height_m
                and self.within_limits)


def verify_solution(step: VerifyInput) -> Verification:
    """Execute the solution's command (cubic Hermite through z_d, zdot_d, as a plan of
    it would) in the simulator, without the current limit so that a force beyond it
    between nodes shows, and measure the hop's miss and the limits' excess."""
    params, solution = step.params, step.solution
    t0 = time.perf_counter()
    command = HermiteCommand.from_samples(solution.time_s, solution.command[0],
                                          solution.command[1])
    simulation = simulate(params, command, rtol=VERIFY_RTOL, atol=VERIFY_ATOL,
                          saturate_current=False)
    during = simulation.time_s <= solution.time_s[-1]
    force = float(np.max(np.abs(simulation.motor_force_n[during])))
    stroke = float(np.max(np.abs(simulation.state("z_m") - simulation.state("z_r"))[during]))
    return Verification(
        simulation=simulation,
        target_apex_height_m=step.target_apex_height_m,
        hop_height_m=simulation.hop_height_m,
        force_excess=force / params.limits.max_motor_force_n,
        stroke_excess=stroke / params.limits.max_actuator_stroke_m,
        time_s=time.perf_counter() - t0,
    )


# --- stage 4: correct --------------------------------------------------------------------


@dataclass(frozen=True)
class CorrectionInput:
    """The aim of the last solve and how its solution did in simulation."""

    aim: Aim
    verification: Verification


def correct_aim(step: CorrectionInput) -> Aim:
    """The next solve's aim: the NLP's target shifted by the simulated miss, and each
    limit that was overshot between nodes tightened by the overshoot (and a little
    more, LIMIT_BACKOFF)."""
    v = step.verification
    force_scale, stroke_scale = step.aim.limit_scale
    if v.force_excess > 1.0:
        force_scale = force_scale / v.force_excess * LIMIT_BACKOFF
    if v.stroke_excess > 1.0:
        stroke_scale = stroke_scale / v.stroke_excess * LIMIT_BACKOFF
    return Aim(step.aim.nlp_target_m - v.miss_m, (force_scale, stroke_scale))


# --- stage 5: package --------------------------------------------------------------------


@dataclass(frozen=True)
class PackageInput:
    """A final solution and what the plan records about how it was found."""

    params: ModelParams
    solution: nlp.NLPSolution
    target_apex_height_m: float
    verification: Verification | None = None  # None: unverified, the NLP's own hop predicts
    solve_time_s: float = 0.0  # IPOPT time of all solves
    iterations: int = 0  # of all solves
    warm_start_from: str = ""


def package_plan(step: PackageInput) -> Plan:
    """The Plan of a solution: positions relative to the rest state, the predicted hop
    (simulated if verified), solver statistics and the parameter set used."""
    params, solution = step.params, step.solution
    st = solution.states
    if step.verification is not None and step.verification.hop_height_m is not None:
        predicted = step.verification.hop_height_m
    else:
        predicted = float(st[2, -1] - st[2, 0])
    rest = model.rest_state(params)
    target = step.target_apex_height_m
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
        iterations=int(step.iterations),
        solve_time_s=float(step.solve_time_s),
        constraint_violation=float(solution.constraint_violation),
        objective=float(solution.objective),
        warm_start_from=step.warm_start_from,
        stamp_unix_s=time.time(),
        parameters_yaml=params.to_yaml(),
    )


# --- the pipeline --------------------------------------------------------------------------


@dataclass
class _Tally:
    """What the solves of one request add up to, for its outcome."""

    start: float  # perf_counter at the request's start
    solve_time_s: float = 0.0
    iterations: int = 0
    corrections: int = 0
    timings: dict[str, float] = field(default_factory=dict)

    def add(self, solved: Solved) -> None:
        # IPOPT's time only; building a solver on first use is reported apart.
        self.timings[f"solve_{self.corrections}"] = solved.solution.solve_time_s
        self.timings[f"build_{self.corrections}"] = solved.build_time_s
        self.solve_time_s += solved.solution.solve_time_s
        self.iterations += solved.solution.iterations

    def outcome(self, status: PlanStatus, message: str, solved: Solved,
                verification: Verification | None, *, plan: Plan | None = None,
                target_offset_m: float = 0.0) -> PlanOutcome:
        return PlanOutcome(
            status, message, plan=plan, solution=solved.solution,
            simulation=None if verification is None else verification.simulation,
            total_time_s=time.perf_counter() - self.start, solve_time_s=self.solve_time_s,
            iterations=self.iterations, corrections=self.corrections,
            target_offset_m=target_offset_m, timings=self.timings,
        )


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
    should_stop: Callable[[], bool] | None = None,
) -> PlanOutcome:
    """Plan a jump whose rod rises ``target_apex_height_m`` at the CoM apex.

    ``guess`` (primal, lam_x, lam_g of a solution of the same NLP) warm-starts
    IPOPT; otherwise the solve starts from zeros. ``target_offset_m`` is added
    to the NLP's hop-height condition from the start (a neighbour's correction,
    see :attr:`PlanOutcome.target_offset_m`), saving a correcting re-solve.
    ``reachable`` = (lowest, highest) hop heights of this terrain: a target outside
    is refused (OUT_OF_RANGE) before any solve. ``time_limit_s`` caps the wall-clock
    time of IPOPT (all solves). ``should_stop`` is asked at every IPOPT iteration: True
    ends the solve at once (SOLVER_FAILED, "stopped"; a node shutting down). Raises
    :class:`~terrain_jump.planning.request.RequestError` for a malformed argument.
    """
    start = time.perf_counter()
    check_target(target_apex_height_m)
    check_nodes(nodes_per_phase)
    check_time_limit(time_limit_s)
    refusal = out_of_range(params, target_apex_height_m, reachable)
    if refusal is not None:
        return PlanOutcome(PlanStatus.OUT_OF_RANGE, refusal,
                           total_time_s=time.perf_counter() - start)
    problem = nlp.get_nlp(params, nodes_per_phase)
    offered = None if guess is None else Neighbour(guess, guess_id, target_offset_m)
    begin = initial_guess(GuessInput(problem, offered))
    aim = Aim(target_apex_height_m + begin.target_offset_m)
    tally = _Tally(start)
    what = f"{target_apex_height_m * 1e3:.1f} mm on {params.terrain.name}"
    current = begin.guess
    verification: Verification | None = None
    while True:
        solved = solve_nlp(SolveInput(problem, aim, current, max_iter, time_limit_s,
                                      should_stop))
        tally.add(solved)
        if solved.failure is not None:
            return tally.outcome(solved.failure, f"no plan for {what}: {solved.reason}",
                                 solved, verification)
        if not verify:
            break
        verification = verify_solution(VerifyInput(params, solved.solution,
                                                   target_apex_height_m))
        tally.timings[f"verify_{tally.corrections}"] = verification.time_s
        if verification.passed:
            break
        if tally.corrections >= MAX_CORRECTIONS or verification.hop_height_m is None:
            return tally.outcome(PlanStatus.VERIFICATION_FAILED,
                                 _missed(params, what, verification, tally.corrections),
                                 solved, verification)
        aim = correct_aim(CorrectionInput(aim, verification))
        tally.corrections += 1
        s = solved.solution
        current = (s.primal, s.lam_x, s.lam_g)
        if tally.solve_time_s >= time_limit_s:  # the limit covers all solves of a request
            return tally.outcome(
                PlanStatus.TIME_LIMIT,
                f"time limit of {time_limit_s:g} s reached before the plan hit its target "
                f"in simulation (IPOPT: Maximum_WallTime_Exceeded)", solved, verification)

    plan = package_plan(PackageInput(
        params, solved.solution, target_apex_height_m, verification,
        solve_time_s=tally.solve_time_s, iterations=tally.iterations,
        warm_start_from=begin.source if begin.warm else "",
    ))
    return tally.outcome(PlanStatus.PLANNED, _planned(what, plan, tally, begin.warm), solved,
                         verification, plan=plan,
                         target_offset_m=aim.nlp_target_m - target_apex_height_m)


def _missed(params: ModelParams, what: str, verification: Verification, corrections: int) -> str:
    limits = params.limits
    return (
        f"the plan for {what} reaches {(verification.hop_height_m or 0.0) * 1e3:.2f} mm in "
        f"simulation after {corrections} corrections"
        f" (peak force {verification.force_excess * limits.max_motor_force_n:.1f} N, "
        f"stroke {verification.stroke_excess * limits.max_actuator_stroke_m * 1e3:.1f} mm)"
    )


def _planned(what: str, plan: Plan, tally: _Tally, warm: bool) -> str:
    n = tally.corrections
    corrected = f", {n} correction{'s' if n != 1 else ''}" if n else ""
    return (
        f"planned {what}: predicted {plan.predicted_apex_height_m * 1e3:.2f} mm, "
        f"{tally.iterations} iterations, {tally.solve_time_s * 1e3:.0f} ms "
        f"({'warm' if warm else 'cold'} start{corrected})"
    )
