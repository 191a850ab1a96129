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
   rule, with no current limit), giving the hop's miss, the peak force and stroke
   between nodes, and the events up to the apex, which must be exactly the phase
   schedule's (:func:`expected_events`: no lift-off or landing between nodes);
4. :func:`correct_aim`: when the hop misses by more than ``VERIFY_TOLERANCE``, a
   limit is overshot or the events differ from the schedule, the NLP's target shifted
   by the miss, its limits tightened by the overshoot and its contact margins widened
   (the trapezoidal rule at 31 nodes per phase is off by 1-3 % in hop height, which
   this removes), for a warm re-solve;
5. :func:`plan_landing` (once verified): the command after the apex, to a landing and
   rest, chosen among a few candidates by running the whole jump in the simulator
   (no current limit) through the landing until the robot is at rest; it must keep
   the force, stroke and rod-foot limits all the way (else VERIFICATION_FAILED);
6. :func:`package_plan`: a :class:`terrain_jump.plan.Plan` with the predicted states,
   forces, the command after the apex with the predicted landing and rest, solver
   statistics and the parameter set used.
"""

from __future__ import annotations

import math
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from terrain_jump import model
from terrain_jump.commands import HermiteCommand
from terrain_jump.params import ModelParams
from terrain_jump.plan import Plan
from terrain_jump.planning import nlp
from terrain_jump.planning.outcome import (
    NO_HINTS,
    PlanOutcome,
    PlanStatus,
    WarmHints,
)
from terrain_jump.planning.request import (
    DEFAULT_TIME_LIMIT_S,
    check_nodes,
    check_target,
    check_time_limit,
)
from terrain_jump.simulation.plant import landings_after
from terrain_jump.simulation.simulator import (
    MAX_REST_WAIT_S,
    RunPrefix,
    SimulationResult,
    run_prefix,
    simulate,
)

__all__ = [
    "Aim",
    "CorrectionInput",
    "GuessInput",
    "Landing",
    "LandingInput",
    "Neighbour",
    "PackageInput",
    "PlanOutcome",
    "SolveInput",
    "Solved",
    "StartPoint",
    "Verification",
    "VerifyInput",
    "correct_aim",
    "events_to_apex",
    "expected_events",
    "initial_guess",
    "out_of_range",
    "package_plan",
    "plan_jump",
    "plan_landing",
    "solve_nlp",
    "verify_solution",
]

VERIFY_TOLERANCE = 0.002  # relative hop-height miss accepted without a correcting re-solve
MAX_CORRECTIONS = 5  # hop miss, limits and contact widening may each need some
# The check is 0.2 % of the hop (20 um at 10 mm, 120 um at 60 mm). At 1e-5 the simulated
# hop is within 1.3 um of an rtol 1e-10 run, the limit ratios within 4e-5 (LIMIT_BACKOFF
# leaves 2e-3), with the same events, landings and landing choice (both terrains, 10-90
# mm), and verification and landing are ~20 % faster than at 1e-6 (bench/README.md).
VERIFY_RTOL = 1e-5
VERIFY_ATOL = 1e-9
LIMIT_BACKOFF = 0.998  # extra tightening when a limit is overshot between nodes
# Factor widening the contact margins of the next solve when the executed trajectory
# makes a contact change that is not in the phase schedule (a lift-off between nodes).
CONTACT_WIDENING = 2.0

# The event each phase change of a schedule must simulate as (the simulator's names).
_PHASE_CHANGE_EVENTS = {
    ("stance", "flight"): "liftoff",
    ("hold", "flight"): "liftoff",
    ("hold", "penetration"): "yield",
    ("penetration", "hold"): "foot_stopped",
}

Guess = tuple[np.ndarray, np.ndarray, np.ndarray]  # primal, lam_x, lam_g of an NLP solution
FloatList = list[float]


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
    hints: WarmHints = NO_HINTS  # what its planning learnt (usable values only)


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
    # The neighbour's hints: its target offset is added to the NLP's target from the first
    # solve on, its limit and contact factors are the first solve's.
    hints: WarmHints = NO_HINTS
    dropped: bool = False  # a neighbour was offered but is of another formulation

    @property
    def warm(self) -> bool:
        """True when the solve starts from a neighbour's solution."""
        return self.guess is not None


def initial_guess(step: GuessInput) -> StartPoint:
    """Start from the neighbour's solution, its target offset and its limit and contact
    factors (each saves a correcting re-solve), or from zeros when there is none or when
    it has another NLP's shapes (another node count, schedule or formulation)."""
    neighbour = step.neighbour
    if neighbour is None:
        return StartPoint(None)
    if not step.problem.accepts(neighbour.guess):
        return StartPoint(None, dropped=True)
    return StartPoint(neighbour.guess, neighbour.source, neighbour.hints)


# --- stage 2: solve ----------------------------------------------------------------------


@dataclass(frozen=True)
class Aim:
    """What the NLP is asked for: its hop-height condition [m] and the (force, stroke)
    factors (<= 1) tightening its limits."""

    nlp_target_m: float
    limit_scale: tuple[float, float] = (1.0, 1.0)
    contact_scale: tuple[float, ...] = ()  # per phase, >= 1: widens its contact margins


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
        contact_scale=step.aim.contact_scale,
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
    # The simulated events up to the jump's apex, and those the phase schedule makes.
    events: tuple[str, ...] = ()
    expected_events: tuple[str, ...] = ()
    # The run up to the command's end, for the landing's runs to branch from.
    prefix: RunPrefix | None = field(default=None, repr=False, compare=False)

    @property
    def events_match(self) -> bool:
        """True when the executed contact changes are exactly the planned phases'."""
        return self.events == self.expected_events

    @property
    def unplanned_phase(self) -> int | None:
        """Index of the scheduled phase in which the executed events first differ from
        the schedule's (None when they match): the number of events matched before."""
        if self.events_match:
            return None
        k = 0
        while (k < len(self.events) and k < len(self.expected_events)
               and self.events[k] == self.expected_events[k]):
            k += 1
        return min(k, len(self.expected_events) - 2)  # the apex belongs to the flight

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
                and self.within_limits and self.events_match)


def expected_events(phases: list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """The simulator's events a phase schedule makes up to its apex: one per phase change
    (``liftoff``, ``yield``, ``foot_stopped``), then ``apex``."""
    names = []
    for before, after in zip(phases, phases[1:]):
        if (before, after) not in _PHASE_CHANGE_EVENTS:
            raise ValueError(f"no simulator event for the phase change {before} -> {after}")
        names.append(_PHASE_CHANGE_EVENTS[(before, after)])
    return (*names, "apex")


def events_to_apex(simulation: SimulationResult) -> tuple[str, ...]:
    """The names of a run's events up to and including the jump's apex (all of them
    when it has none)."""
    names = []
    for event in simulation.events:
        names.append(event.name)
        if event.name == "apex":
            break
    return tuple(names)


def verify_solution(step: VerifyInput) -> Verification:
    """Execute the solution's command (cubic Hermite through z_d, zdot_d, as a plan of
    it would) in the simulator, without the current limit so that a force beyond it
    between nodes shows, and measure the hop's miss and the limits' excess."""
    params, solution = step.params, step.solution
    t0 = time.perf_counter()
    command = HermiteCommand.from_samples(solution.time_s, solution.command[0],
                                          solution.command[1])
    # Run to the command's end (the NLP's apex) once and kept: the landing candidates
    # branch from there, then this run goes on with the command held.
    prefix = run_prefix(params, command, rtol=VERIFY_RTOL, atol=VERIFY_ATOL,
                        saturate_current=False)
    simulation = simulate(params, command, prefix=prefix)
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
        events=events_to_apex(simulation),
        expected_events=expected_events(params.terrain.phase_schedule),
        prefix=prefix,
    )


# --- stage 3b: landing ---------------------------------------------------------------------

# The landing command (after the apex). z_d is the extension the drive tracks; at rest it
# is 0, the posture the jump started from, which leaves the whole stroke both ways.
# Before touchdown the actuator extends to +pre (the motor high on the rod); from
# touchdown it retracts smoothly to -post over `retract` seconds, so the motor keeps
# falling while the spring stops the rod and the drive brakes it over the stroke instead
# of through the spring (which bounces the robot off the ground), then holds and
# returns slowly to 0. Candidates (pre [m], post [m], retract [s], start of the retraction
# relative to touchdown [s]), tried in order: each of the first eight landed without a
# bounce within the limits in a search over 216 such candidates for one of the rigid 60
# and 100 mm and poppy-seed 120 mm plans (none does for every plan: the landing is open
# loop); the last two are the only ones of 108 within the limits from 150 mm on grains.
LANDING_CANDIDATES: tuple[tuple[float, float, float, float], ...] = (
    (0.020, 0.020, 0.08, -0.01),
    (0.020, 0.020, 0.10, -0.01),
    (0.015, 0.010, 0.05, 0.0),
    (0.020, 0.000, 0.05, 0.0),
    (0.015, 0.020, 0.08, -0.01),
    (0.020, 0.010, 0.10, -0.01),
    (0.010, 0.020, 0.10, -0.01),
    (0.020, 0.010, 0.05, 0.0),
    # for the hardest landings (poppy seeds from 150 mm): within the limits, with bounces
    (0.025, 0.020, 0.06, 0.0),
    (0.020, 0.020, 0.06, 0.0),
)
# The extension is reached at this fraction of the foot's fall from the apex (before
# touchdown, so the drive has settled on it when the foot hits).
LANDING_PRE_FRACTION = 0.6
LANDING_HOLD_S = 0.05  # the retracted posture is held this long
LANDING_RETURN_S = 0.3  # then the return to z_d = 0 (slow: 0.1 m/s at most)
# A candidate is screened over this long after its command's end (bounces come within
# it); the one chosen is then run to rest.
LANDING_SCREEN_S = 0.4
LANDING_PROBE_S = 0.5  # the touchdown is looked for this long after the probe's command
# The landing command's speed bound [m/s]: below what the planner's own plans command
# before the apex (0.3-1.3 m/s over the paper's ranges), so the drive follows it.
LANDING_MAX_SPEED_M_PER_S = 1.0
# [m/s^2] the command's first piece after the apex brakes the actuator's motion to a stop
# at this deceleration: in flight that takes |F_m| = a / (1/m_m + 1/(m_r + m_f)), about
# 21 N here, inside the force limit; the NLP keeps the stopping distance at half of
# it inside the stroke (nlp.APEX_STOP_ACCEL_M_PER_S2).
APEX_BRAKE_ACCEL_M_PER_S2 = 2.0 * nlp.APEX_STOP_ACCEL_M_PER_S2


@dataclass(frozen=True)
class LandingInput:
    """A verified solution whose command goes on from its apex to a landing and rest."""

    params: ModelParams
    solution: nlp.NLPSolution
    # The solution's command run from rest to its end (the verification's); None: run here.
    prefix: RunPrefix | None = None
    # A candidate to screen first (a neighbouring target's choice; -1: the table's order).
    first_candidate: int = -1


@dataclass(frozen=True)
class Landing:
    """The command after the apex and how the whole jump does with it, run to rest."""

    time_s: FloatList  # samples after the apex
    z_d: FloatList
    zdot_d: FloatList
    simulation: SimulationResult | None  # the chosen candidate, run to rest
    landings: int  # touchdowns after the apex (1: no bounce)
    force_excess: float  # peak |F_m| after the apex over its limit
    stroke_excess: float  # peak |z_m - z_r| after the apex over its limit
    rod_foot_excess: float  # min rod-foot distance's limit over the min after the apex
    candidate: int = -1  # index into LANDING_CANDIDATES
    time_taken_s: float = 0.0

    @property
    def within_limits(self) -> bool:
        """True when force, stroke and rod-foot distance hold through landing and rest."""
        return max(self.force_excess, self.stroke_excess, self.rod_foot_excess) <= 1.0

    @property
    def settled(self) -> bool:
        """True when the whole jump comes to rest."""
        return self.simulation is not None and self.simulation.settled

    @property
    def passed(self) -> bool:
        """Within the limits and at rest."""
        return self.within_limits and self.settled


def _pre_landing_time(params: ModelParams, solution: nlp.NLPSolution) -> float:
    """When the extension before touchdown is reached: PRE_FRACTION of the foot's
    ballistic fall from its apex height to the ground (the NLP's apex state)."""
    st = solution.states
    takeoff = solution.phase_start_index[-1]
    drop = max(float(st[4, -1] - st[4, takeoff]), 1e-4)
    fall = math.sqrt(2.0 * drop / params.robot.gravity_m_per_s2)
    return float(solution.time_s[-1]) + LANDING_PRE_FRACTION * fall


def _landing_samples(
    t_pre: float, touchdown_s: float | None, candidate: tuple[float, float, float, float],
    brake: tuple[FloatList, FloatList, FloatList] = ([], [], []),
) -> tuple[FloatList, FloatList, FloatList]:
    """The samples after the apex (after ``brake``, see :func:`_brake`); without a
    touchdown only the extension, held."""
    pre, post, retract, start = candidate
    if touchdown_s is None:
        return [*brake[0], t_pre], [*brake[1], pre], [*brake[2], 0.0]
    t_retract = max(touchdown_s + start, t_pre + 1e-3)
    t_down = t_retract + retract
    t_hold = t_down + LANDING_HOLD_S
    t_back = t_hold + LANDING_RETURN_S
    return ([*brake[0], t_pre, t_retract, t_down, t_hold, t_back],
            [*brake[1], pre, pre, -post, -post, 0.0], [*brake[2], *[0.0] * 5])


def _brake(solution: nlp.NLPSolution) -> tuple[FloatList, FloatList, FloatList]:
    """The command's first piece after the apex: from its apex velocity to a stop at
    constant deceleration APEX_BRAKE_ACCEL_M_PER_S2 (the cubic Hermite piece to
    z_a + v_a t / 2 with end velocity 0 is exactly that parabola). The NLP keeps the
    stopping distance inside the stroke; a stroke still overshot after the apex is
    corrected as one before it: the NLP's stroke limit tightened."""
    apex = float(solution.time_s[-1])
    z_a, v_a = float(solution.command[0, -1]), float(solution.command[1, -1])
    t_b = abs(v_a) / APEX_BRAKE_ACCEL_M_PER_S2
    if t_b < 1e-3:
        return [], [], []
    return [apex + t_b], [z_a + 0.5 * v_a * t_b], [0.0]


def _whole_command(solution: nlp.NLPSolution,
                   samples: tuple[FloatList, FloatList, FloatList]) -> HermiteCommand:
    t, z, v = samples
    return HermiteCommand.from_samples(
        np.concatenate([solution.time_s, t]), np.concatenate([solution.command[0], z]),
        np.concatenate([solution.command[1], v]))


def _landing_figures(params: ModelParams, sim: SimulationResult, apex_s: float
                     ) -> tuple[int, float, float, float]:
    after = sim.time_s >= apex_s
    limits = params.limits
    stroke = np.abs(sim.state("z_m") - sim.state("z_r"))[after]
    rod_foot = (sim.state("z_r") - sim.state("z_f"))[after]
    return (landings_after(sim.events, apex_s),
            float(np.max(np.abs(sim.motor_force_n[after]))) / limits.max_motor_force_n,
            float(np.max(stroke)) / limits.max_actuator_stroke_m,
            limits.min_rod_foot_distance_m / max(float(np.min(rod_foot)), 1e-12))


def _candidate_order(first: int) -> list[int]:
    """Indices into LANDING_CANDIDATES in screening order: ``first`` (if one of them)
    then the others in the table's order."""
    order = list(range(len(LANDING_CANDIDATES)))
    if 0 <= first < len(order):
        order.remove(first)
        order.insert(0, first)
    return order


def plan_landing(step: LandingInput) -> Landing:
    """Choose the command after the apex: each candidate of LANDING_CANDIDATES is
    simulated (without the current limit, so a force beyond it shows) through its
    landing; the first that lands once (no bounce) within the force, stroke and rod-foot
    limits is taken, else the one within the limits with the fewest touchdowns and the
    lowest peak force. ``first_candidate`` (a neighbouring target's choice, which
    usually suits this one too) is screened first, saving the screens of those before
    it in the table when it lands once within the limits. Every run branches at the
    apex from one run of the solution's command
    (:func:`~terrain_jump.simulation.simulator.run_prefix`). A screen gives up
    LANDING_SCREEN_S after its command's end unless its settling is in closed form by
    then (no event and no limit can come any more, so it goes on to rest cheaply); a
    choice whose screen gave up is run to rest. Candidates whose command after the apex
    would be faster than LANDING_MAX_SPEED_M_PER_S are skipped."""
    params, solution = step.params, step.solution
    t0 = time.perf_counter()
    apex = float(solution.time_s[-1])
    speed_limit = LANDING_MAX_SPEED_M_PER_S
    brake = _brake(solution)
    t_pre = max(_pre_landing_time(params, solution), (brake[0] or [apex])[0] + 1e-3)
    touchdowns: dict[float, float | None] = {}
    # Every candidate's command begins with the solution's: its run up to the apex is
    # integrated once and each candidate branches from it.
    prefix = step.prefix or run_prefix(params, HermiteCommand.from_samples(
        solution.time_s, solution.command[0], solution.command[1]), rtol=VERIFY_RTOL,
        atol=VERIFY_ATOL, saturate_current=False)
    Samples = tuple[FloatList, FloatList, FloatList]

    def screen(index: int, *, stop_at_bounce: bool) -> tuple[Samples, SimulationResult] | None:
        """Candidate ``index`` simulated through its landing (None: its command is too
        fast); ``stop_at_bounce`` ends the run at its second touchdown."""
        candidate = LANDING_CANDIDATES[index]
        pre = candidate[0]
        if pre not in touchdowns:  # touchdown with this extension held
            probe = _landing_samples(t_pre, None, candidate, brake)
            touchdowns[pre] = prefix.first_landing_s(_whole_command(solution, probe),
                                                     within_s=LANDING_PROBE_S)
        samples = _landing_samples(t_pre, touchdowns[pre], candidate, brake)
        command = _whole_command(solution, samples)
        t_fine = np.linspace(apex, samples[0][-1], 400)
        if float(np.max(np.abs(command.evaluate(t_fine)[1]))) > speed_limit:
            return None
        return samples, simulate(params, command, prefix=prefix, until="rest",
                                 max_rest_wait_s=LANDING_SCREEN_S,
                                 closed_form_wait_s=MAX_REST_WAIT_S,
                                 stop_after_landings=1 if stop_at_bounce else None)

    # A candidate that bounces is never the first choice, so each screen stops at its
    # first bounce, and the first candidate that lands once within the limits is taken
    # (its screen was whole). Only when none does are the bounced ones screened in full,
    # for the best of all.
    screens: dict[int, tuple[Samples, SimulationResult]] = {}
    best: tuple[tuple[float, ...], int, Samples, SimulationResult] | None = None
    for index in _candidate_order(step.first_candidate):
        screened = screen(index, stop_at_bounce=True)
        if screened is None:
            continue
        screens[index] = screened
        landings, force, stroke, rod_foot = _landing_figures(params, screened[1], apex)
        if landings == 1 and max(force, stroke, rod_foot) <= 1.0:
            best = ((0.0, 1.0, force), index, *screened)
            break
    if best is None:
        for index, (samples, run) in screens.items():
            if _landing_figures(params, run, apex)[0] >= 2:  # stopped at its bounce
                samples, run = screen(index, stop_at_bounce=False) or (samples, run)
            landings, force, stroke, rod_foot = _landing_figures(params, run, apex)
            inside = max(force, stroke, rod_foot) <= 1.0
            key = (0.0 if inside else 1.0, float(landings), force)
            if best is None or key < best[0]:
                best = (key, index, samples, run)
    if best is None:  # every candidate too fast: hold the apex command (as before)
        empty: FloatList = []
        return Landing(empty, empty, empty, None, 0, math.inf, math.inf, math.inf,
                       time_taken_s=time.perf_counter() - t0)
    _, index, samples, whole = best
    if not whole.settled:  # the screen gave up before rest: run the choice to rest
        whole = simulate(params, _whole_command(solution, samples), prefix=prefix,
                         until="rest")
    landings, force, stroke, rod_foot = _landing_figures(params, whole, apex)
    return Landing(samples[0], samples[1], samples[2], whole, landings, force, stroke,
                   rod_foot, index, time.perf_counter() - t0)


# --- stage 4: correct --------------------------------------------------------------------


@dataclass(frozen=True)
class CorrectionInput:
    """The aim of the last solve and how its solution did in simulation."""

    aim: Aim
    verification: Verification


def correct_aim(step: CorrectionInput) -> Aim:
    """The next solve's aim: the NLP's target shifted by the simulated miss, and each
    limit that was overshot between nodes tightened by the overshoot (and a little
    more, LIMIT_BACKOFF), and when the executed events differ from the phase
    schedule's, the contact margins of the phase where they first differ widened by
    CONTACT_WIDENING."""
    v = step.verification
    force_scale, stroke_scale = step.aim.limit_scale
    if v.force_excess > 1.0:
        force_scale = force_scale / v.force_excess * LIMIT_BACKOFF
    if v.stroke_excess > 1.0:
        stroke_scale = stroke_scale / v.stroke_excess * LIMIT_BACKOFF
    contact_scale = step.aim.contact_scale
    phase = v.unplanned_phase
    if phase is not None:
        factors = list(contact_scale) + [1.0] * (phase + 1 - len(contact_scale))
        factors[phase] *= CONTACT_WIDENING
        contact_scale = tuple(factors)
    return Aim(step.aim.nlp_target_m - v.miss_m, (force_scale, stroke_scale), contact_scale)


# --- stage 5: package --------------------------------------------------------------------


@dataclass(frozen=True)
class PackageInput:
    """A final solution and what the plan records about how it was found."""

    params: ModelParams
    solution: nlp.NLPSolution
    target_apex_height_m: float
    verification: Verification | None = None  # None: unverified, the NLP's own hop predicts
    landing: Landing | None = None  # None: the command ends at the apex (holds its value)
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
    parameters_yaml, fingerprint = _parameters_text(params)
    plan_id = (
        f"{params.terrain.name}-{target * 1e3:.1f}mm-{fingerprint[:8]}-"
        f"{uuid.uuid4().hex[:8]}"
    )
    liftoff_index = solution.phase_start_index[-1]
    whole = _whole_jump_fields(step.landing)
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
        parameters_yaml=parameters_yaml,
        **whole,  # type: ignore[arg-type]
    )


@lru_cache(maxsize=16)
def _parameters_text(params: ModelParams) -> tuple[str, str]:
    """The parameter set's YAML and fingerprint, once per set (dumping the YAML costs a
    few ms, a tenth of a warm request)."""
    return params.to_yaml(), params.fingerprint()


def _whole_jump_fields(landing: Landing | None) -> dict[str, object]:
    """The Plan fields of the command after the apex and its predicted landing and rest."""
    if landing is None or not landing.time_s:
        return {}
    t, z, v = list(landing.time_s), list(landing.z_d), list(landing.zdot_d)
    sim = landing.simulation
    out: dict[str, object] = {}
    if sim is not None and sim.rest_time_s is not None:
        if sim.rest_time_s > t[-1]:  # the plan holds its posture until the robot is at rest
            t, z, v = [*t, float(sim.rest_time_s)], [*z, z[-1]], [*v, 0.0]
        settled = sim.settled_state()
        assert settled is not None
        motor, ground = sim.landing_peaks()
        out.update(
            landing_touchdown_time_s=float(sim.landing_time_s or 0.0),
            landing_touchdowns=int(landing.landings),
            landing_peak_motor_force_n=motor,
            landing_peak_ground_force_n=ground,
            rest_time_s=float(sim.rest_time_s),
            settled_stroke_m=settled["stroke_m"],
            settled_rod_height_m=settled["rod_height_m"],
            settled_foot_height_m=settled["foot_height_m"],
        )
    out.update(landing_time=[float(x) for x in t], landing_z_d=[float(x) for x in z],
               landing_zdot_d=[float(x) for x in v])
    return out


# --- the pipeline --------------------------------------------------------------------------


@dataclass
class _Tally:
    """What the solves of one request add up to, for its outcome."""

    start: float  # perf_counter at the request's start
    solve_time_s: float = 0.0
    iterations: int = 0
    corrections: int = 0
    corrections_from_zeros: int = 0  # correcting re-solves retried from zeros
    timings: dict[str, float] = field(default_factory=dict)

    def add(self, solved: Solved) -> None:
        # IPOPT's time only; building a solver on first use is reported apart.
        self.timings[f"solve_{self.corrections}"] = solved.solution.solve_time_s
        self.timings[f"build_{self.corrections}"] = solved.build_time_s
        self.solve_time_s += solved.solution.solve_time_s
        self.iterations += solved.solution.iterations

    def outcome(self, status: PlanStatus, message: str, solved: Solved,
                verification: Verification | None, *, plan: Plan | None = None,
                hints: WarmHints = NO_HINTS) -> PlanOutcome:
        return PlanOutcome(
            status, message, plan=plan, solution=solved.solution,
            simulation=None if verification is None else verification.simulation,
            total_time_s=time.perf_counter() - self.start, solve_time_s=self.solve_time_s,
            iterations=self.iterations, corrections=self.corrections,
            timings=self.timings, hints=hints,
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
    hints: WarmHints | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> PlanOutcome:
    """Plan a jump whose rod rises ``target_apex_height_m`` at the CoM apex.

    ``guess`` (primal, lam_x, lam_g of a solution of the same NLP) warm-starts
    IPOPT; otherwise the solve starts from zeros. ``hints`` (the neighbour's
    :attr:`PlanOutcome.hints`): with a guess, its target offset is added to the NLP's
    hop-height condition from the start and its limit and contact factors start the
    solve with the neighbour's tightened limits and widened contact margins (each saves
    a correcting re-solve); its landing candidate is screened first, also from zeros.
    Values out of their ranges are dropped (:meth:`WarmHints.usable`: hints are never
    refused). ``reachable`` = (lowest, highest) hop heights of this terrain: a target
    outside is refused (OUT_OF_RANGE) before any solve. ``time_limit_s`` caps the
    wall-clock time of IPOPT (all solves). ``should_stop`` is asked at every IPOPT
    iteration: True ends the solve at once (SOLVER_FAILED, "stopped"; a node shutting
    down). Raises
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
    offered_hints = (hints or NO_HINTS).usable()
    offered = None if guess is None else Neighbour(guess, guess_id, offered_hints)
    begin = initial_guess(GuessInput(problem, offered))
    aim = Aim(target_apex_height_m + begin.hints.target_offset_m, begin.hints.limit_scale,
              begin.hints.contact_scale)
    inherited = aim.limit_scale != (1.0, 1.0) or bool(aim.contact_scale)
    tally = _Tally(start)
    what = f"{target_apex_height_m * 1e3:.1f} mm on {params.terrain.name}"
    current = begin.guess
    verification: Verification | None = None
    landing: Landing | None = None
    while True:
        solved = solve_nlp(SolveInput(problem, aim, current, max_iter, time_limit_s,
                                      should_stop))
        tally.add(solved)
        if (solved.failure is PlanStatus.SOLVER_FAILED and (tally.corrections > 0 or inherited)
                and tally.solve_time_s < time_limit_s):
            # A correcting re-solve (tighter limits, wider contact margins, also the
            # neighbour's) that fails warm from the last solution is tried once more from
            # zeros.
            tally.corrections_from_zeros += 1
            solved = solve_nlp(SolveInput(problem, aim, None, max_iter, time_limit_s, should_stop))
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
            landing = plan_landing(LandingInput(params, solved.solution, verification.prefix,
                                                offered_hints.landing_candidate))
            tally.timings[f"landing_{tally.corrections}"] = landing.time_taken_s
            if landing.passed:
                break
            if not (landing.stroke_excess > 1.0 and landing.force_excess <= 1.0
                    and landing.rod_foot_excess <= 1.0 and tally.corrections < MAX_CORRECTIONS):
                return tally.outcome(PlanStatus.VERIFICATION_FAILED,
                                     _no_landing(params, what, landing), solved, verification)
            # The stroke overshot after the apex only: tighten the NLP's stroke limit by
            # the overshoot, as for one before the apex, and re-solve.
            force_scale, stroke_scale = aim.limit_scale
            aim = Aim(aim.nlp_target_m,
                      (force_scale, stroke_scale / landing.stroke_excess * LIMIT_BACKOFF),
                      aim.contact_scale)
        else:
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
        params, solved.solution, target_apex_height_m, verification, landing,
        solve_time_s=tally.solve_time_s, iterations=tally.iterations,
        warm_start_from=begin.source if begin.warm else "",
    ))
    outcome = tally.outcome(PlanStatus.PLANNED, _planned(what, plan, tally, begin.warm), solved,
                            verification, plan=plan,
                            hints=WarmHints(aim.nlp_target_m - target_apex_height_m,
                                            -1 if landing is None else landing.candidate,
                                            aim.limit_scale, aim.contact_scale))
    return outcome


def _missed(params: ModelParams, what: str, verification: Verification, corrections: int) -> str:
    limits = params.limits
    events = "" if verification.events_match else (
        f"; its simulated events {', '.join(verification.events) or 'none'} differ from the "
        f"phase schedule's {', '.join(verification.expected_events)}")
    return (
        f"the plan for {what} reaches {(verification.hop_height_m or 0.0) * 1e3:.2f} mm in "
        f"simulation after {corrections} corrections"
        f" (peak force {verification.force_excess * limits.max_motor_force_n:.1f} N, "
        f"stroke {verification.stroke_excess * limits.max_actuator_stroke_m * 1e3:.1f} mm)"
        f"{events}"
    )


def _no_landing(params: ModelParams, what: str, landing: Landing) -> str:
    limits = params.limits
    if landing.simulation is None:
        return (f"the plan for {what} hits its target, but no landing command after the "
                f"apex stays within {LANDING_MAX_SPEED_M_PER_S:g} m/s")
    if not landing.within_limits:
        return (
            f"the plan for {what} hits its target, but no landing command keeps the limits "
            f"through landing (best: peak force "
            f"{landing.force_excess * limits.max_motor_force_n:.1f} N, stroke "
            f"{landing.stroke_excess * limits.max_actuator_stroke_m * 1e3:.1f} mm, "
            f"rod-foot distance "
            f"{limits.min_rod_foot_distance_m / landing.rod_foot_excess * 1e3:.1f} mm)")
    return f"the plan for {what} hits its target, but the robot does not come to rest"


def _planned(what: str, plan: Plan, tally: _Tally, warm: bool) -> str:
    n = tally.corrections
    corrected = f", {n} correction{'s' if n != 1 else ''}" if n else ""
    return (
        f"planned {what}: predicted {plan.predicted_apex_height_m * 1e3:.2f} mm, "
        f"{tally.iterations} iterations, {tally.solve_time_s * 1e3:.0f} ms "
        f"({'warm' if warm else 'cold'} start{corrected})"
    )
