"""Forward simulation of an open-loop actuator command on a terrain.

The right-hand side is :func:`terrain_jump.model.phase_dynamics`, the very
expressions the planner's NLP is built from, integrated by SUNDIALS CVODES
(adaptive Adams method, via CasADi). The command is a piecewise cubic curve
given to the integrator as parameters, so one integrator call covers many
command intervals without restarts.

Hybrid events are found on the integrator's dense output grid and then
located by bisection to ``event_time_tol_s``:

===========  =========================================  ====================
phase        guard (event when it falls below 0)        next phase
===========  =========================================  ====================
stance       ground load F_s + m_f g                    flight (liftoff)
hold         F_static(d) - load                         penetration
hold         load                                       flight (liftoff)
penetration  penetration speed ddot                     hold (foot stops)
flight       foot height above the floor                stance / penetration
flight       CoM velocity                               apex (stop)
===========  =========================================  ====================

The terrain is one-way: the foot stops when its penetration speed reaches 0
and is then held by the grains (no restoring motion). A landing is an
inelastic impact: on rigid ground the foot stops; on grains it hits the bottom
of its hole and shares its momentum with the added mass already there.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from terrain_jump import model
from terrain_jump.commands import HermiteCommand
from terrain_jump.errors import CommandError
from terrain_jump.params import ModelParams

FloatArray = NDArray[np.float64]

WINDOW_INTERVALS = 64  # command intervals one integrator call can see
GRID_POINTS = 64  # dense outputs per integrator call
MAX_CHUNK_S = 0.02  # longest integrator call (so events are seen on a fine grid)
_BIG_TIME_S = 1e6  # an interval end that is never reached

# Guard tolerances: an event fires when a guard falls below -tol (hysteresis
# keeps a state sitting exactly on a boundary, like the granular rest state,
# from chattering).
_FORCE_TOL_N = 1e-7
_SPEED_TOL_M_PER_S = 1e-9
_HEIGHT_TOL_M = 1e-10


@dataclass
class SimulationEvent:
    """A phase change: when, what, and the phases before and after."""

    time_s: float
    name: str
    phase_before: str
    phase_after: str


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

    def state(self, name: str) -> FloatArray:
        """One state's time series by name (``"z_r"``...)."""
        return self.states[model.STATE_NAMES.index(name)]

    @property
    def peak_motor_force_n(self) -> float:
        """Largest |F_m| over the samples."""
        return float(np.max(np.abs(self.motor_force_n)))

    def summary(self) -> dict[str, object]:
        """The figures a person or script wants (JSON-ready)."""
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
            "events": [
                {"time_s": e.time_s, "name": e.name, "from": e.phase_before, "to": e.phase_after}
                for e in self.events
            ],
            "message": self.message,
        }


# --- integrators, built once per parameter set and phase ---------------------


def _command_expression(
    t: ca.SX, breaks: ca.SX, coefficients: ca.SX
) -> tuple[ca.SX, ca.SX, ca.SX]:
    """z_d, zdot_d, zddot_d of a window of cubic pieces (piece k on [b_k, b_k+1))."""
    z = zd = zdd = ca.SX(0.0)
    for k in range(WINDOW_INTERVALS):
        inside = (t >= breaks[k]) * (t < breaks[k + 1])
        s = t - breaks[k]
        c0, c1, c2, c3 = (coefficients[4 * k + i] for i in range(4))
        z += inside * (c0 + s * (c1 + s * (c2 + s * c3)))
        zd += inside * (c1 + s * (2 * c2 + 3 * s * c3))
        zdd += inside * (2 * c2 + 6 * s * c3)
    return z, zd, zdd


@dataclass
class _PhaseFunctions:
    dense: ca.Function  # integrator with GRID_POINTS outputs over [t_a, t_b]
    single: ca.Function  # integrator with one output at t_b
    guards: ca.Function  # x -> guard values (mapped over columns)
    forces: ca.Function  # (x, z_d, zdot_d, zddot_d) -> (F_m, F_s, ground)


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


_GUARD_TOLS = {
    "stance": (_FORCE_TOL_N,),
    "hold": (0.0, _FORCE_TOL_N),
    "penetration": (_SPEED_TOL_M_PER_S,),
    "flight": (_HEIGHT_TOL_M, 0.0),
}


@lru_cache(maxsize=32)
def _phase_functions(
    params: ModelParams, phase: str, saturate: bool, rtol: float, atol: float
) -> _PhaseFunctions:
    x = ca.SX.sym("x", model.N_STATES)
    n_p = 2 + (WINDOW_INTERVALS + 1) + 4 * WINDOW_INTERVALS
    p = ca.SX.sym("p", n_p)
    tau = ca.SX.sym("tau")
    t_a, t_b = p[0], p[1]
    t = t_a + (t_b - t_a) * tau
    breaks = p[2 : 3 + WINDOW_INTERVALS]
    coefficients = p[3 + WINDOW_INTERVALS :]
    z_d, zdot_d, zddot_d = _command_expression(t, breaks, coefficients)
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
    grid = [float(v) for v in np.linspace(0.0, 1.0, GRID_POINTS + 1)[1:]]
    dense = ca.integrator(f"sim_{phase}_dense", "cvodes", dae, 0.0, grid, opts)
    single = ca.integrator(f"sim_{phase}_single", "cvodes", dae, 0.0, 1.0, opts)

    floor = ca.SX.sym("floor")
    guards = ca.Function(
        f"guards_{phase}", [x, floor], [ca.vertcat(*_guards(params, phase, x, floor))]
    )
    zs = ca.SX.sym("cmd", 3)
    _, forces = model.phase_dynamics(params, phase, x, zs[0], zs[1], zs[2], saturate=saturate)
    force_fn = ca.Function(
        f"forces_{phase}", [x, zs], [ca.vertcat(forces.motor, forces.spring, forces.ground)]
    )
    return _PhaseFunctions(dense, single, guards, force_fn)


# --- the event loop --------------------------------------------------------


class _Windows:
    """The command cut into windows of WINDOW_INTERVALS pieces, as integrator parameters."""

    def __init__(self, command: HermiteCommand) -> None:
        coef = command.coefficients()
        times = command.time_s
        # Pieces: the command's intervals, then a constant hold to "forever".
        hold = np.array([[command.position_m[-1], 0.0, 0.0, 0.0]])
        self.coef = np.vstack([coef, hold])
        self.starts = np.append(times[:-1], times[-1])
        self.ends = np.append(times[1:], _BIG_TIME_S)
        self.t0 = float(times[0])

    def parameters(self, t: float) -> tuple[FloatArray, float]:
        """Parameters of the window starting at the piece that contains t; and its end."""
        k0 = int(
            np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, len(self.starts) - 1)
        )
        k1 = min(k0 + WINDOW_INTERVALS, len(self.starts))
        n = k1 - k0
        breaks = np.full(WINDOW_INTERVALS + 1, _BIG_TIME_S)
        breaks[:n] = self.starts[k0:k1]
        window_end = self.ends[k1 - 1]
        breaks[n] = _BIG_TIME_S  # the last piece of a window extends past its end
        breaks[0] = min(breaks[0], t)
        coef = np.zeros((WINDOW_INTERVALS, 4))
        coef[:n] = self.coef[k0:k1]
        return np.concatenate([[0.0, 0.0], breaks, coef.ravel()]), float(window_end)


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
) -> SimulationResult:
    """Execute ``command`` open loop from rest on ``params.terrain``.

    Runs until the CoM apex of a jump at least ``min_hop_height_m`` high (plus
    ``post_apex_s`` to catch the rod's own peak, unless the foot lands first),
    or ``settle_time_s`` after the command ends if the robot never leaves the
    ground. Actuator current saturates at the drive's limit when
    ``saturate_current``.
    """
    if not (0.0 < rtol < 1.0 and 0.0 < atol < 1.0):
        raise CommandError(f"tolerances must be in (0, 1), got rtol={rtol}, atol={atol}")
    windows = _Windows(command)
    x = np.array(model.rest_state(params, z_d0=float(command.position_m[0])))
    rest = x.copy()
    robot = params.robot
    com_rest = float(model.com_height(robot, rest))
    phase = model.initial_phase(params)
    floor = float(rest[4])  # flight's landing height: rigid 0, or the bottom of the hole
    t = windows.t0
    t_stop = command.end_time_s + settle_time_s

    times, columns, phases = [t], [x.copy()], [phase]
    events: list[SimulationEvent] = []
    liftoff: float | None = None
    apex_time: float | None = None
    apex_state: FloatArray | None = None
    message = ""

    def guard_values(fns: _PhaseFunctions, xs: FloatArray) -> FloatArray:
        return np.array(fns.guards(xs, floor)).reshape(-1, xs.shape[1] if xs.ndim > 1 else 1)

    while t < t_stop:
        fns = _phase_functions(params, phase, saturate_current, rtol, atol)
        p, window_end = windows.parameters(t)
        t_end = min(t + MAX_CHUNK_S, window_end, t_stop)
        if apex_time is not None:
            t_end = min(t_end, apex_time + post_apex_s)
        p[0], p[1] = t, t_end
        xs = np.array(fns.dense(x0=x, p=p)["xf"])
        grid_t = t + (t_end - t) * np.linspace(0.0, 1.0, GRID_POINTS + 1)[1:]
        tols = np.array(_GUARD_TOLS[phase])[:, None]
        g_prev = guard_values(fns, x[:, None]) + tols
        g_grid = guard_values(fns, xs) + tols
        g_all = np.hstack([g_prev, g_grid])
        # An event: a guard that was >= 0 falls below 0 (apex only counts once).
        fired = (g_all[:, :-1] >= 0.0) & (g_all[:, 1:] < 0.0)
        if phase == "flight" and apex_time is not None:
            fired[1] = False
        if not fired.any():
            times.extend(grid_t)
            columns.extend(xs.T)
            phases.extend([phase] * GRID_POINTS)
            x, t = xs[:, -1].copy(), float(grid_t[-1])
            if apex_time is not None and t >= apex_time + post_apex_s - 1e-12:
                break
            continue

        j = int(np.argmax(fired.any(axis=0)))  # first grid interval with an event
        # keep the samples before it
        times.extend(grid_t[:j])
        columns.extend(xs[:, :j].T)
        phases.extend([phase] * j)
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
        margin = 0.5 * event_time_tol_s
        retained = 0  # +1: t_lo moved last, -1: t_hi moved last
        iterations = 0
        while t_hi - t_lo > event_time_tol_s:
            iterations += 1
            if g_lo > g_hi and iterations <= 40:
                t_new = t_hi - g_hi * (t_hi - t_lo) / (g_hi - g_lo)
            else:  # a guard flat at 0, or no progress: bisection finishes in <= 22 steps
                t_new = 0.5 * (t_lo + t_hi)
            t_new = min(max(t_new, t_lo + margin), t_hi - margin)
            p[0], p[1] = t_lo, t_new
            x_new = np.array(fns.single(x0=x_lo, p=p)["xf"]).ravel()
            g_new = float(guard_values(fns, x_new[:, None])[guard_index, 0] + tols[guard_index, 0])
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
            if float(model.com_height(robot, x)) - com_rest >= min_hop_height_m:
                apex_time, apex_state = t_event, x.copy()
                events.append(SimulationEvent(t_event, "apex", phase, phase))
            times.append(t_event)
            columns.append(x.copy())
            phases.append(phase)
            t = t_event
            if apex_time is not None and post_apex_s <= 0.0:
                break
            continue

        # Reset maps at the phase change.
        if name == "liftoff":
            floor = float(x[4])
            liftoff = t_event
        elif name == "foot_stopped":
            x[5] = 0.0
        elif name == "landing":
            if params.terrain.is_granular:
                am = params.terrain.added_mass
                assert am is not None
                m_g = float(model.added_mass(robot, am, -float(x[4])))
                x[5] = robot.foot_mass_kg * x[5] / (robot.foot_mass_kg + m_g)
            else:
                x[5] = 0.0
            if apex_time is not None:  # the jump is over
                times.append(t_event)
                columns.append(x.copy())
                phases.append(phase)
                events.append(SimulationEvent(t_event, name, phase, next_phase))
                break
        times.append(t_event)
        columns.append(x.copy())
        phases.append(next_phase)
        events.append(SimulationEvent(t_event, name, phase, next_phase))
        phase, t = next_phase, t_event
        # A foot that comes to rest (foot stopped, rigid landing) with the spring
        # already pulling it up harder than its weight takes off at once (DESIGN.md:
        # ddot = 0 and tension beyond m_f g); the liftoff guard only fires on a
        # crossing, so it is checked on entry. Otherwise the ground would hold the
        # foot down.
        if phase in model.FOOT_FIXED_PHASES and (
            float(model.ground_load(params, x)) + _FORCE_TOL_N < 0.0
        ):
            floor = float(x[4])
            liftoff = t
            events.append(SimulationEvent(t, "liftoff", phase, "flight"))
            phases[-1] = phase = "flight"
        if len(events) >= max_events:
            message = f"stopped after {max_events} phase changes (chattering contact?)"
            break

    time_arr = np.array(times)
    states = np.array(columns).T
    z_d, zdot_d, zddot_d = command.evaluate(time_arr)
    forces = np.zeros((3, len(time_arr)))
    for ph in set(phases):
        idx = np.array([i for i, q in enumerate(phases) if q == ph])
        fns = _phase_functions(params, ph, saturate_current, rtol, atol)
        cmd = np.vstack([z_d[idx], zdot_d[idx], zddot_d[idx]])
        forces[:, idx] = np.array(fns.forces.map(len(idx))(states[:, idx], cmd))

    left_ground = apex_time is not None
    hop = rod_peak = None
    if apex_state is not None and liftoff is not None:
        hop = float(apex_state[2] - rest[2])
        after = time_arr >= liftoff
        rod_peak = float(np.max(states[2, after]) - rest[2])
    if not message:
        if left_ground:
            message = f"jumped: hop height {hop * 1e3:.2f} mm"  # type: ignore[operator]
        elif liftoff is not None:
            message = "the foot left the ground but the robot did not jump"
        else:
            message = "the robot never left the ground"
    return SimulationResult(
        time_s=time_arr,
        states=states,
        phase=phases,
        z_d=z_d,
        zdot_d=zdot_d,
        motor_force_n=forces[0],
        spring_force_n=forces[1],
        ground_force_n=forces[2],
        events=events,
        left_ground=left_ground,
        liftoff_time_s=liftoff if left_ground else None,
        apex_time_s=apex_time,
        hop_height_m=hop,
        rod_peak_height_m=rod_peak,
        rest_state=[float(v) for v in rest],
        message=message,
        extra={"com_rest_m": com_rest, "rest_depth_m": -float(rest[4])},
    )

