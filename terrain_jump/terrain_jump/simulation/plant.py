"""The hybrid plant (drive loop + hopper + terrain), advanced step by step.

A :class:`Plant` starts at rest in static equilibrium and integrates the model
forward from its current time to a later one, given only the command received
so far, the way a simulated rig or a simulated drive must: command samples
arrive over time (:meth:`Plant.append`), cubic Hermite between samples, as a
drive's PVT mode interpolates them; :meth:`Plant.finish` says no more will
come, after which the command holds its final position with zero velocity.
:func:`terrain_jump.simulation.simulator.simulate` is a loop over a plant that
received the whole command at once.

The right-hand side is :func:`terrain_jump.model.phase_dynamics`, the very
expressions the planner's NLP is built from, integrated by SUNDIALS CVODES
(adaptive Adams method, via CasADi). The command is a window of cubic pieces
given to the integrator as parameters, so one integrator call covers many
command pieces without restarts.

Hybrid events are found on the integrator's dense output grid and then
located by the Illinois method (modified regula falsi) to
``event_time_tol_s``:

===========  =========================================  ====================
phase        guard (event when it falls below 0)        next phase
===========  =========================================  ====================
stance       ground load F_s + m_f g                    flight (liftoff)
hold         F_static(d) - load                         penetration (yield)
hold         load                                       flight (liftoff)
penetration  penetration speed ddot                     hold (foot stopped)
flight       foot height above the floor                stance / penetration
flight       CoM velocity                               flight (apex)
===========  =========================================  ====================

The terrain is one-way: the foot stops when its penetration speed reaches 0
and is then held by the grains (no restoring motion). A landing is an
inelastic impact: on rigid ground the foot stops; on grains it hits the bottom
of its hole and shares its momentum with the added mass already there. A
foot that comes to rest with the spring already pulling it up harder than its
weight takes off at once. An apex counts (an ``apex`` event) when the CoM has
risen at least ``min_hop_height_m`` above rest; the first such apex is the
jump's (:attr:`Plant.hop_height_m`).

Two integrator sizes: an advance of at most :data:`SERVO_STEP_MAX_S` (a servo
step) is integrated by a small integrator (a window of
:data:`SERVO_WINDOW_INTERVALS` pieces, :data:`SERVO_GRID_POINTS` outputs),
cheap per call; a longer advance goes in chunks of at most
:data:`MAX_CHUNK_S` (:data:`WINDOW_INTERVALS` pieces, :data:`GRID_POINTS`
outputs). Either way the guards are checked at least every
``MAX_CHUNK_S / GRID_POINTS`` (0.31 ms). Integrators are built on first use
per parameter set, phase, tolerances and size, and cached
(:func:`clear_integrator_cache`). The integrator restarts at every call, and
each restart adds its own local error: stepped at 3 kHz, a jump agrees with
the whole-command run to ~0.1 um in hop height and ~1 us in event times
(the whole run is within ~3e-9 of the truth), at 80-100 us per step.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, NamedTuple

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from terrain_jump import model
from terrain_jump.commands import HermiteCommand
from terrain_jump.errors import CommandError, TerrainJumpError
from terrain_jump.params import ModelParams

FloatArray = NDArray[np.float64]

WINDOW_INTERVALS = 64  # command pieces one integrator call of a long advance can see
# The window sizes a long advance chooses from: the smallest that holds the pieces of
# the chunk ahead. Every right-hand-side evaluation computes all pieces of its window,
# so its cost grows with the window: a 20 ms chunk of a plan's command (pieces of 3-8
# ms) needs 4-8 pieces, a 2 kHz PVT stream's 40 (bench/README.md).
LONG_WINDOW_SIZES = (4, 8, 16, 32, WINDOW_INTERVALS)
GRID_POINTS = 64  # dense outputs per integrator call of a long advance
MAX_CHUNK_S = 0.02  # longest integrator call (so events are seen on a fine grid)
SERVO_WINDOW_INTERVALS = 4  # pieces one servo-step call sees (a step spans 1-3)
SERVO_GRID_POINTS = 4  # outputs per servo-step call
# Servo steps up to this long keep the guard spacing of long advances (0.31 ms).
SERVO_STEP_MAX_S = MAX_CHUNK_S * SERVO_GRID_POINTS / GRID_POINTS
_BIG_TIME_S = 1e6  # an interval end that is never reached

# A segment joins the command received before when its first sample repeats the
# last one to within these (closer than any drive resolves), or comes after it.
JOIN_TIME_TOL_S = 1e-12
JOIN_POSITION_TOL_M = 1e-9
JOIN_VELOCITY_TOL_M_PER_S = 1e-9

EVENT_NAMES = frozenset({"liftoff", "landing", "foot_stopped", "yield", "apex"})

# Guard tolerances: an event fires when a guard falls below -tol (hysteresis
# keeps a state sitting exactly on a boundary, like the granular rest state,
# from chattering).
_FORCE_TOL_N = 1e-7
_SPEED_TOL_M_PER_S = 1e-9
_HEIGHT_TOL_M = 1e-10
_GUARD_TOLS = {
    "stance": (_FORCE_TOL_N,),
    "hold": (0.0, _FORCE_TOL_N),
    "penetration": (_SPEED_TOL_M_PER_S,),
    "flight": (_HEIGHT_TOL_M, 0.0),
}


class SimulationError(TerrainJumpError):
    """The plant cannot do what was asked (advance backwards, a halted plant, a solver failure)."""


class CommandUnderrunError(SimulationError):
    """An advance past the end of the command received so far (a drive's buffer underrun)."""


@dataclass
class SimulationEvent:
    """A phase change (or the apex): when, what, and the phases before and after."""

    time_s: float
    name: str
    phase_before: str
    phase_after: str


def landings_after(events: Iterable[SimulationEvent], time_s: float) -> int:
    """How many ``landing`` events come after ``time_s`` (after the apex: touchdowns of
    the jump's landing, 1 when it does not bounce)."""
    return sum(1 for e in events if e.name == "landing" and e.time_s > time_s)


@dataclass(frozen=True)
class PlantStep:
    """What one :meth:`Plant.advance_to` did.

    ``time_s`` / ``states`` (one row per state of
    :data:`terrain_jump.model.STATE_NAMES`) / ``phase`` are the samples after
    the step's start up to its end: with ``samples=True`` the integrator's
    dense outputs and one sample at each event (state after the reset map,
    phase after the event); otherwise only the state at the step's end.
    ``events`` are the events of the step; ``stopped_on`` is the event the
    step stopped at (one of ``stop_on``), else None.
    """

    time_s: FloatArray
    states: FloatArray
    phase: list[str]
    events: list[SimulationEvent]
    stopped_on: SimulationEvent | None


class PlantForces(NamedTuple):
    """Force terms at one state (upward-positive, N)."""

    motor_n: float  # F_m on the motor block (after the current limit, if any)
    spring_n: float  # F_s on the rod
    ground_n: float  # force of the terrain on the foot


# --- integrators, built once per parameter set, phase and size ------------------


def _command_expression(
    t: ca.SX, breaks: ca.SX, coefficients: ca.SX, window: int
) -> tuple[ca.SX, ca.SX, ca.SX]:
    """z_d, zdot_d, zddot_d of a window of cubic pieces (piece k on [b_k, b_k+1))."""
    z = zd = zdd = ca.SX(0.0)
    for k in range(window):
        inside = (t >= breaks[k]) * (t < breaks[k + 1])
        s = t - breaks[k]
        c0, c1, c2, c3 = (coefficients[4 * k + i] for i in range(4))
        z += inside * (c0 + s * (c1 + s * (c2 + s * c3)))
        zd += inside * (c1 + s * (2 * c2 + 3 * s * c3))
        zdd += inside * (2 * c2 + 6 * s * c3)
    return z, zd, zdd


@dataclass(frozen=True)
class _Integrators:
    # (x0, p, floor) -> (states at `grid` outputs over [t_a, t_b], guards at x0 and there)
    dense: ca.Function
    single: ca.Function  # (x0, p, floor) -> (state at t_b, guards there)
    fractions: FloatArray  # output times as fractions of [t_a, t_b]


@dataclass(frozen=True)
class _PhaseAlgebra:
    guards: ca.Function  # (x, floor) -> guard values
    tolerances: FloatArray  # per guard, a column
    forces: ca.Function  # (x, [z_d, zdot_d, zddot_d]) -> (F_m, F_s, ground)


def _guards(params: ModelParams, phase: str, x: ca.SX, floor: ca.SX) -> list[ca.SX]:
    robot = params.robot
    if phase == "stance":
        return [model.ground_load(params, x)]
    if phase == "hold":
        am = params.terrain.added_mass
        assert am is not None
        load = model.ground_load(params, x)
        return [model.granular_static_force(robot, am, -x[4]) - load + _FORCE_TOL_N, load]
    if phase == "penetration":
        return [-x[5]]  # penetration speed
    return [x[4] - floor, model.com_velocity(robot, x)]  # flight


@lru_cache(maxsize=256)
def _integrators(
    params: ModelParams, phase: str, saturate: bool, rtol: float, atol: float, window: int,
    grid: int,
) -> _Integrators:
    x = ca.SX.sym("x", model.N_STATES)
    p = ca.SX.sym("p", 2 + (window + 1) + 4 * window)
    tau = ca.SX.sym("tau")
    t_a, t_b = p[0], p[1]
    t = t_a + (t_b - t_a) * tau
    z_d, zdot_d, zddot_d = _command_expression(t, p[2 : 3 + window], p[3 + window :], window)
    xdot, _ = model.phase_dynamics(params, phase, x, z_d, zdot_d, zddot_d, saturate=saturate)
    dae = {"x": x, "p": p, "t": tau, "ode": (t_b - t_a) * ca.vertcat(*xdot)}
    opts: dict[str, Any] = {
        "abstol": atol,
        "reltol": rtol,
        "linear_multistep_method": "adams",
        "nonlinear_solver_iteration": "functional",
        "max_num_steps": 200000,
        "show_eval_warnings": False,
    }
    fractions = np.linspace(0.0, 1.0, grid + 1)[1:]
    name = f"sim_{phase}_w{window}"
    dense = ca.integrator(f"{name}_dense{grid}", "cvodes", dae, 0.0,
                          [float(v) for v in fractions], opts)
    single = ca.integrator(f"{name}_single", "cvodes", dae, 0.0, 1.0, opts)
    # The guards are evaluated in the same call: one call per chunk, not two.
    guards = _algebra(params, phase, saturate).guards
    x0, p_mx, floor = ca.MX.sym("x0", model.N_STATES), ca.MX.sym("p", p.numel()), ca.MX.sym("f")
    xs = dense(x0=x0, p=p_mx)["xf"]
    xf = single(x0=x0, p=p_mx)["xf"]
    return _Integrators(
        ca.Function(f"{name}_dense{grid}_guarded", [x0, p_mx, floor],
                    [xs, guards.map(grid + 1)(ca.horzcat(x0, xs), floor)]),
        ca.Function(f"{name}_single_guarded", [x0, p_mx, floor], [xf, guards(xf, floor)]),
        fractions,
    )


@lru_cache(maxsize=32)
def _algebra(params: ModelParams, phase: str, saturate: bool) -> _PhaseAlgebra:
    x = ca.SX.sym("x", model.N_STATES)
    floor = ca.SX.sym("floor")
    guards = ca.Function(
        f"guards_{phase}", [x, floor], [ca.vertcat(*_guards(params, phase, x, floor))]
    )
    zs = ca.SX.sym("cmd", 3)
    _, forces = model.phase_dynamics(params, phase, x, zs[0], zs[1], zs[2], saturate=saturate)
    force_fn = ca.Function(
        f"forces_{phase}", [x, zs], [ca.vertcat(forces.motor, forces.spring, forces.ground)]
    )
    return _PhaseAlgebra(guards, np.array(_GUARD_TOLS[phase])[:, None], force_fn)


def clear_integrator_cache() -> None:
    """Forget the built integrators and guard functions (the next use builds them again)."""
    _integrators.cache_clear()
    _algebra.cache_clear()


def sample_forces(
    params: ModelParams,
    states: FloatArray,
    phases: list[str],
    command: tuple[FloatArray, FloatArray, FloatArray],
    *,
    saturate_current: bool = True,
) -> FloatArray:
    """F_m, F_s and the ground force (rows) at sampled states (columns) in their phases.

    ``command`` is (z_d, zdot_d, zddot_d) at the samples' times.
    """
    z_d, zdot_d, zddot_d = command
    forces = np.zeros((3, states.shape[1]))
    for ph in set(phases):
        idx = np.array([i for i, q in enumerate(phases) if q == ph])
        fn = _algebra(params, ph, saturate_current).forces
        cmd = np.vstack([z_d[idx], zdot_d[idx], zddot_d[idx]])
        forces[:, idx] = np.array(fn.map(len(idx))(states[:, idx], cmd))
    return forces


def _next_phase(params: ModelParams, phase: str, guard_index: int) -> tuple[str, str]:
    """(event name, next phase) for a guard that fired."""
    granular = params.terrain.is_granular
    if phase == "stance":
        return "liftoff", "flight"
    if phase == "hold":
        return ("yield", "penetration") if guard_index == 0 else ("liftoff", "flight")
    if phase == "penetration":
        return "foot_stopped", "hold"
    if guard_index == 0:
        return "landing", ("penetration" if granular else "stance")
    return "apex", "flight"


# --- the command received so far ------------------------------------------------


class _CommandBuffer:
    """Received samples as cubic pieces [start, end); after finish, a hold piece to forever."""

    def __init__(self, start_time_s: float, start_position_m: float) -> None:
        self.n = 0
        self._starts = np.empty(64)
        self._ends = np.empty(64)
        self._coef = np.empty((64, 4))
        # The last received sample; before any, the plant's rest: z_d held, zero velocity.
        self.last = (start_time_s, start_position_m, 0.0)
        self.received_any = False
        self.finished = False

    @property
    def end_time_s(self) -> float:
        return self.last[0]

    def copy(self) -> _CommandBuffer:
        twin = _CommandBuffer.__new__(_CommandBuffer)
        twin.__dict__.update(self.__dict__)
        twin._starts, twin._ends, twin._coef = (self._starts.copy(), self._ends.copy(),
                                                self._coef.copy())
        return twin

    def _push(self, starts: FloatArray, ends: FloatArray, coef: FloatArray) -> None:
        m = len(starts)
        if self.n + m > len(self._starts):
            size = max(2 * len(self._starts), self.n + m)
            for name in ("_starts", "_ends", "_coef"):
                old = getattr(self, name)
                new = np.empty((size, *old.shape[1:]))
                new[: self.n] = old[: self.n]
                setattr(self, name, new)
        self._starts[self.n : self.n + m] = starts
        self._ends[self.n : self.n + m] = ends
        self._coef[self.n : self.n + m] = coef
        self.n += m

    def append(self, t: FloatArray, z: FloatArray, v: FloatArray) -> None:
        """Samples already checked to join (t[0] == last time, or after it)."""
        t0, z0, v0 = self.last
        if t[0] - t0 <= JOIN_TIME_TOL_S:
            # The first sample repeats the last one: the pieces start from what was
            # received (exactly continuous), except that the first segment's starting
            # velocity is its own (the plant at rest does not constrain it).
            t, z, v = t.copy(), z.copy(), v.copy()
            t[0], z[0] = t0, z0
            if self.received_any:
                v[0] = v0
        else:
            t, z, v = np.append(t0, t), np.append(z0, z), np.append(v0, v)
        if len(t) >= 2:
            coef = HermiteCommand(t, z, v).coefficients()
            self._push(t[:-1], t[1:], coef)
        self.last = (float(t[-1]), float(z[-1]), float(v[-1]))
        self.received_any = True

    def finish(self) -> None:
        t_last, z_last, _ = self.last
        self._push(np.array([t_last]), np.array([_BIG_TIME_S]),
                   np.array([[z_last, 0.0, 0.0, 0.0]]))
        self.finished = True

    def parameters(self, t: float, window: int) -> tuple[FloatArray, float]:
        """Integrator parameters of the window starting at the piece that contains t; its end."""
        starts = self._starts[: self.n]
        k0 = min(max(int(np.searchsorted(starts, t, side="right")) - 1, 0), self.n - 1)
        k1 = min(k0 + window, self.n)
        m = k1 - k0
        p = np.zeros(3 + 5 * window)
        breaks = p[2 : 3 + window]
        breaks[:] = _BIG_TIME_S  # the last piece of a window extends past its end
        breaks[:m] = starts[k0:k1]
        breaks[0] = min(breaks[0], t)
        p[3 + window : 3 + window + 4 * m] = self._coef[k0:k1].ravel()
        return p, float(self._ends[k1 - 1])

    def pieces_spanned(self, t_a: float, t_b: float) -> int:
        """How many pieces [t_a, t_b] touches (at least 1)."""
        starts = self._starts[: self.n]
        k0 = max(int(np.searchsorted(starts, t_a, side="right")) - 1, 0)
        k1 = max(int(np.searchsorted(starts, t_b, side="left")) - 1, 0)
        return max(k1 - k0 + 1, 1)

    def evaluate(self, t: float) -> tuple[float, float, float]:
        """z_d, zdot_d, zddot_d at t (within what was received)."""
        if self.n == 0:
            return self.last[1], 0.0, 0.0
        k = min(max(int(np.searchsorted(self._starts[: self.n], t, side="right")) - 1, 0),
                self.n - 1)
        s = t - float(self._starts[k])
        c0, c1, c2, c3 = (float(c) for c in self._coef[k])
        return (c0 + s * (c1 + s * (c2 + s * c3)), c1 + s * (2.0 * c2 + 3.0 * s * c3),
                2.0 * c2 + 6.0 * s * c3)


def _samples_array(name: str, values: ArrayLike) -> FloatArray:
    try:
        arr = np.atleast_1d(np.asarray(values, dtype=float))
    except (TypeError, ValueError) as exc:
        raise CommandError(f"command {name} must be numbers: {exc}") from None
    if arr.ndim != 1:
        raise CommandError(f"command {name} must be a number or a 1-D array, got shape "
                           f"{arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        k = int(np.argmax(bad))
        raise CommandError(f"command {name}[{k}] is {float(arr[k])!r}: values must be finite")
    return arr


class _Samples:
    """Samples of one step, collected in pieces and joined at the end."""

    def __init__(self) -> None:
        self.times: list[FloatArray] = []
        self.states: list[FloatArray] = []
        self.phases: list[str] = []

    def add(self, times: FloatArray, states: FloatArray, phase: str) -> None:
        self.times.append(times)
        self.states.append(states)
        self.phases.extend([phase] * len(times))

    def relabel_last(self, phase: str) -> None:
        if self.phases:
            self.phases[-1] = phase


# --- the plant --------------------------------------------------------------------


class Plant:
    """The hybrid plant, advanced in time given the command received so far.

    Starts at ``start_time_s`` at rest in static equilibrium
    (:func:`terrain_jump.model.rest_state` with the drive settled at
    ``start_position_m``, the command's z_d there) in
    :func:`terrain_jump.model.initial_phase`. Feed it command samples with
    :meth:`append`, close the command with :meth:`finish`, and advance it
    with :meth:`advance_to`. Actuator current saturates at the drive's limit
    when ``saturate_current``. ``rtol`` / ``atol`` are the integrator's
    tolerances, ``event_time_tol_s`` the width events are located to. After
    ``max_events`` events the plant stops (:attr:`halted`: a chattering
    contact). Errors leave the plant as it was.
    """

    def __init__(
        self,
        params: ModelParams,
        *,
        start_position_m: float = 0.0,
        start_time_s: float = 0.0,
        saturate_current: bool = True,
        rtol: float = 1e-8,
        atol: float = 1e-12,
        event_time_tol_s: float = 1e-10,
        max_events: int = 200,
        min_hop_height_m: float = 1e-3,
    ) -> None:
        if not (0.0 < rtol < 1.0 and 0.0 < atol < 1.0):
            raise SimulationError(f"tolerances must be in (0, 1), got rtol={rtol}, atol={atol}")
        for name, value in (("start_position_m", start_position_m),
                            ("start_time_s", start_time_s),
                            ("min_hop_height_m", min_hop_height_m)):
            if not math.isfinite(value):
                raise SimulationError(f"{name} must be finite, got {value!r}")
        if not (math.isfinite(event_time_tol_s) and event_time_tol_s > 0.0):
            raise SimulationError(f"event_time_tol_s must be > 0, got {event_time_tol_s!r}")
        if max_events < 1:
            raise SimulationError(f"max_events must be >= 1, got {max_events!r}")
        self.params = params
        self.saturate_current = saturate_current
        self._rtol, self._atol = rtol, atol
        self._event_tol_s = event_time_tol_s
        self._max_events = max_events
        self._min_hop_m = min_hop_height_m
        self._x = np.array(model.rest_state(params, z_d0=float(start_position_m)))
        self._rest = self._x.copy()
        self._com_rest_m = float(model.com_height(params.robot, self._rest))
        self._phase = model.initial_phase(params)
        self._floor_m = float(self._rest[4])  # flight's landing height: 0, or the hole's bottom
        self._t = self._start_time_s = float(start_time_s)
        self._command = _CommandBuffer(self._t, float(start_position_m))
        self._events: list[SimulationEvent] = []
        self._liftoff_s: float | None = None
        self._apex_s: float | None = None
        self._apex_state: FloatArray | None = None
        self._apex_armed = True  # one apex per flight
        self._change_pending = False  # a phase change whose follow-up checks are due
        self._halted: str | None = None
        self._functions: dict[tuple[str, int, int], tuple[_Integrators, _PhaseAlgebra]] = {}

    def copy(self) -> Plant:
        """An independent plant in the same state (time, state, phase, events, command
        received so far), sharing the built integrators: a run can branch here, as the
        planner's landing candidates branch at the apex, without integrating the common
        part again."""
        twin = Plant.__new__(Plant)
        twin.__dict__.update(self.__dict__)
        twin._x = self._x.copy()
        twin._rest = self._rest.copy()
        twin._events = list(self._events)
        twin._apex_state = None if self._apex_state is None else self._apex_state.copy()
        twin._command = self._command.copy()
        return twin

    def resume_at(self, t_s: float, state: ArrayLike) -> None:
        """Take up time ``t_s`` and ``state`` (same phase, no event between): the end of a
        segment the simulator computed in closed form from this plant's state."""
        x = np.asarray(state, dtype=float)
        if not (math.isfinite(t_s) and t_s >= self._t) or x.shape != self._x.shape or (
                not np.all(np.isfinite(x))):
            raise SimulationError(f"resume_at: a finite time from {self._t!r} s on and a "
                                  f"finite state of {model.N_STATES} values, got {t_s!r}")
        if self._halted is not None or self._change_pending:
            raise SimulationError("resume_at: the plant is halted or at a phase change")
        self._t, self._x = float(t_s), x.copy()

    # --- what it is now ------------------------------------------------------------

    @property
    def time_s(self) -> float:
        """The plant's current time."""
        return self._t

    @property
    def state(self) -> FloatArray:
        """The current state (a copy), ordered as :data:`terrain_jump.model.STATE_NAMES`."""
        return self._x.copy()

    @property
    def phase(self) -> str:
        """The current phase (one of :data:`terrain_jump.model.PHASES`)."""
        return self._phase

    @property
    def events(self) -> list[SimulationEvent]:
        """Every event so far, in order (a copy)."""
        return list(self._events)

    @property
    def rest_state(self) -> FloatArray:
        """The state the plant started in (a copy)."""
        return self._rest.copy()

    @property
    def com_rest_m(self) -> float:
        """CoM height at rest, the reference of an apex's rise."""
        return self._com_rest_m

    @property
    def liftoff_time_s(self) -> float | None:
        """The jump's liftoff once its apex is known; before that the latest liftoff, if any."""
        return self._liftoff_s

    @property
    def apex_time_s(self) -> float | None:
        """Time of the jump's apex (the first that rose ``min_hop_height_m``), once known."""
        return self._apex_s

    @property
    def apex_state(self) -> FloatArray | None:
        """State at the jump's apex (a copy), once known."""
        return None if self._apex_state is None else self._apex_state.copy()

    @property
    def hop_height_m(self) -> float | None:
        """z_r(apex) - z_r(rest) of the jump, once its apex is known."""
        if self._apex_state is None:
            return None
        return float(self._apex_state[2] - self._rest[2])

    @property
    def command_end_s(self) -> float:
        """Time of the last command sample received (the plant's start before any)."""
        return self._command.end_time_s

    @property
    def finished(self) -> bool:
        """True once :meth:`finish` said no more command samples will come."""
        return self._command.finished

    @property
    def halted(self) -> str | None:
        """Why the plant stopped for good (too many events), or None."""
        return self._halted

    def command_at(self, t_s: float) -> tuple[float, float, float]:
        """z_d, zdot_d, zddot_d of the command at t_s (from the plant's start to the received end).

        Before any sample arrives, the command is the start position held still.
        """
        t = float(t_s)
        if not (math.isfinite(t) and t >= self._start_time_s):
            raise SimulationError(f"command time must be finite and not before the plant's "
                                  f"start ({self._start_time_s!r} s), got {t_s!r}")
        if not self._command.finished and t > self._command.end_time_s:
            raise CommandUnderrunError(
                f"no command at t = {t!r} s: the command received so far ends at "
                f"{self._command.end_time_s!r} s")
        return self._command.evaluate(t)

    def forces(self) -> PlantForces:
        """F_m, F_s and the ground force at the current state and command."""
        cmd = self._command.evaluate(self._t)
        fn = _algebra(self.params, self._phase, self.saturate_current).forces
        f_m, f_s, ground = np.array(fn(self._x, cmd)).ravel()
        return PlantForces(float(f_m), float(f_s), float(ground))

    # --- the command -----------------------------------------------------------------

    def append(self, time_s: ArrayLike, z_d_m: ArrayLike, zdot_d_m_per_s: ArrayLike) -> None:
        """Receive command samples (a segment; scalars for one sample).

        Times strictly increasing. The first sample either repeats the last
        one received (same time, z_d and zdot_d to within the JOIN_*
        tolerances; the plant's start position for the first segment, whose
        starting velocity is free) or comes after it, joined to it by a cubic
        Hermite piece. Raises :class:`CommandError` (nothing received) on bad
        samples, a segment that does not join, or after :meth:`finish`.
        """
        if self._command.finished:
            raise CommandError("the command is finished: no samples can be appended after "
                               "finish()")
        t = _samples_array("time", time_s)
        z = _samples_array("z_d", z_d_m)
        v = _samples_array("zdot_d", zdot_d_m_per_s)
        if not (len(t) == len(z) == len(v)) or len(t) == 0:
            raise CommandError(f"command segment arrays must be non-empty and of equal length, "
                               f"got {len(t)}, {len(z)}, {len(v)}")
        steps = np.diff(t)
        if np.any(steps <= 0.0):
            k = int(np.argmax(steps <= 0.0))
            raise CommandError(
                f"command times must be strictly increasing: time[{k + 1}] = "
                f"{float(t[k + 1])!r} s after time[{k}] = {float(t[k])!r} s")
        t_last, z_last, v_last = self._command.last
        gap = float(t[0]) - t_last
        if gap < -JOIN_TIME_TOL_S:
            raise CommandError(
                f"command segment starts at t = {float(t[0])!r} s, before the end of the "
                f"command received so far ({t_last!r} s)")
        if gap <= JOIN_TIME_TOL_S:
            what = "received so far" if self._command.received_any else "start position"
            if abs(float(z[0]) - z_last) > JOIN_POSITION_TOL_M:
                raise CommandError(
                    f"command segment does not join at t = {t_last!r} s: z_d = "
                    f"{float(z[0])!r} m, the {what} is {z_last!r} m")
            if self._command.received_any and abs(float(v[0]) - v_last) > \
                    JOIN_VELOCITY_TOL_M_PER_S:
                raise CommandError(
                    f"command segment does not join at t = {t_last!r} s: zdot_d = "
                    f"{float(v[0])!r} m/s, the command received so far has {v_last!r} m/s")
        self._command.append(t, z, v)

    def finish(self) -> None:
        """No more samples: after the last one the command holds its position, zero velocity.

        Calling it again does nothing.
        """
        if not self._command.finished:
            self._command.finish()

    # --- advancing ---------------------------------------------------------------

    def advance_to(
        self, t_s: float, *, stop_on: Collection[str] = (), samples: bool = False
    ) -> PlantStep:
        """Integrate from the current time to ``t_s`` (the plant's time is then exactly t_s).

        Stops early at the first event named in ``stop_on`` (``"apex"``,
        ``"liftoff"``, ...; the plant's time is then the event's; call again
        to go on), or when the plant halts (:attr:`halted`). ``samples``
        records the dense samples of the step (see :class:`PlantStep`).
        Raises :class:`SimulationError` for a t_s before the current time or
        not finite, on a halted plant or a solver failure;
        :class:`CommandUnderrunError` for a t_s past the command received so
        far (unless finished). Refusals leave the plant unchanged; after a
        solver failure it stays where its last good integrator call ended.
        """
        try:
            t_target = float(t_s)
        except (TypeError, ValueError):
            raise SimulationError(f"advance_to: the time must be a number, got {t_s!r}") from None
        if not math.isfinite(t_target):
            raise SimulationError(f"advance_to: the time must be finite, got {t_s!r}")
        if t_target < self._t:
            raise SimulationError(
                f"cannot advance backwards: t = {t_target!r} s is before the plant's time "
                f"{self._t!r} s")
        if self._halted is not None:
            raise SimulationError(f"the plant has stopped at t = {self._t!r} s: {self._halted}")
        if not self._command.finished and t_target > self._command.end_time_s:
            raise CommandUnderrunError(
                f"cannot advance to t = {t_target!r} s: the command received so far ends at "
                f"{self._command.end_time_s!r} s (append more samples, or finish() it)")
        unknown = set(stop_on) - EVENT_NAMES
        if unknown:
            raise SimulationError(f"unknown event name(s) {sorted(unknown)} in stop_on; "
                                  f"events are {sorted(EVENT_NAMES)}")

        if t_target - self._t <= SERVO_STEP_MAX_S:
            window, grid = SERVO_WINDOW_INTERVALS, SERVO_GRID_POINTS
        else:
            window, grid = WINDOW_INTERVALS, GRID_POINTS
        record = _Samples() if samples else None
        first_event = len(self._events)
        stopped: SimulationEvent | None = None
        if self._change_pending:  # the last step stopped at a phase change
            liftoff = self._complete_phase_change(record)
            if liftoff is not None and liftoff.name in stop_on:
                stopped = liftoff
        while stopped is None and self._t < t_target and self._halted is None:
            event = self._chunk(t_target, window, grid, record)
            if event is None:
                continue
            if event.name in stop_on:
                self._change_pending = event.name != "apex"
                stopped = event
            elif event.name != "apex":
                liftoff = self._complete_phase_change(record)
                if liftoff is not None and liftoff.name in stop_on:
                    stopped = liftoff

        if record is None:
            times, states, phases = np.array([self._t]), self._x[:, None].copy(), [self._phase]
        elif record.times:
            times = np.concatenate(record.times)
            states = np.hstack(record.states)
            phases = record.phases
        else:
            times, states, phases = np.zeros(0), np.zeros((model.N_STATES, 0)), []
        return PlantStep(times, states, phases, self._events[first_event:], stopped)

    def _complete_phase_change(self, record: _Samples | None) -> SimulationEvent | None:
        """After a phase change: a foot come to rest under tension leaves at once; event cap.

        DESIGN.md: takeoff needs ddot = 0 and tension beyond m_f g. The liftoff
        guard only fires on a crossing, so it is checked on entry; otherwise the
        ground would hold the foot down. Returns that liftoff, if any.
        """
        self._change_pending = False
        liftoff = None
        if self._phase in model.FOOT_FIXED_PHASES and (
            float(model.ground_load(self.params, self._x)) + _FORCE_TOL_N < 0.0
        ):
            self._take_off(self._t, self._x)
            liftoff = SimulationEvent(self._t, "liftoff", self._phase, "flight")
            self._events.append(liftoff)
            self._phase = "flight"
            if record is not None:
                record.relabel_last("flight")  # the event's sample is already in flight
        if len(self._events) >= self._max_events:
            self._halted = f"stopped after {self._max_events} phase changes (chattering contact?)"
        return liftoff

    def _take_off(self, t: float, x: FloatArray) -> None:
        self._floor_m = float(x[4])
        self._apex_armed = True
        if self._apex_s is None:  # the jump's liftoff is the last one before its apex
            self._liftoff_s = t

    def _chunk(
        self, t_target: float, window: int, grid: int, record: _Samples | None
    ) -> SimulationEvent | None:
        """One integrator call from the current time; up to and including its first event.

        Returns the event (None for no event, or an apex too low to count).
        """
        params, phase, x, t = self.params, self._phase, self._x, self._t
        if window == WINDOW_INTERVALS:  # a long advance: the smallest window that will do
            needed = self._command.pieces_spanned(t, min(t + MAX_CHUNK_S, t_target))
            window = next(w for w in LONG_WINDOW_SIZES if w >= needed or w == WINDOW_INTERVALS)
        key = (phase, window, grid)
        if key not in self._functions:  # a dict lookup: hashing the params costs more
            self._functions[key] = (
                _integrators(params, phase, self.saturate_current, self._rtol, self._atol,
                             window, grid),
                _algebra(params, phase, self.saturate_current),
            )
        ints, alg = self._functions[key]
        p, window_end = self._command.parameters(t, window)
        t_end = min(t + MAX_CHUNK_S, window_end, t_target)
        p[0], p[1] = t, t_end
        xs, g_all = self._integrate(ints.dense, x, p, phase)
        grid_t = t + (t_end - t) * ints.fractions
        grid_t[-1] = t_end  # exactly, so steps land on the times asked for
        tols = alg.tolerances
        g_all += tols
        # An event: a guard that was >= 0 falls below 0 (apex only once per flight).
        fired = (g_all[:, :-1] >= 0.0) & (g_all[:, 1:] < 0.0)
        if phase == "flight" and not self._apex_armed:
            fired[1] = False
        if not fired.any():
            if record is not None:
                record.add(grid_t, xs, phase)
            self._x, self._t = xs[:, -1].copy(), t_end
            return None

        j = int(np.argmax(fired.any(axis=0)))  # first grid interval with an event
        if record is not None:  # the samples before it
            record.add(grid_t[:j], xs[:, :j], phase)
        t_lo = t if j == 0 else float(grid_t[j - 1])
        x_lo = x if j == 0 else xs[:, j - 1].copy()
        t_hi = float(grid_t[j])
        guard_index = int(np.argmax(fired[:, j]))
        # Locate the first guard that fired: Illinois (modified regula falsi) on the
        # bracket [t_lo, t_hi]; superlinear, where bisection to 1e-10 s takes ~22
        # integrator calls. Trial points stay tol/2 inside the bracket, so it shrinks
        # to event_time_tol_s as bisection's would, and the event is still the first
        # point found with the guard below 0.
        x_hi = xs[:, j].copy()
        g_lo, g_hi = float(g_all[guard_index, j]), float(g_all[guard_index, j + 1])
        tol = float(tols[guard_index, 0])
        margin = 0.5 * self._event_tol_s
        retained = 0  # +1: t_lo moved last, -1: t_hi moved last
        iterations = 0
        while t_hi - t_lo > self._event_tol_s:
            iterations += 1
            if g_lo > g_hi and iterations <= 40:
                t_new = t_hi - g_hi * (t_hi - t_lo) / (g_hi - g_lo)
            else:  # a guard flat at 0, or no progress: bisection finishes in <= 22 steps
                t_new = 0.5 * (t_lo + t_hi)
            t_new = min(max(t_new, t_lo + margin), t_hi - margin)
            p[0], p[1] = t_lo, t_new
            x_col, g_col = self._integrate(ints.single, x_lo, p, phase)
            x_new = x_col.ravel()
            g_new = float(g_col[guard_index, 0] + tol)
            if g_new < 0.0:
                t_hi, x_hi, g_hi = t_new, x_new, g_new
                if retained == -1:
                    g_lo *= 0.5
                retained = -1
            else:
                t_lo, x_lo, g_lo = t_new, x_new, g_new
                if retained == 1:
                    g_hi *= 0.5
                retained = 1
        t_event, x = t_hi, x_hi.copy()
        name, next_phase = _next_phase(params, phase, guard_index)

        if name == "apex":
            event = None
            if float(model.com_height(params.robot, x)) - self._com_rest_m >= self._min_hop_m:
                event = SimulationEvent(t_event, "apex", phase, phase)
                self._events.append(event)
                self._apex_armed = False
                if self._apex_s is None:
                    self._apex_s, self._apex_state = t_event, x.copy()
            if record is not None:
                record.add(np.array([t_event]), x[:, None], phase)
            self._x, self._t = x, t_event
            return event

        # Reset maps at the phase change.
        if name == "liftoff":
            self._take_off(t_event, x)
        elif name == "foot_stopped":
            x[5] = 0.0
        elif name == "landing":
            robot = params.robot
            if params.terrain.is_granular:
                am = params.terrain.added_mass
                assert am is not None
                m_g = float(model.added_mass(robot, am, -float(x[4])))
                x[5] = robot.foot_mass_kg * x[5] / (robot.foot_mass_kg + m_g)
            else:
                x[5] = 0.0
        event = SimulationEvent(t_event, name, phase, next_phase)
        self._events.append(event)
        if record is not None:
            record.add(np.array([t_event]), x[:, None], next_phase)
        self._x, self._t, self._phase = x, t_event, next_phase
        return event

    def _integrate(self, fn: ca.Function, x0: FloatArray, p: FloatArray,
                   phase: str) -> tuple[FloatArray, FloatArray]:
        """States and guard values (columns) from x0 over [p[0], p[1]]."""
        try:
            xs, guards = fn(x0, p, self._floor_m)
            return np.array(xs), np.array(guards)
        except RuntimeError as exc:  # CVODES gave up (too many steps, error test failures)
            raise SimulationError(
                f"the integrator failed in phase {phase!r} between t = {float(p[0])!r} s "
                f"and {float(p[1])!r} s: {exc}") from None
