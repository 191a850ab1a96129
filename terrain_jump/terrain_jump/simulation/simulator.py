"""Forward simulation of a whole open-loop actuator command on a terrain.

:func:`simulate` executes a :class:`~terrain_jump.commands.HermiteCommand`
from rest: a :class:`~terrain_jump.simulation.plant.Plant` receives the whole
command at once (then finished, so it holds its last value) and is advanced
in one long run, stopped at the jump's apex, then at most ``post_apex_s``
further (the rod's own peak) or to the landing. The physics, the events and
the reset maps are the plant's (see :mod:`terrain_jump.simulation.plant`);
this module turns the plant's samples into a :class:`SimulationResult`: time
series, forces, summary and message. It is what the planner verifies its
plans with and what ``terrain-jump simulate`` runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from terrain_jump import model
from terrain_jump.commands import HermiteCommand
from terrain_jump.errors import CommandError
from terrain_jump.params import ModelParams
from terrain_jump.simulation.plant import (
    GRID_POINTS,
    MAX_CHUNK_S,
    WINDOW_INTERVALS,
    Plant,
    PlantStep,
    SimulationEvent,
    landings_after,
    sample_forces,
)
from terrain_jump.simulation.settling import LinearSettling, driven_motion, linear_settling

FloatArray = NDArray[np.float64]

__all__ = [
    "GRID_POINTS", "MAX_CHUNK_S", "MAX_REST_WAIT_S", "REST_SPEED_M_PER_S", "REST_WINDOW_S",
    "UNTIL_MODES", "WINDOW_INTERVALS", "RunPrefix", "SimulationEvent", "SimulationResult",
    "run_prefix", "simulate",
]

UNTIL_MODES = ("apex", "rest")
# At rest: every body slower than this [m/s] (1 mm/s: 10 um of motion at the
# body-on-spring mode's 8 Hz) for REST_WINDOW_S, more than one period of that mode.
REST_SPEED_M_PER_S = 1e-3
REST_WINDOW_S = 0.15
MAX_REST_WAIT_S = 10.0  # [s] after the command's end, then the run gives up
_REST_STEP_S = 0.05  # advance in steps of this while waiting for rest
_CLOSED_BLOCK_STEPS = 20  # closed-form steps evaluated at once (1 s)


@dataclass
class SimulationResult:
    """Time series and summary of one simulated jump (SI units).

    ``states`` has one row per state of :data:`terrain_jump.model.STATE_NAMES`
    and one column per sample time.
    """

    time_s: FloatArray
    states: FloatArray
    phase: list[str]
    z_d: FloatArray
    zdot_d: FloatArray
    motor_force_n: FloatArray
    spring_force_n: FloatArray
    ground_force_n: FloatArray
    events: list[SimulationEvent]
    left_ground: bool
    liftoff_time_s: float | None
    apex_time_s: float | None
    hop_height_m: float | None
    rod_peak_height_m: float | None
    rest_state: list[float]
    message: str = ""
    extra: dict[str, float] = field(default_factory=dict)
    until: str = "apex"  # how far the run went: "apex" or "rest"
    landing_time_s: float | None = None  # first touchdown after the jump's apex
    rest_time_s: float | None = None  # settled from here on (until="rest"), else None

    @property
    def settled(self) -> bool:
        """True when a run to rest found the robot at rest."""
        return self.rest_time_s is not None

    def landing_peaks(self) -> tuple[float, float]:
        """Peak |F_m| and peak ground force [N] from the landing on (0, 0 without one).

        The ground force is the one the foot's spring and the grains carry after the
        impact; the impact itself is a reset map (an impulse), not a force sample.
        """
        if self.landing_time_s is None:
            return 0.0, 0.0
        after = self.time_s >= self.landing_time_s
        return (float(np.max(np.abs(self.motor_force_n[after]))),
                float(np.max(self.ground_force_n[after])))

    def settled_state(self) -> dict[str, float] | None:
        """At rest: the stroke z_m - z_r, the rod's height above its rest height at the
        start, the foot's height z_f and the spring force [SI], else None."""
        if self.rest_time_s is None:
            return None
        x = self.states[:, -1]
        return {
            "stroke_m": float(x[0] - x[2]),
            "rod_height_m": float(x[2] - self.rest_state[2]),
            "foot_height_m": float(x[4]),
            "spring_force_n": float(self.spring_force_n[-1]),
        }

    def state(self, name: str) -> FloatArray:
        """One state's time series by name (``"z_r"``...)."""
        return self.states[model.STATE_NAMES.index(name)]

    @property
    def peak_motor_force_n(self) -> float:
        """Largest |F_m| over the samples."""
        return float(np.max(np.abs(self.motor_force_n)))

    def summary(self) -> dict[str, object]:
        """The figures a person or script wants (JSON-ready)."""
        peaks = self.landing_peaks()
        return {
            "left_ground": self.left_ground,
            "hop_height_m": self.hop_height_m,
            "rod_peak_height_m": self.rod_peak_height_m,
            "liftoff_time_s": self.liftoff_time_s,
            "apex_time_s": self.apex_time_s,
            "peak_motor_force_n": self.peak_motor_force_n,
            "max_actuator_stroke_m": float(
                np.max(np.abs(self.state("z_m") - self.state("z_r")))
            ),
            "min_rod_foot_distance_m": float(np.min(self.state("z_r") - self.state("z_f"))),
            "until": self.until,
            "landing_time_s": self.landing_time_s,
            "landing_peak_motor_force_n": peaks[0] if self.landing_time_s is not None
            else None,
            "landing_peak_ground_force_n": peaks[1] if self.landing_time_s is not None
            else None,
            "rest_time_s": self.rest_time_s,
            "settled": self.settled_state(),
            "events": [
                {"time_s": e.time_s, "name": e.name, "from": e.phase_before, "to": e.phase_after}
                for e in self.events
            ],
            "message": self.message,
        }


def simulate(
    params: ModelParams,
    command: HermiteCommand,
    *,
    rtol: float = 1e-8,
    atol: float = 1e-12,
    saturate_current: bool = True,
    settle_time_s: float = 0.5,
    min_hop_height_m: float = 1e-3,
    post_apex_s: float = 0.03,
    event_time_tol_s: float = 1e-10,
    max_events: int = 200,
    until: str = "apex",
    rest_speed_m_per_s: float = REST_SPEED_M_PER_S,
    max_rest_wait_s: float = MAX_REST_WAIT_S,
    closed_form_settling: bool = True,
    closed_form_wait_s: float | None = None,
    prefix: RunPrefix | None = None,
    stop_after_landings: int | None = None,
) -> SimulationResult:
    """Execute ``command`` open loop from rest on ``params.terrain``.

    Runs until the CoM apex of a jump at least ``min_hop_height_m`` high (plus
    ``post_apex_s`` to catch the rod's own peak, unless the foot lands first),
    or ``settle_time_s`` after the command ends if the robot never leaves the
    ground. Actuator current saturates at the drive's limit when
    ``saturate_current``. A run that reaches ``max_events`` events stops there
    and says so in its message.

    ``until="rest"`` runs on past the apex, through the landing, until the robot is
    at rest: the command finished, the foot on the ground and every body slower than
    ``rest_speed_m_per_s`` for :data:`REST_WINDOW_S` (longer than a period of the
    body-on-spring mode, so a turning point does not count). It gives up (not
    settled, said in the message) ``max_rest_wait_s`` after the command's end.
    With ``closed_form_settling`` the motion after the command's end in a foot-fixed
    phase goes on in closed form (:mod:`terrain_jump.simulation.settling`: the model is
    linear there) from the first step end at which no event and no current limit can
    be reached any more, on the same sample grid; ``extra["closed_form_from_s"]`` says
    from when. Without it, CVODES integrates all the way (the same samples to its
    tolerance, at several times the cost). ``closed_form_wait_s`` (if given and
    longer) replaces ``max_rest_wait_s`` once the settling is in closed form: a short
    screen of a landing can then still reach rest at little cost.
    ``stop_after_landings`` (``until="rest"`` only): stop at the end of the first step
    in which the foot lands more than this many times after the apex (a screen that only
    asks whether the landing bounces; such a run is not settled and says so).

    ``prefix`` (see :func:`run_prefix`) is a run of the command's first samples, stopped
    at their end: the run branches from a copy of it instead of integrating that part
    again (``command`` must begin with its samples, or be them; the tolerances and the
    current limit are the prefix's). An apex inside the prefix ends an
    ``until="apex"`` run ``post_apex_s`` after it, or at the prefix's end if later.
    """
    if not (0.0 < rtol < 1.0 and 0.0 < atol < 1.0):
        raise CommandError(f"tolerances must be in (0, 1), got rtol={rtol}, atol={atol}")
    if until not in UNTIL_MODES:
        raise CommandError(f"until must be one of {', '.join(UNTIL_MODES)}, got {until!r}")
    if until == "rest":
        return _simulate_to_rest(params, command, prefix=prefix, rtol=rtol, atol=atol,
                                 saturate_current=saturate_current,
                                 settle_time_s=settle_time_s,
                                 min_hop_height_m=min_hop_height_m,
                                 event_time_tol_s=event_time_tol_s, max_events=max_events,
                                 rest_speed_m_per_s=rest_speed_m_per_s,
                                 max_rest_wait_s=max_rest_wait_s,
                                 closed_form_settling=closed_form_settling,
                                 closed_form_wait_s=closed_form_wait_s,
                                 stop_after_landings=stop_after_landings)
    if stop_after_landings is not None:
        raise CommandError('stop_after_landings applies to until="rest" runs only')
    if prefix is None:
        plant = _start_plant(params, command, saturate_current=saturate_current, rtol=rtol,
                             atol=atol, event_time_tol_s=event_time_tol_s,
                             max_events=max_events, min_hop_height_m=min_hop_height_m)
        steps: list[PlantStep] = []
    else:
        plant, steps = prefix.branch(command), list(prefix.steps)
        saturate_current = plant.saturate_current
    t_stop = max(command.end_time_s + settle_time_s, plant.time_s)
    rest = plant.rest_state

    if plant.apex_time_s is None:
        steps.append(plant.advance_to(t_stop, stop_on=("apex",), samples=True))
    ended_at_landing = False
    apex_time = plant.apex_time_s
    if apex_time is not None and post_apex_s > 0.0:
        steps.append(plant.advance_to(max(min(apex_time + post_apex_s, t_stop), plant.time_s),
                                      stop_on=("landing",), samples=True))
        ended_at_landing = steps[-1].stopped_on is not None

    run = _Samples.of(params, plant, command, steps, saturate_current=saturate_current,
                      ends_in_flight=ended_at_landing)
    time_arr, states = run.time_s, run.states

    left_ground = apex_time is not None
    liftoff = plant.liftoff_time_s
    hop = rod_peak = None
    if left_ground and liftoff is not None:
        hop = plant.hop_height_m
        after = time_arr >= liftoff
        rod_peak = float(np.max(states[2, after]) - rest[2])
    if plant.halted is not None:
        message = plant.halted
    elif left_ground:
        message = f"jumped: hop height {hop * 1e3:.2f} mm"  # type: ignore[operator]
    elif liftoff is not None:
        message = "the foot left the ground but the robot did not jump"
    else:
        message = "the robot never left the ground"
    return run.result(plant, hop_height_m=hop, rod_peak_height_m=rod_peak, message=message)


def _simulate_to_rest(
    params: ModelParams,
    command: HermiteCommand,
    *,
    rtol: float,
    atol: float,
    saturate_current: bool,
    settle_time_s: float,
    min_hop_height_m: float,
    event_time_tol_s: float,
    max_events: int,
    rest_speed_m_per_s: float,
    max_rest_wait_s: float,
    closed_form_settling: bool = True,
    closed_form_wait_s: float | None = None,
    prefix: RunPrefix | None = None,
    stop_after_landings: int | None = None,
) -> SimulationResult:
    """:func:`simulate` with ``until="rest"``: one run through apex, landing and settling."""
    if stop_after_landings is not None and stop_after_landings < 0:
        raise CommandError(f"stop_after_landings must be >= 0, got {stop_after_landings}")
    if prefix is None:
        plant = _start_plant(params, command, saturate_current=saturate_current, rtol=rtol,
                             atol=atol, event_time_tol_s=event_time_tol_s,
                             max_events=max_events, min_hop_height_m=min_hop_height_m)
        steps: list[PlantStep] = []
    else:
        plant, steps = prefix.branch(command), list(prefix.steps)
        saturate_current = plant.saturate_current
    rest = plant.rest_state
    t_give_up = command.end_time_s + max_rest_wait_s
    # Up to the apex exactly as until="apex" does (one long advance), so both modes agree
    # on the jump to the last digit; then on in steps, watching for rest. (With the apex
    # already in the prefix that advance would run through the landings at once: a run
    # that stops at a bounce steps from there instead.)
    if stop_after_landings is None or plant.apex_time_s is None:
        steps.append(plant.advance_to(max(min(command.end_time_s + settle_time_s, t_give_up),
                                          plant.time_s),
                                      stop_on=("apex",), samples=True))
    cut = False  # stopped at a landing beyond stop_after_landings
    quiet_since: float | None = None  # start of the current run of quiet samples
    rest_time: float | None = None
    closed: LinearSettling | None = None  # the settling in closed form, once it is certain
    held_from = _held_from_s(command)
    coefficients = command.coefficients()
    driven_steps = 0  # steps under the moving command computed in closed form
    closed_step: PlantStep | None = None
    t_now = plant.time_s
    while t_now < t_give_up and plant.halted is None:
        if stop_after_landings is not None and _landings_after_apex(plant) > stop_after_landings:
            cut = True
            break
        if (closed_form_settling and t_now >= held_from
                and plant.phase in model.FOOT_FIXED_PHASES):
            closed = linear_settling(params, plant.phase, t_now, plant.state,
                                     float(command.position_m[-1]),
                                     saturate=saturate_current)
            if closed is not None:
                break
        t_next = min(t_now + _REST_STEP_S, t_give_up)
        step = None
        if (closed_form_settling and not saturate_current
                and plant.phase in model.FOOT_FIXED_PHASES):
            grid = _step_grid(t_now, t_next)
            states_cf = driven_motion(params, plant.phase, t_now, plant.state, grid,
                                      command.time_s, coefficients,
                                      _guard_tolerances(plant.phase))
            if states_cf is not None:
                step = PlantStep(grid, states_cf, [plant.phase] * len(grid), [], None)
                plant.resume_at(t_next, states_cf[:, -1])
                driven_steps += 1
        if step is None:  # an event may come in this step: the plant integrates it
            step = plant.advance_to(t_next, samples=True)
        steps.append(step)
        t_now = t_next
        quiet_since = _quiet_since(step, quiet_since, rest_speed_m_per_s, command.end_time_s)
        if quiet_since is not None and t_now - quiet_since >= REST_WINDOW_S:
            rest_time = quiet_since
            break
    if closed is not None:
        if closed_form_wait_s is not None:  # no event can come any more, steps are cheap
            t_give_up = max(t_give_up, command.end_time_s + closed_form_wait_s)
        closed_step, rest_time = _settle_in_closed_form(
            closed, plant.phase, t_now, t_give_up, quiet_since, rest_speed_m_per_s,
            command.end_time_s)

    run = _Samples.of(params, plant, command, steps, saturate_current=saturate_current)
    if closed is not None and closed_step is not None:
        run = run.extended(command, closed, [closed_step])
    time_arr, states = run.time_s, run.states
    apex_time = plant.apex_time_s
    left_ground = apex_time is not None
    liftoff = plant.liftoff_time_s
    hop = rod_peak = None
    landing = None
    if left_ground and liftoff is not None:
        hop = plant.hop_height_m
        rod_peak = float(np.max(states[2, time_arr >= liftoff]) - rest[2])
        landing = next((e.time_s for e in plant.events
                        if e.name == "landing" and e.time_s > apex_time), None)  # type: ignore[operator]
    if plant.halted is not None:
        message = plant.halted
    else:
        jumped = (f"jumped: hop height {hop * 1e3:.2f} mm" if hop is not None
                  else "the robot never left the ground" if liftoff is None
                  else "the foot left the ground but the robot did not jump")
        if rest_time is not None:
            message = f"{jumped}; at rest from {rest_time * 1e3:.0f} ms"
        elif cut:
            message = (f"{jumped}; stopped at t = {t_now * 1e3:.0f} ms after more than "
                       f"{stop_after_landings} landing(s) after the apex")
        else:
            message = (f"{jumped}; not at rest {max_rest_wait_s:g} s after the command's "
                       f"end")
    result = run.result(plant, hop_height_m=hop, rod_peak_height_m=rod_peak, message=message,
                        until="rest", landing_time_s=landing, rest_time_s=rest_time)
    if closed is not None:
        result.extra["closed_form_from_s"] = closed.t0_s
    if driven_steps:
        result.extra["closed_form_driven_steps"] = float(driven_steps)
    return result


def _landings_after_apex(plant: Plant) -> int:
    apex = plant.apex_time_s
    return 0 if apex is None else landings_after(plant.events, apex)


@dataclass
class RunPrefix:
    """A run of a command's first samples from rest, stopped at their end (the command
    not finished): later runs of commands that begin with these samples branch from it."""

    plant: Plant
    steps: list[PlantStep]
    command: HermiteCommand

    def branch(self, command: HermiteCommand) -> Plant:
        """A copy of the prefix's plant that received the rest of ``command`` (finished;
        ``command`` may be the prefix's samples alone: then held after them)."""
        mine = self.command
        n = len(mine.time_s)
        if (len(command.time_s) < n
                or not np.array_equal(command.time_s[:n], mine.time_s)
                or not np.array_equal(command.position_m[:n], mine.position_m)
                or not np.array_equal(command.velocity_m_per_s[:n], mine.velocity_m_per_s)):
            raise CommandError("the command does not begin with the prefix's samples")
        plant = self.plant.copy()
        if len(command.time_s) > n:
            plant.append(command.time_s[n:], command.position_m[n:],
                         command.velocity_m_per_s[n:])
        plant.finish()
        return plant

    def first_landing_s(self, command: HermiteCommand, within_s: float) -> float | None:
        """When the foot first lands after the prefix's end with ``command`` (which begins
        with the prefix's samples), looking ``within_s`` past the command's end; None
        without a landing (no samples are kept: a cheap probe)."""
        plant = self.branch(command)
        step = plant.advance_to(max(command.end_time_s + within_s, plant.time_s),
                                stop_on=("landing",))
        return None if step.stopped_on is None else step.stopped_on.time_s


def run_prefix(params: ModelParams, command: HermiteCommand, *, rtol: float = 1e-8,
               atol: float = 1e-12, saturate_current: bool = True,
               min_hop_height_m: float = 1e-3, event_time_tol_s: float = 1e-10,
               max_events: int = 200) -> RunPrefix:
    """Run ``command``'s samples from rest to their last one and keep the plant there
    (the command not finished, so a branch may go on with other samples)."""
    plant = Plant(
        params, start_position_m=float(command.position_m[0]),
        start_time_s=command.start_time_s, saturate_current=saturate_current, rtol=rtol,
        atol=atol, event_time_tol_s=event_time_tol_s, max_events=max_events,
        min_hop_height_m=min_hop_height_m,
    )
    plant.append(command.time_s, command.position_m, command.velocity_m_per_s)
    step = plant.advance_to(command.end_time_s, samples=True)
    return RunPrefix(plant, [step], command)


def _quiet_since(step: PlantStep, since: float | None, speed_m_per_s: float,
                 end_s: float) -> float | None:
    """The start of the run of quiet samples (every body slower than ``speed_m_per_s``,
    the foot on the ground, the command ended) that goes on at the step's end, given
    ``since``, the start of the run going on at its beginning (None: none)."""
    if len(step.time_s) == 0:
        return since
    fixed = (np.full(len(step.phase), step.phase[0] in model.FOOT_FIXED_PHASES)
             if len(set(step.phase)) == 1  # the usual case, without a loop in Python
             else np.array([ph in model.FOOT_FIXED_PHASES for ph in step.phase]))
    quiet = ((np.max(np.abs(step.states[[1, 3, 5]]), axis=0) < speed_m_per_s) & fixed
             & (step.time_s >= end_s))
    if quiet.all():
        return float(step.time_s[0]) if since is None else since
    last_loud = len(quiet) - 1 - int(np.argmax(~quiet[::-1]))
    return None if last_loud == len(quiet) - 1 else float(step.time_s[last_loud + 1])


def _guard_tolerances(phase: str) -> FloatArray:
    from terrain_jump.simulation.plant import _GUARD_TOLS  # the plant's own hysteresis

    return np.array(_GUARD_TOLS[phase])


def _held_from_s(command: HermiteCommand) -> float:
    """The time from which the command holds its final position (its samples from there
    on all at that position with zero velocity, so every piece after it is constant)."""
    z, v, t = command.position_m, command.velocity_m_per_s, command.time_s
    k = len(t) - 1
    while k > 0 and z[k - 1] == z[-1] and v[k - 1] == 0.0 and v[k] == 0.0:
        k -= 1
    return float(t[k]) if v[k] == 0.0 else float(t[-1])


_GRID_FRACTIONS = np.linspace(0.0, 1.0, GRID_POINTS + 1)[1:]  # as the plant's dense grid


def _step_grid(t_a: float, t_b: float) -> FloatArray:
    """The sample times :meth:`Plant.advance_to` records from t_a to t_b (chunks of at
    most MAX_CHUNK_S, GRID_POINTS outputs each, a chunk's end exactly)."""
    fractions = _GRID_FRACTIONS
    times = []
    t = t_a
    while t < t_b:
        t_end = min(t + MAX_CHUNK_S, t_b)
        grid = t + (t_end - t) * fractions
        grid[-1] = t_end
        times.append(grid)
        t = t_end
    return np.concatenate(times) if times else np.zeros(0)


def _settle_in_closed_form(
    closed: LinearSettling, phase: str, t_now: float, t_give_up: float,
    since: float | None, speed_m_per_s: float, end_s: float,
) -> tuple[PlantStep | None, float | None]:
    """The closed-form samples from t_now on, in steps of _REST_STEP_S on the plant's
    grid, up to the first step end at which the run of quiet samples has lasted
    REST_WINDOW_S (the integrated loop's test, step for step; its start is the rest
    time) or to ``t_give_up``: (the samples as one step, the rest time or None).
    Evaluated _CLOSED_BLOCK_STEPS steps at a time."""
    chunks: list[tuple[FloatArray, FloatArray]] = []
    while t_now < t_give_up:
        ends: list[float] = []
        grids: list[FloatArray] = []
        t = t_now
        while len(ends) < _CLOSED_BLOCK_STEPS and t < t_give_up:
            t_next = min(t + _REST_STEP_S, t_give_up)
            grids.append(_step_grid(t, t_next))
            ends.append(t_next)
            t = t_next
        time_s = np.concatenate(grids)
        states = closed.states(time_s)
        quiet = ((np.max(np.abs(states[[1, 3, 5]]), axis=0) < speed_m_per_s)
                 & (time_s >= end_s))
        index = np.arange(len(time_s))
        last_loud = np.maximum.accumulate(np.where(quiet, -1, index))
        first_of_run = since if since is not None else float(time_s[0])
        step_last = np.cumsum([len(g) for g in grids]) - 1
        for k, e in enumerate(step_last):
            if not quiet[e]:
                continue
            start = first_of_run if last_loud[e] < 0 else float(time_s[last_loud[e] + 1])
            if ends[k] - start >= REST_WINDOW_S:
                chunks.append((time_s[: e + 1], states[:, : e + 1]))
                return _closed_step(phase, chunks), start
        e = len(time_s) - 1
        since = (None if not quiet[e] else
                 first_of_run if last_loud[e] < 0 else float(time_s[last_loud[e] + 1]))
        chunks.append((time_s, states))
        t_now = ends[-1]
    return (_closed_step(phase, chunks) if chunks else None), None


def _closed_step(phase: str, chunks: list[tuple[FloatArray, FloatArray]]) -> PlantStep:
    time_s = np.concatenate([c[0] for c in chunks])
    return PlantStep(time_s, np.hstack([c[1] for c in chunks]), [phase] * len(time_s), [],
                     None)


def _start_plant(
    params: ModelParams,
    command: HermiteCommand,
    *,
    saturate_current: bool,
    rtol: float,
    atol: float,
    event_time_tol_s: float,
    max_events: int,
    min_hop_height_m: float,
) -> Plant:
    """A plant at rest at the command's start, given the whole command at once."""
    plant = Plant(
        params, start_position_m=float(command.position_m[0]),
        start_time_s=command.start_time_s, saturate_current=saturate_current, rtol=rtol,
        atol=atol, event_time_tol_s=event_time_tol_s, max_events=max_events,
        min_hop_height_m=min_hop_height_m,
    )
    plant.append(command.time_s, command.position_m, command.velocity_m_per_s)
    plant.finish()
    return plant


@dataclass
class _Samples:
    """The samples of a run (the rest state first) with the command and the forces."""

    time_s: FloatArray
    states: FloatArray
    phases: list[str]
    z_d: FloatArray
    zdot_d: FloatArray
    forces: FloatArray
    rest: FloatArray

    @classmethod
    def of(cls, params: ModelParams, plant: Plant, command: HermiteCommand,
           steps: list[PlantStep], *, saturate_current: bool,
           ends_in_flight: bool = False) -> _Samples:
        rest = plant.rest_state
        time_s = np.concatenate([[command.start_time_s], *(s.time_s for s in steps)])
        states = np.hstack([rest[:, None], *(s.states for s in steps)])
        phases = [model.initial_phase(params)] + [ph for s in steps for ph in s.phase]
        if ends_in_flight:
            phases[-1] = "flight"  # the run ends at the impact: its sample closes the flight
        z_d, zdot_d, zddot_d = command.evaluate(time_s)
        forces = sample_forces(params, states, phases, (z_d, zdot_d, zddot_d),
                               saturate_current=saturate_current)
        return cls(time_s, states, phases, z_d, zdot_d, forces, rest)

    def extended(self, command: HermiteCommand, closed: LinearSettling,
                 steps: list[PlantStep]) -> _Samples:
        """These samples followed by the closed-form settling's (forces affine there)."""
        time_s = np.concatenate([s.time_s for s in steps])
        states = np.hstack([s.states for s in steps])
        z_d, zdot_d, _ = command.evaluate(time_s)
        return _Samples(
            np.concatenate([self.time_s, time_s]), np.hstack([self.states, states]),
            self.phases + [ph for s in steps for ph in s.phase],
            np.concatenate([self.z_d, z_d]), np.concatenate([self.zdot_d, zdot_d]),
            np.hstack([self.forces, closed.forces(states)]), self.rest)

    def result(self, plant: Plant, **figures: Any) -> SimulationResult:
        """The SimulationResult of these samples; ``figures`` = the run's own summary."""
        apex = plant.apex_time_s
        return SimulationResult(
            time_s=self.time_s, states=self.states, phase=self.phases, z_d=self.z_d,
            zdot_d=self.zdot_d, motor_force_n=self.forces[0],
            spring_force_n=self.forces[1], ground_force_n=self.forces[2],
            events=plant.events, left_ground=apex is not None,
            liftoff_time_s=plant.liftoff_time_s if apex is not None else None,
            apex_time_s=apex, rest_state=[float(v) for v in self.rest],
            extra={"com_rest_m": plant.com_rest_m, "rest_depth_m": -float(self.rest[4])},
            **figures,
        )
