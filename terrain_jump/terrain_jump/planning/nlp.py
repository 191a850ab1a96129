"""The multi-phase direct collocation NLP of the paper's section III.

One NLP per parameter set, phase schedule and node count; the target hop
height is an NLP parameter, so one compiled solver serves every target.

Decision variables (all scaled to order one, see ``_STATE_SCALE``):

* the duration T_i of each phase (free, bounded);
* at every node: the state x = [z_m, zdot_m, z_r, zdot_r, z_f, zdot_f, e_int]
  as a deviation from the rest state, the command (z_d, zdot_d), and a copy
  of its phase's duration (chained by equalities, which keeps the
  KKT matrix banded: a single duration variable couples every defect).
  Neighbouring phases share their boundary node, so states and command are
  continuous through every phase change.

Constraints: trapezoidal defects (C1) of the state dynamics of
:func:`terrain_jump.model.phase_dynamics` (unsaturated eq 6: the plan must
keep |F_m| within the limit by itself) and of the command z_d' = zdot_d (so
zdot_d is piecewise linear and zddot_d piecewise constant, (zdot_d(b) -
zdot_d(a)) / h on each interval); the task limits of footnote 3 at every node and,
through the cubic Hermite interpolation of state and command, at every
interval's midpoint (limits must hold between nodes too); the
contact conditions of each phase (below); CoM apex at the end of flight
(m_m zdot_m + m_r zdot_r + m_f zdot_f = 0), an actuator at the apex that can be
braked to a stop inside the stroke (the jump goes on to a landing), and the
hop-height condition z_r(apex) - z_r(0) = target. Objective (eq 14): the
trapezoidal integral of the squared actuator velocity (zdot_m - zdot_r)^2, plus a
tiny penalty on the integral of the command's squared second derivative, which fixes the mode of
zdot_d that the trapezoidal rule otherwise leaves free to alternate.

Contact conditions per phase (the ``load`` is F_s + m_f g), at the nodes and, like
the limits, at every interval's midpoint (interior margins there too, but only the
sign next to a node pinned to the boundary), so that the executed trajectory makes
no contact change between nodes; a correcting re-solve may widen a phase's margins:

* ``stance`` (rigid): load >= margin at every node but the last; load = 0
  at the last (takeoff, paper section II-A).
* ``penetration``: the foot moves down (one-way terrain, no restoring
  motion), at least ``PENETRATION_MIN_SPEED_M_PER_S`` at interior nodes (a
  foot that stops is held, the next phase); at its first node the load is at
  least the static granular force (the grains yield), and its last node has
  ddot = 0 (the foot stops).
* ``hold``: the foot is still and the load stays between 0 and the static
  granular force at its depth, with margins at interior nodes; a hold
  before flight ends with load = 0 (takeoff needs ddot = 0 and tension).
* ``flight``: the foot stays above its takeoff height (no landing).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from terrain_jump import model
from terrain_jump.params import ModelParams
from terrain_jump.planning.request import DEFAULT_NODES_PER_PHASE

FloatArray = NDArray[np.float64]

# Bumped whenever the NLP's variables or constraints change meaning, so stored
# solutions of an older formulation are never used as warm starts.
FORMULATION_VERSION = "f6"
LOAD_MARGIN_N = 0.5  # keeps interior contact nodes off their boundaries (no grazing hops)
# Keeps a held foot's load below the grains' yield force at interior hold nodes (the
# values of these margins were chosen by measurement: bench/README.md, "NLP constants").
YIELD_MARGIN_N = 0.2
# The same margin in a hold after the thrust, smaller: with a larger one the optimiser
# stops the foot inside the penetration to push at the yield force (a degenerate corner).
YIELD_MARGIN_AFTER_THRUST_N = 0.05
# A penetrating foot moves down at least this fast at interior nodes [m/s]: a foot that
# stops is in the following hold, not in a penetration at rest.
PENETRATION_MIN_SPEED_M_PER_S = 0.01
LIMIT_MARGIN = 0.01  # plan within 99 % of the force and stroke limits
# [m/s^2] the deceleration the NLP assumes for stopping the actuator after the apex:
# half of what the landing command's first piece brakes at (planning.planner), as the
# drive follows the braking command with a lag.
APEX_STOP_ACCEL_M_PER_S2 = 60.0
# [s^4] weight of the integral of zddot_d^2: fixes the trapezoid's free mode of zdot_d,
# small enough not to change which optimum a cold start finds.
COMMAND_ACCEL_WEIGHT = 3e-8
# IPOPT's tolerance on the constraint violation, in each row's scale (see solver()).
CONSTRAINT_VIOLATION_TOL = 1e-4

# IPOPT's problem scaling (gradient-based, at the starting point), by name. "uniform":
# one factor for all equality rows and one for all inequality rows (fewest iterations
# from zeros, but it calls some reachable high targets infeasible); "capped": gradients
# only capped at 5 (robust). Cold starts use "uniform" and fall back to "capped" when it
# fails; warm starts use "capped". Measurements: bench/README.md, "NLP constants".
SCALINGS: dict[str, dict[str, Any]] = {
    "uniform": {"ipopt.nlp_scaling_constr_target_gradient": 5.0},
    "capped": {"ipopt.nlp_scaling_max_gradient": 5.0},
}
# IPOPT statuses after which a cold start is retried with the "capped" scaling.
_RETRY_STATUSES = {
    "Infeasible_Problem_Detected", "Maximum_Iterations_Exceeded", "Restoration_Failed",
    "Error_In_Step_Computation", "Not_Enough_Degrees_Of_Freedom",
}

# Physical size of one unit of each scaled variable.
_STATE_SCALE = np.array([0.01, 0.3, 0.01, 0.3, 0.01, 0.3, 0.002])
_COMMAND_SCALE = np.array([0.01, 0.3])
_N_COMMAND = len(_COMMAND_SCALE)
_DURATION_SCALE = 0.1
_N_NODE = model.N_STATES + _N_COMMAND + 1  # per node: state, command, and the duration of the
# phase of the interval starting here (copied per interval, so the KKT matrix stays banded)

# Bounds on a phase's duration [s].
MIN_PHASE_DURATION_S = 1e-3
MAX_PHASE_DURATION_S = 0.6
# Cold-start durations [s] (the paper's "non-zero time duration").
INITIAL_DURATION_S = {"stance": 0.15, "hold": 0.05, "penetration": 0.1, "flight": 0.12}


@dataclass
class NLPSolution:
    """The raw result of one IPOPT solve, unscaled to SI units."""

    success: bool
    status: str
    iterations: int
    solve_time_s: float
    objective: float
    constraint_violation: float
    durations_s: FloatArray
    time_s: FloatArray  # node times (shared boundary nodes appear once)
    states: FloatArray  # (7, n_nodes), absolute
    command: FloatArray  # (3, n_nodes): z_d, zdot_d, zddot_d (mean of the neighbouring intervals)
    motor_force_n: FloatArray
    ground_force_n: FloatArray
    node_phase: list[str]  # phase of each interval's left node (last node: last phase)
    phase_start_index: list[int]
    primal: FloatArray  # scaled decision vector (for warm starts)
    lam_x: FloatArray
    lam_g: FloatArray
    scaling_fallback: bool = False  # a cold start retried with the "capped" scaling


class JumpNLP:
    """The collocation NLP for one parameter set, schedule and node count."""

    def __init__(self, params: ModelParams, *, nodes_per_phase: int = DEFAULT_NODES_PER_PHASE):
        if nodes_per_phase < 3:
            raise ValueError(f"nodes_per_phase must be >= 3, got {nodes_per_phase}")
        self.params = params
        self.phases = params.terrain.phase_schedule
        self.n = nodes_per_phase
        self.n_phases = len(self.phases)
        self.n_nodes = self.n_phases * (self.n - 1) + 1
        self.rest = np.array(model.rest_state(params))
        self.phase_start = [i * (self.n - 1) for i in range(self.n_phases)]
        self._build()

    # --- layout ---------------------------------------------------------

    @property
    def n_vars(self) -> int:
        """Length of the decision vector."""
        return _N_NODE * self.n_nodes

    def _node_slice(self, j: int) -> slice:
        start = _N_NODE * j
        return slice(start, start + _N_NODE)

    def _duration_index(self, j: int) -> int:
        """Index of the duration copy held by node j (the phase of interval j..j+1)."""
        return self._node_slice(j).start + model.N_STATES + _N_COMMAND

    # --- construction ---------------------------------------------------

    def _build(self) -> None:
        p = self.params
        robot = p.robot
        g_acc = robot.gravity_m_per_s2
        lim = p.limits
        am = p.terrain.added_mass
        w = ca.SX.sym("w", self.n_vars)
        target = ca.SX.sym("target")  # [m] hop height

        xs, us = [], []
        for j in range(self.n_nodes):
            v = w[self._node_slice(j)]
            xs.append([self.rest[k] + _STATE_SCALE[k] * v[k] for k in range(model.N_STATES)])
            us.append([_COMMAND_SCALE[k] * v[model.N_STATES + k] for k in range(_N_COMMAND)])
        # zddot_d at the nodes, for the drive's acceleration feed-forward only: zdot_d is
        # piecewise linear, so a node takes the mean slope of its two intervals. Without
        # feed-forward the dynamics get 0 instead, which keeps each node's dynamics local.
        zdd_nodes = self._node_command_accel(w, us)
        uses_zdd = p.drive.acceleration_feedforward_a_s2_per_m != 0.0

        lbw = np.full(self.n_vars, -np.inf)
        ubw = np.full(self.n_vars, np.inf)
        for a in range(self.n_nodes - 1):
            lbw[self._duration_index(a)] = MIN_PHASE_DURATION_S / _DURATION_SCALE
            ubw[self._duration_index(a)] = MAX_PHASE_DURATION_S / _DURATION_SCALE
        lbw[self._duration_index(self.n_nodes - 1)] = 0.0  # unused slot of the last node
        ubw[self._duration_index(self.n_nodes - 1)] = 0.0

        g: list[Any] = []
        lbg: list[float] = []
        ubg: list[float] = []
        g_scale: list[float] = []

        force_rows: list[int] = []
        stroke_rows: list[int] = []
        # Midpoint contact rows and the margins inside their bounds (scaled units),
        # which a correcting re-solve widens (contact_scale of solve()).
        contact_rows: list[int] = []
        contact_lo_margin: list[float] = []
        contact_hi_margin: list[float] = []
        contact_phase: list[int] = []  # the phase of each contact row

        def add(expr: Any, lo: float, hi: float, scale: float = 1.0) -> None:
            g.append(expr / scale)
            lbg.append(lo / scale)
            ubg.append(hi / scale)
            g_scale.append(scale)

        def fix_var(j: int, k: int, value_si: float) -> None:
            idx = self._node_slice(j).start + k
            scale = _STATE_SCALE[k] if k < model.N_STATES else _COMMAND_SCALE[k - model.N_STATES]
            base = self.rest[k] if k < model.N_STATES else 0.0
            lbw[idx] = ubw[idx] = (value_si - base) / scale

        # Rest at t = 0, command at rest.
        for k in range(model.N_STATES):
            fix_var(0, k, float(self.rest[k]))
        fix_var(0, model.N_STATES + 0, 0.0)
        fix_var(0, model.N_STATES + 1, 0.0)

        # The task limits, less a small margin for the collocation error between the
        # plan and the executed trajectory.
        force_limit = lim.max_motor_force_n * (1.0 - LIMIT_MARGIN)
        stroke_limit = lim.max_actuator_stroke_m * (1.0 - LIMIT_MARGIN)
        objective: Any = 0
        dyn_cache: dict[tuple[int, str], tuple[Any, model.Forces]] = {}

        def dynamics(j: int, phase: str) -> tuple[Any, model.Forces]:
            key = (j, phase)
            if key not in dyn_cache:
                xdot, forces = model.phase_dynamics(
                    p, phase, xs[j], us[j][0], us[j][1], zdd_nodes[j] if uses_zdd else 0.0,
                    saturate=False
                )
                dyn_cache[key] = (xdot, forces)
            return dyn_cache[key]

        takeoff_node = self.phase_start[-1]

        def margin_row(i: int, expr: Any, lo: float, hi: float, lo_margin: float = 0.0,
                       hi_margin: float = 0.0, scale: float = 1.0) -> None:
            """A contact row of phase i whose margins (inside [lo, hi]) the planner may
            widen."""
            contact_phase.append(i)
            contact_lo_margin.append(lo_margin / scale)
            contact_hi_margin.append(hi_margin / scale)
            contact_rows.append(len(g))
            add(expr, lo + lo_margin, hi - hi_margin, scale)

        def contact_mid(i: int, phase: str, a: int, b: int, x_mid: list[Any]) -> None:
            """Contact conditions at the midpoint of interval a..b of phase i.

            Midpoints keep the interior nodes' margins, except where the interval
            touches a node pinned to that condition's boundary (takeoff, the rest
            state on the grains' yield force, a yield, a foot stopping): there only
            the condition's sign is kept.
            """
            j0, j1 = self.phase_start[i], self.phase_start[i] + self.n - 1
            load = model.ground_load(p, x_mid)
            if phase == "stance":
                margin = LOAD_MARGIN_N if b != j1 else 0.0
                margin_row(i, load, 0.0, math.inf, margin)
            elif phase == "hold":
                assert am is not None
                after_thrust = "penetration" in self.phases[:i]
                next_phase = self.phases[i + 1]
                low = 0.0 if (b == j1 and next_phase == "flight") else LOAD_MARGIN_N
                yield_pinned = (a == j0 and i == 0) or (b == j1 and next_phase == "penetration")
                yield_margin = (
                    0.0 if yield_pinned
                    else YIELD_MARGIN_AFTER_THRUST_N if after_thrust else YIELD_MARGIN_N
                )
                # The foot is still, so the depth is the node's.
                static = model.granular_static_force(robot, am, -xs[a][4])
                margin_row(i, load, 0.0, math.inf, low)
                margin_row(i, static - load, 0.0, math.inf, yield_margin)
            elif phase == "penetration":
                interior = a != j0 and b != j1
                speed = PENETRATION_MIN_SPEED_M_PER_S if interior else 0.0
                margin_row(i, x_mid[5], -math.inf, 0.0, 0.0, speed, _STATE_SCALE[5])
            elif phase == "flight":
                margin_row(i, x_mid[4] - xs[takeoff_node][4], 0.0, math.inf, 0.0, 0.0, 0.01)

        for i, phase in enumerate(self.phases):
            j0 = self.phase_start[i]
            nodes = range(j0, j0 + self.n)
            foot_fixed = phase in model.FOOT_FIXED_PHASES
            # In a first foot-fixed phase the foot is where it rests: pin z_f too
            # (IPOPT then drops those variables and their defects are skipped).
            foot_at_rest = foot_fixed and i == 0
            for j in nodes:
                if foot_fixed:
                    fix_var(j, 5, 0.0)
                if foot_at_rest:
                    fix_var(j, 4, float(self.rest[4]))
            for a in range(j0, j0 + self.n - 1):
                b = a + 1
                h = w[self._duration_index(a)] * (_DURATION_SCALE / (self.n - 1))
                if a > j0:  # one duration per phase, copied along its intervals
                    add(w[self._duration_index(a)] - w[self._duration_index(a - 1)], 0.0, 0.0)
                fa, _ = dynamics(a, phase)
                fb, _ = dynamics(b, phase)
                for k in range(model.N_STATES):
                    if (foot_fixed and k == 5) or (foot_at_rest and k == 4):
                        continue  # pinned by their bounds
                    add(xs[b][k] - xs[a][k] - 0.5 * h * (fa[k] + fb[k]), 0.0, 0.0,
                        _STATE_SCALE[k])
                # the command z_d' = zdot_d
                add(us[b][0] - us[a][0] - 0.5 * h * (us[a][1] + us[b][1]), 0.0, 0.0,
                    _COMMAND_SCALE[0])
                # Limits between nodes: at the interval midpoint, with the cubic Hermite
                # interpolation of state and command that the drive and plant follow.
                x_mid = [0.5 * (xs[a][k] + xs[b][k]) + h / 8.0 * (fa[k] - fb[k])
                         for k in range(model.N_STATES)]
                z_mid = 0.5 * (us[a][0] + us[b][0]) + h / 8.0 * (us[a][1] - us[b][1])
                zd_mid = 1.5 * (us[b][0] - us[a][0]) / h - 0.25 * (us[a][1] + us[b][1])
                zdd_mid = (us[b][1] - us[a][1]) / h
                _, mid_forces = model.phase_dynamics(
                    p, phase, x_mid, z_mid, zd_mid, zdd_mid, saturate=False
                )
                force_rows.append(len(g))
                add(mid_forces.motor, -force_limit, force_limit, 10.0)
                stroke_rows.append(len(g))
                add(x_mid[0] - x_mid[2], -stroke_limit, stroke_limit, 0.01)
                # The phase's contact conditions between nodes too: a trajectory that
                # meets them only at the nodes lifts off or lands between them.
                contact_mid(i, phase, a, b, x_mid)
                ra = xs[a][1] - xs[a][3]
                rb = xs[b][1] - xs[b][3]
                objective += 0.5 * h * (ra**2 + rb**2)
                objective += COMMAND_ACCEL_WEIGHT * (us[b][1] - us[a][1]) ** 2 / h

            for j in nodes:
                x = xs[j]
                _, forces = dynamics(j, phase)
                first, last = j == j0, j == j0 + self.n - 1
                # task limits (footnote 3)
                force_rows.append(len(g))
                add(forces.motor, -force_limit, force_limit, 10.0)
                stroke_rows.append(len(g))
                add(x[0] - x[2], -stroke_limit, stroke_limit, 0.01)
                add(x[2] - x[4], lim.min_rod_foot_distance_m, math.inf, 0.01)
                load = model.ground_load(p, x)
                if phase == "stance":
                    if last:
                        add(load, 0.0, 0.0, 1.0)
                    elif not first or i > 0:
                        margin_row(i, load, 0.0, math.inf, LOAD_MARGIN_N)
                elif phase == "hold":
                    assert am is not None
                    static = model.granular_static_force(robot, am, -x[4])
                    before_flight = self.phases[i + 1] == "flight"
                    after_thrust = "penetration" in self.phases[:i]
                    interior = not first and not last
                    low = LOAD_MARGIN_N if interior else 0.0
                    yield_margin = (
                        0.0 if not interior
                        else YIELD_MARGIN_AFTER_THRUST_N if after_thrust else YIELD_MARGIN_N
                    )
                    # Where a thrust stopped, the grains hold the foot with a margin too:
                    # a load left on the yield force there yields again at once.
                    stop_margin = (YIELD_MARGIN_AFTER_THRUST_N
                                   if first and i > 0 and self.phases[i - 1] == "penetration"
                                   else 0.0)
                    if last and before_flight:
                        add(load, 0.0, 0.0, 1.0)
                    elif foot_at_rest:  # the static force is a number: one two-sided row
                        static_n = float(model.granular_static_force(robot, am, -self.rest[4]))
                        margin_row(i, load, 0.0, static_n, low, yield_margin)
                    else:
                        margin_row(i, load, 0.0, math.inf, low)
                        margin_row(i, static - load, 0.0, math.inf,
                                   max(yield_margin, stop_margin))
                elif phase == "penetration":
                    assert am is not None
                    if not first and not last:  # ddot >= min speed, as a bound on zdot_f
                        k_zdot_f = self._node_slice(j).start + 5
                        ubw[k_zdot_f] = -PENETRATION_MIN_SPEED_M_PER_S / _STATE_SCALE[5]
                    if first:
                        static = model.granular_static_force(robot, am, -x[4])
                        add(load - static, 0.0, math.inf, 1.0)  # the grains yield
                    if last:
                        fix_var(j, 5, 0.0)  # the foot stops
                elif phase == "flight" and j > j0:
                    add(x[4] - xs[takeoff_node][4], 0.0, math.inf, 0.01)
                    add(model.com_velocity(robot, x), 0.0 if not last else -math.inf,
                        math.inf, 0.1)
        apex = xs[-1]
        add(model.com_velocity(robot, apex), 0.0, 0.0, 0.1)
        # The jump goes on after the apex: the actuator must be able to stop inside the
        # stroke, braked by the landing command: extension plus the signed stopping
        # distance r |r| / (2 a), a = APEX_STOP_ACCEL_M_PER_S2, within the stroke limit.
        rate = apex[1] - apex[3]
        stroke_rows.append(len(g))
        add(apex[0] - apex[2] + rate * ca.fabs(rate) / (2.0 * APEX_STOP_ACCEL_M_PER_S2),
            -stroke_limit, stroke_limit, 0.01)
        hop = apex[2] - xs[0][2]
        add(hop - target, 0.0, 0.0, 0.01)
        del g_acc

        self._w = w
        self._target = target
        self.lbw, self.ubw = lbw, ubw
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        self.g_scale = np.array(g_scale)
        self.force_rows = np.array(force_rows)
        self.stroke_rows = np.array(stroke_rows)
        self.contact_rows = np.array(contact_rows, dtype=int)
        self.contact_lo_margin = np.array(contact_lo_margin)
        self.contact_hi_margin = np.array(contact_hi_margin)
        self.contact_phase = np.array(contact_phase, dtype=int)
        nlp = {"x": w, "p": target, "f": objective, "g": ca.vertcat(*g)}
        self._nlp = nlp
        # Unscaled outputs at every node, for the plan.
        self._zdd_nodes = ca.Function("zdd_nodes", [w], [ca.vertcat(*zdd_nodes)])
        motor, ground = [], []
        for j in range(self.n_nodes):
            phase = self.phases[self._phase_of_node(j)]
            _, forces = dynamics(j, phase)
            motor.append(forces.motor)
            ground.append(forces.ground)
        self._outputs = ca.Function(
            "outputs", [w], [ca.vertcat(*motor), ca.vertcat(*ground), objective]
        )
        self._constraints = ca.Function("constraints", [w, target], [ca.vertcat(*g)])
        self._solvers: dict[tuple[Any, ...], ca.Function] = {}
        # One intermediate callback for all solvers of this NLP; solve() points it at
        # the caller's should_stop (solves of one NLP do not overlap: IPOPT is not shared).
        self._stop_check = _StopCheck(self.n_vars, len(self.lbg))

    def _node_command_accel(self, w: Any, us: list[list[Any]]) -> list[Any]:
        """zddot_d at every node: the mean slope of zdot_d over the node's intervals."""
        slopes = []
        for a in range(self.n_nodes - 1):
            h = w[self._duration_index(a)] * (_DURATION_SCALE / (self.n - 1))
            slopes.append((us[a + 1][1] - us[a][1]) / h)
        out = [slopes[0]]
        out += [0.5 * (slopes[j - 1] + slopes[j]) for j in range(1, self.n_nodes - 1)]
        out.append(slopes[-1])
        return out

    @property
    def structure(self) -> str:
        """What a stored solution must match to warm-start this NLP."""
        return (f"{FORMULATION_VERSION}-{'_'.join(self.phases)}-n{self.n}-"
                f"v{self.n_vars}-g{len(self.lbg)}")

    def accepts(self, guess: tuple[FloatArray, FloatArray, FloatArray]) -> bool:
        """True when ``guess`` (primal, lam_x, lam_g) has this NLP's shapes."""
        primal, lam_x, lam_g = (np.asarray(v).ravel() for v in guess)
        return len(primal) == self.n_vars and len(lam_x) == self.n_vars and (
            len(lam_g) == len(self.lbg))

    def _phase_of_node(self, j: int) -> int:
        """Phase owning node j (a boundary node belongs to the later phase)."""
        return min(j // (self.n - 1), self.n_phases - 1)

    # --- solving --------------------------------------------------------

    def solver(
        self, *, warm: bool, max_iter: int, time_limit_s: float, scaling: str | None = None
    ) -> ca.Function:
        """An IPOPT solver for this NLP (built once per option set).

        ``scaling`` (see SCALINGS) defaults to "uniform" for cold starts and
        "capped" for warm starts.
        """
        if scaling is None:
            scaling = "capped" if warm else "uniform"
        if scaling not in SCALINGS:
            raise ValueError(f"unknown scaling {scaling!r}; known: {', '.join(SCALINGS)}")
        key = (warm, max_iter, round(time_limit_s, 6), scaling)
        if key not in self._solvers:
            opts: dict[str, Any] = {
                "ipopt.print_level": 0,
                "ipopt.sb": "yes",
                "print_time": False,
                "ipopt.max_iter": max_iter,
                "ipopt.max_wall_time": time_limit_s,
                # In the rows' own scales (add() in _build): 1e-4 is 1 um on positions,
                # 1 mN on forces, far below the trapezoid's error that verification fixes.
                "ipopt.tol": 1e-5,
                "ipopt.acceptable_tol": 1e-4,
                "ipopt.constr_viol_tol": CONSTRAINT_VIOLATION_TOL,
                "ipopt.mu_strategy": "adaptive",
                "ipopt.linear_solver": "mumps",
                # No MUMPS permutation and scaling of the KKT matrix: IPOPT's scaling
                # already balances it, and MUMPS's search cost time on every call.
                "ipopt.mumps_permuting_scaling": 0,
                "ipopt.mumps_scaling": 0,
                # The affine corrector without second-order corrections: fewer
                # iterations from zeros and lower-effort optima (bench/README.md).
                "ipopt.corrector_type": "affine",
                "ipopt.max_soc": 0,
                "iteration_callback": self._stop_check,
            }
            opts.update(SCALINGS[scaling])
            if warm:
                opts.update(
                    {
                        # Start at the neighbour's solution almost exactly: its
                        # multipliers are good.
                        "ipopt.warm_start_init_point": "yes",
                        "ipopt.warm_start_bound_push": 1e-9,
                        "ipopt.warm_start_mult_bound_push": 1e-9,
                        "ipopt.warm_start_slack_bound_push": 1e-9,
                        # A fixed small barrier from the start (monotone): the same
                        # iterations as the adaptive strategy from a neighbour, without
                        # its quality-function search, which costs extra linear solves in
                        # every iteration (-17 % time; bench/README.md).
                        "ipopt.mu_strategy": "monotone",
                        "ipopt.mu_init": 1e-6,
                    }
                )
            self._solvers[key] = ca.nlpsol("jump", "ipopt", self._nlp, opts)
        return self._solvers[key]

    def _scaled_bounds(self, bounds: FloatArray, limit_scale: tuple[float, float],
                       contact_scale: tuple[float, ...] = (), *, upper: bool) -> FloatArray:
        force_scale, stroke_scale = limit_scale
        widen = any(f != 1.0 for f in contact_scale)
        if force_scale == 1.0 and stroke_scale == 1.0 and not widen:
            return bounds
        out = bounds.copy()
        out[self.force_rows] *= force_scale
        out[self.stroke_rows] *= stroke_scale
        if widen:  # widen each contact margin by its phase's factor
            factors = np.ones(self.n_phases)
            factors[: len(contact_scale)] = contact_scale[: self.n_phases]
            margin = self.contact_hi_margin if upper else self.contact_lo_margin
            sign = -1.0 if upper else 1.0
            out[self.contact_rows] += sign * (factors[self.contact_phase] - 1.0) * margin
        return out

    def zero_guess(self) -> FloatArray:
        """The paper's cold start: every state and command at zero (here: at rest), with
        non-zero phase durations."""
        w0 = np.zeros(self.n_vars)
        for a in range(self.n_nodes - 1):
            w0[self._duration_index(a)] = (
                INITIAL_DURATION_S[self.phases[self._phase_of_node(a)]] / _DURATION_SCALE
            )
        return w0

    def solve(
        self,
        target_height_m: float,
        *,
        guess: tuple[FloatArray, FloatArray, FloatArray] | None = None,
        max_iter: int = 1000,
        time_limit_s: float = 5.0,
        limit_scale: tuple[float, float] = (1.0, 1.0),
        contact_scale: tuple[float, ...] = (),
        should_stop: Callable[[], bool] | None = None,
    ) -> NLPSolution:
        """Solve for one hop height; ``guess`` = (primal, lam_x, lam_g) warm-starts IPOPT.

        ``limit_scale`` = (force, stroke) factors (<= 1) tightening the force and
        stroke limits of this solve (the planner's correction when the executed
        trajectory overshoots a limit between nodes). ``contact_scale`` = one factor
        (>= 1) per phase (missing ones: 1) widening the margins of that phase's contact
        conditions (the correction when the executed trajectory makes a contact change
        in it that the schedule does not have). ``should_stop`` is asked at every IPOPT
        iteration; True ends the solve with status ``User_Requested_Stop``.
        """
        self._stop_check.should_stop = should_stop
        try:
            return self._solve(target_height_m, guess, max_iter, time_limit_s, limit_scale,
                               contact_scale)
        finally:
            self._stop_check.should_stop = None

    def _solve(
        self,
        target_height_m: float,
        guess: tuple[FloatArray, FloatArray, FloatArray] | None,
        max_iter: int,
        time_limit_s: float,
        limit_scale: tuple[float, float],
        contact_scale: tuple[float, ...],
    ) -> NLPSolution:
        if guess is not None and not self.accepts(guess):
            guess = None  # a solution of another formulation: start cold instead
        warm = guess is not None
        args: dict[str, Any] = {
            "p": target_height_m,
            "lbx": self.lbw,
            "ubx": self.ubw,
            "lbg": self._scaled_bounds(self.lbg, limit_scale, contact_scale, upper=False),
            "ubg": self._scaled_bounds(self.ubg, limit_scale, contact_scale, upper=True),
        }
        if guess is None:
            args["x0"] = self.zero_guess()
        else:
            args["x0"], args["lam_x0"], args["lam_g0"] = guess
        # IPOPT time only (building a solver on first use is not part of a solve).
        solver = self.solver(warm=warm, max_iter=max_iter, time_limit_s=time_limit_s)
        t0 = time.perf_counter()
        result = solver(**args)
        wall = time.perf_counter() - t0
        stats = dict(solver.stats())
        if not warm and stats.get("return_status") in _RETRY_STATUSES:
            # The "uniform" scaling sometimes misjudges a reachable target (SCALINGS):
            # try once more with the robust one (the time limit applies to each solve).
            first_iterations = int(stats.get("iter_count", 0))
            solver = self.solver(warm=False, max_iter=max_iter, time_limit_s=time_limit_s,
                                 scaling="capped")
            t0 = time.perf_counter()
            result = solver(**args)
            wall += time.perf_counter() - t0
            stats = dict(solver.stats())
            stats["iter_count"] = first_iterations + int(stats.get("iter_count", 0))
            stats["fallback"] = True
        return self._unpack(result, stats, target_height_m, wall)

    def _unpack(
        self, result: dict[str, Any], stats: dict[str, Any], target: float, wall_s: float
    ) -> NLPSolution:
        w = np.array(result["x"]).ravel()
        durations = np.array([w[self._duration_index(j)] for j in self.phase_start]) * (
            _DURATION_SCALE
        )
        nodes = np.array([w[self._node_slice(j)][: _N_NODE - 1] for j in range(self.n_nodes)]).T
        states = self.rest[:, None] + _STATE_SCALE[:, None] * nodes[: model.N_STATES]
        command = np.vstack([
            _COMMAND_SCALE[:, None] * nodes[model.N_STATES :],
            np.array(self._zdd_nodes(w)).reshape(1, -1),
        ])
        times = [0.0]
        for i in range(self.n_phases):
            step = durations[i] / (self.n - 1)
            times.extend(times[-1] + step * np.arange(1, self.n))
        motor, ground, objective = self._outputs(w)
        g = np.array(self._constraints(w, target)).ravel()
        # In the constraints' own SI units (bounds IPOPT keeps, relaxed by <= 1e-8).
        violation = np.maximum(np.maximum(self.lbg - g, g - self.ubg), 0.0) * self.g_scale
        status = str(stats.get("return_status", "unknown"))
        node_phase = [self.phases[self._phase_of_node(j)] for j in range(self.n_nodes)]
        return NLPSolution(
            success=bool(stats.get("success", False)),
            status=status,
            iterations=int(stats.get("iter_count", 0)),
            solve_time_s=wall_s,
            objective=float(objective),
            constraint_violation=float(violation.max(initial=0.0)),
            durations_s=durations,
            time_s=np.array(times),
            states=states,
            command=command,
            motor_force_n=np.array(motor).ravel(),
            ground_force_n=np.array(ground).ravel(),
            node_phase=node_phase,
            phase_start_index=list(self.phase_start),
            primal=w,
            lam_x=np.array(result["lam_x"]).ravel(),
            lam_g=np.array(result["lam_g"]).ravel(),
            scaling_fallback=bool(stats.get("fallback", False)),
        )


class _StopCheck(ca.Callback):
    """IPOPT's intermediate callback: ends a solve (User_Requested_Stop) once the
    ``should_stop`` of the current :meth:`JumpNLP.solve` says so (a node shutting down)."""

    def __init__(self, n_x: int, n_g: int) -> None:
        ca.Callback.__init__(self)
        self._dims = {"x": n_x, "lam_x": n_x, "g": n_g, "lam_g": n_g, "f": 1, "lam_p": 1}
        self.should_stop: Callable[[], bool] | None = None
        self.construct("jump_stop_check", {})

    def get_n_in(self) -> int:
        return int(ca.nlpsol_n_out())

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return str(ca.nlpsol_out(i))

    def get_name_out(self, i: int) -> str:
        return "stop"

    def get_sparsity_in(self, i: int) -> Any:
        return ca.Sparsity.dense(self._dims.get(ca.nlpsol_out(i), 0), 1)

    def eval(self, arg: Any) -> list[int]:
        check = self.should_stop
        return [1 if check is not None and check() else 0]


@lru_cache(maxsize=16)
def get_nlp(params: ModelParams, nodes_per_phase: int = DEFAULT_NODES_PER_PHASE) -> JumpNLP:
    """The (cached) NLP of a parameter set and node count."""
    return JumpNLP(params, nodes_per_phase=nodes_per_phase)
