"""The planner: NLP convergence, accuracy against the independent simulator, limits
between nodes, the paper's control group, and refusals.

The accuracy checks execute each plan's command (cubic Hermite through z_d,
zdot_d, what the drive interpolates) in the forward simulator, which
integrates the model to 1e-8 with an adaptive method: an independent
integration of the physics, not the NLP's trapezoidal rule.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from terrain_jump.errors import PlanningError
from terrain_jump.params import load_model_params
from terrain_jump.planning import continuation, nlp
from terrain_jump.planning.planner import plan_jump
from terrain_jump.resources import default_params_dir
from terrain_jump.simulation.simulator import simulate

PARAMS_DIR = default_params_dir()
# The paper's tested ranges (section V), 5 mm steps.
RIGID_TARGETS = [round(0.03 + 0.005 * k, 3) for k in range(15)]  # 30..100 mm
POPPY_TARGETS = [round(0.03 + 0.005 * k, 3) for k in range(13)]  # 30..90 mm
TARGETS = {"rigid": RIGID_TARGETS, "poppy_seeds": POPPY_TARGETS}
# Tests bound IPOPT's iterations, not its seconds: machines here differ several-fold
# in speed, so a wall-clock limit would make the verdict depend on load. The wall
# clock is only a guard against a hang.
WALL_GUARD_S = 600.0
MAX_ITER = 800  # per solve; the slowest cold start of these tests needs about 450


@pytest.fixture(scope="module")
def params():
    return {name: load_model_params(name, PARAMS_DIR) for name in TARGETS}


@pytest.fixture(scope="module")
def sweeps(params):
    """Each terrain's range planned by continuation (the sweep users run)."""
    return {
        name: continuation.sweep(params[name], TARGETS[name], time_limit_s=WALL_GUARD_S)
        for name in TARGETS
    }


@pytest.mark.slow
@pytest.mark.parametrize("terrain", ["rigid", "poppy_seeds"])
def test_cold_start_from_zeros_converges_for_every_target(params, terrain):
    problem = nlp.get_nlp(params[terrain])
    failures = []
    for target in TARGETS[terrain]:
        solution = problem.solve(target, time_limit_s=WALL_GUARD_S, max_iter=MAX_ITER)
        hop = solution.states[2, -1] - solution.states[2, 0]
        if not solution.success or abs(hop - target) > 1e-6:
            failures.append((target, solution.status, hop))
    assert not failures


@pytest.mark.slow
@pytest.mark.parametrize("terrain", ["rigid", "poppy_seeds"])
def test_every_plan_hits_its_target_in_the_simulator_within_1_percent(params, sweeps, terrain):
    misses = []
    for entry in sweeps[terrain]:
        assert entry.outcome.success, entry.outcome.message
        plan = entry.outcome.plan
        sim = simulate(params[terrain], plan.command(), saturate_current=False)
        assert sim.left_ground, f"{entry.target_m}: {sim.message}"
        error = (sim.hop_height_m - entry.target_m) / entry.target_m
        if abs(error) > 0.01:
            misses.append((entry.target_m, sim.hop_height_m))
    assert not misses


@pytest.mark.slow
@pytest.mark.parametrize("terrain", ["rigid", "poppy_seeds"])
def test_force_and_stroke_limits_hold_between_nodes(params, sweeps, terrain):
    """Check the executed (resampled) trajectory, not only the NLP's nodes: the
    simulator runs without the current limit so an excess would show."""
    limits = params[terrain].limits
    for entry in sweeps[terrain]:
        plan = entry.outcome.plan
        sim = simulate(params[terrain], plan.command(), saturate_current=False)
        during = sim.time_s <= plan.apex_time_s
        force = np.abs(sim.motor_force_n[during]).max()
        stroke = np.abs(sim.state("z_m") - sim.state("z_r"))[during].max()
        # 0.5 % allowance: the simulated trajectory differs from the plan by the
        # trapezoidal error, which the NLP's 1 % margin covers.
        assert force <= limits.max_motor_force_n * 1.005, (entry.target_m, force)
        assert stroke <= limits.max_actuator_stroke_m * 1.005, (entry.target_m, stroke)
        spring = (sim.state("z_r") - sim.state("z_f"))[during].min()
        assert spring >= limits.min_rod_foot_distance_m * 0.995, (entry.target_m, spring)


@pytest.mark.slow
@pytest.mark.parametrize("terrain", ["rigid", "poppy_seeds"])
def test_continuation_objective_grows_smoothly_with_height(sweeps, terrain):
    """Strategies morph smoothly: effort rises with height, with no jumps of a
    factor (a jump means continuation fell into another family)."""
    objectives = [e.outcome.plan.objective for e in sweeps[terrain]]
    assert all(b > a for a, b in zip(objectives, objectives[1:])), objectives
    ratios = [b / a for a, b in zip(objectives, objectives[1:])]
    assert max(ratios) < 1.5, ratios


@pytest.mark.slow
def test_sweep_keeps_the_lower_effort_family_on_poppy_seeds(params):
    """Continuation (both directions) is never clearly worse than a cold start."""
    entries = continuation.sweep(params["poppy_seeds"], POPPY_TARGETS[::2], compare_cold=True)
    for e in entries:
        assert e.outcome.success and e.cold is not None and e.cold.success
        assert e.outcome.plan.objective <= e.cold.plan.objective * 1.01, e.target_m


@pytest.mark.slow
@pytest.mark.parametrize("target, at_most", [(0.06, 0.75), (0.09, 0.75)])
def test_rigid_plans_fall_short_on_poppy_seeds(params, sweeps, target, at_most):
    """The paper's control group (section V): rigid-ground plans run on grains
    reach far less than asked (paper: 60 mm asked, 40 reached; 90 asked, 23)."""
    entry = next(e for e in sweeps["rigid"] if math.isclose(e.target_m, target))
    sim = simulate(params["poppy_seeds"], entry.outcome.plan.command())
    reached = sim.hop_height_m or 0.0
    assert reached < at_most * target, reached


def test_plan_carries_what_execution_and_analysis_need(params):
    outcome = plan_jump(params["rigid"], 0.05)
    assert outcome.success, outcome.message
    plan = outcome.plan
    plan.validate()
    n = len(plan.time)
    assert n == 2 * (nlp.DEFAULT_NODES_PER_PHASE - 1) + 1
    assert plan.phase_names == ["stance", "flight"]
    assert plan.phase_start_index == [0, nlp.DEFAULT_NODES_PER_PHASE - 1]
    assert plan.time[0] == 0.0 and plan.z_d[0] == 0.0 and plan.zdot_d[0] == 0.0
    assert plan.liftoff_time_s == plan.time[plan.phase_start_index[1]]
    # The nodes end at the apex; the command goes on after it to the landing and rest.
    assert plan.apex_time_s == plan.time[-1]
    assert plan.landing_time and plan.landing_time[0] > plan.apex_time_s
    assert plan.apex_time_s < plan.landing_touchdown_time_s < plan.rest_time_s
    assert plan.landing_time[-1] == plan.rest_time_s and plan.landing_z_d[-1] == 0.0
    assert abs(plan.predicted_apex_height_m - 0.05) <= 0.002 * 0.05
    assert abs(plan.z_r[-1] - plan.z_r[0] - 0.05) < 0.002  # the NLP's own apex
    assert plan.solver_status == "Solve_Succeeded" and plan.iterations > 0
    # in SI units: at most the tolerance times the largest row scale (10 N, force rows)
    assert plan.constraint_violation <= nlp.CONSTRAINT_VIOLATION_TOL * 10.0
    assert "spring_stiffness_n_per_m: 2730.0" in plan.parameters_yaml
    # The ground force at takeoff is 0 and the CoM velocity at the apex is 0.
    assert abs(plan.ground_force[plan.phase_start_index[1]]) < 1e-6
    r = params["rigid"].robot
    p = r.motor_mass_kg * plan.zdot_m[-1] + r.rod_mass_kg * plan.zdot_r[-1] + (
        r.foot_mass_kg * plan.zdot_f[-1])
    assert abs(p) < 1e-6


def test_warm_start_from_a_neighbour_converges_in_few_iterations(params):
    problem = nlp.get_nlp(params["rigid"])
    base = problem.solve(0.06)
    warm = problem.solve(0.065, guess=(base.primal, base.lam_x, base.lam_g))
    assert warm.success and warm.iterations < base.iterations


@pytest.mark.slow
@pytest.mark.parametrize("target", [0.12, 0.15])
def test_poppy_seed_targets_above_100_mm_plan_from_zeros(params, target):
    # The "uniform" scaling alone calls these infeasible; the fallback reaches them.
    outcome = plan_jump(params["poppy_seeds"], target, time_limit_s=WALL_GUARD_S,
                        max_iter=MAX_ITER)
    assert outcome.success, outcome.message
    assert abs(outcome.plan.predicted_apex_height_m - target) <= 0.01 * target


def test_a_failed_cold_start_is_retried_once_with_the_capped_scaling(params):
    problem = nlp.get_nlp(params["rigid"])
    solution = problem.solve(0.06, max_iter=3)
    assert not solution.success and solution.status == "Maximum_Iterations_Exceeded"
    assert solution.scaling_fallback and solution.iterations == 6
    base = problem.solve(0.06)
    warm = problem.solve(0.065, guess=(base.primal, base.lam_x, base.lam_g), max_iter=1)
    assert not warm.success and not warm.scaling_fallback and warm.iterations == 1


def test_acceleration_feedforward_is_modelled_as_the_simulator_executes_it(params):
    # With A_ff != 0 the NLP feeds zddot_d (mean slope of zdot_d at a node) to eq 6; the
    # simulator differentiates the Hermite command itself. If the NLP left A_ff out, the
    # target offset its verification needs would move by ~0.4 mm here; modelled, it
    # stays the trapezoid's own error, the same as without feed-forward.
    rigid = params["rigid"]
    drive = dataclasses.replace(rigid.drive, acceleration_feedforward_a_s2_per_m=0.05)
    with_aff = dataclasses.replace(rigid, drive=drive)
    outcome = plan_jump(with_aff, 0.07, time_limit_s=WALL_GUARD_S)
    without = plan_jump(rigid, 0.07, time_limit_s=WALL_GUARD_S)
    assert outcome.success and without.success, outcome.message
    sim = simulate(with_aff, outcome.plan.command())
    assert abs(sim.hop_height_m - 0.07) <= 0.01 * 0.07
    assert abs(outcome.hints.target_offset_m - without.hints.target_offset_m) < 1e-4


def test_unknown_scaling_is_refused(params):
    with pytest.raises(ValueError, match="unknown scaling 'equilibrated'"):
        nlp.get_nlp(params["rigid"]).solver(warm=False, max_iter=10, time_limit_s=1.0,
                                            scaling="equilibrated")


def test_target_outside_the_reachable_range_is_refused_without_solving(params):
    outcome = plan_jump(params["rigid"], 0.5, reachable=(0.005, 0.2))
    assert not outcome.success
    assert "outside the reachable range" in outcome.message
    assert "5.0 to 200.0 mm" in outcome.message
    assert outcome.solution is None and outcome.iterations == 0


def test_ipopt_time_limit_is_reported_as_such(params):
    outcome = plan_jump(params["poppy_seeds"], 0.06, time_limit_s=1e-3)
    assert not outcome.success
    assert "time limit" in outcome.message and "Maximum_WallTime_Exceeded" in outcome.message


@pytest.mark.parametrize(
    "target, match",
    [
        (float("nan"), "finite"),
        (float("inf"), "finite"),
        (0.0, "> 0"),
        (-0.05, "> 0"),
        (1e308, "at most 10 m"),
        ("0.05", "number"),
        (True, "number"),
    ],
)
def test_bad_targets_are_refused(params, target, match):
    with pytest.raises(PlanningError, match=match):
        plan_jump(params["rigid"], target)


@pytest.mark.parametrize("nodes", [0, 4, 202, 31.5])
def test_bad_node_counts_are_refused(params, nodes):
    with pytest.raises(PlanningError, match="nodes per phase"):
        plan_jump(params["rigid"], 0.05, nodes_per_phase=nodes)


@pytest.mark.parametrize("limit", [0.0, -1.0, float("nan")])
def test_bad_time_limits_are_refused(params, limit):
    with pytest.raises(PlanningError, match="time limit"):
        plan_jump(params["rigid"], 0.05, time_limit_s=limit)


# --- plans safe for the whole jump ------------------------------------------------------

# The events each schedule makes in the simulator, written out here from the schedules
# (one per phase change, then the apex): rigid stance -> flight; poppy seeds hold ->
# penetration (the grains yield) -> hold (the foot stops) -> flight.
SCHEDULED_EVENTS = {
    "rigid": ["liftoff", "apex"],
    "poppy_seeds": ["yield", "foot_stopped", "liftoff", "apex"],
}


def events_to_apex(sim):
    names = [e.name for e in sim.events]
    return names[: names.index("apex") + 1] if "apex" in names else names


@pytest.mark.slow
@pytest.mark.parametrize("terrain", ["rigid", "poppy_seeds"])
def test_simulated_events_equal_the_planned_phases(params, sweeps, terrain):
    """No lift-off, landing or stop between nodes: the executed contact changes are
    exactly the phase schedule's, for every plan of the sweep."""
    wrong = []
    for entry in sweeps[terrain]:
        plan = entry.outcome.plan
        assert plan.phase_names == list(params[terrain].terrain.phase_schedule)
        sim = simulate(params[terrain], plan.command(), saturate_current=False)
        if events_to_apex(sim) != SCHEDULED_EVENTS[terrain]:
            wrong.append((entry.target_m, events_to_apex(sim)))
    assert not wrong


def test_the_90_mm_rigid_plan_from_zeros_lifts_off_once(params):
    """The issue's case: from zeros this plan lifted off at 133 ms and landed at 140 ms,
    before its planned takeoff."""
    outcome = plan_jump(params["rigid"], 0.09, time_limit_s=WALL_GUARD_S)
    assert outcome.success, outcome.message
    plan = outcome.plan
    sim = simulate(params["rigid"], plan.command(), saturate_current=False)
    assert events_to_apex(sim) == ["liftoff", "apex"]
    # the one lift-off is the planned takeoff (to the collocation error)
    assert abs(sim.liftoff_time_s - plan.liftoff_time_s) < 0.01


def test_verification_fails_an_event_sequence_that_differs_from_the_schedule(params):
    from terrain_jump.planning import planner

    outcome = plan_jump(params["rigid"], 0.06, time_limit_s=WALL_GUARD_S)
    verification = planner.verify_solution(planner.VerifyInput(params["rigid"],
                                                                outcome.solution, 0.06))
    assert verification.events == ("liftoff", "apex") and verification.passed
    bounced = dataclasses.replace(verification,
                                  events=("liftoff", "landing", "liftoff", "apex"))
    assert not bounced.passed and bounced.unplanned_phase == 0  # in the stance
    aim = planner.correct_aim(planner.CorrectionInput(planner.Aim(0.06), bounced))
    assert aim.contact_scale == (planner.CONTACT_WIDENING,)


def _whole_jump_plans(params, sweeps):
    """Plans of both terrains at several heights, 150 mm on poppy seeds if it plans
    (continued from the sweep's top)."""
    plans = []
    for terrain, heights in (("rigid", (0.03, 0.06, 0.1)), ("poppy_seeds", (0.03, 0.06, 0.09))):
        for entry in sweeps[terrain]:
            if any(math.isclose(entry.target_m, h) for h in heights):
                plans.append((terrain, entry.outcome.plan))
    high = continuation.sweep(params["poppy_seeds"], [0.09, 0.11, 0.13, 0.15],
                              time_limit_s=WALL_GUARD_S)
    if high[-1].outcome.success:
        plans.append(("poppy_seeds", high[-1].outcome.plan))
    return plans


@pytest.mark.slow
def test_the_whole_jump_keeps_the_limits_through_landing_and_comes_to_rest(params, sweeps):
    """The executed whole command (no current limit, so an excess would show) stays
    within force, stroke and rod-foot limits through landing and settling, and ends at
    rest; the plan's landing figures are that run's."""
    for terrain, plan in _whole_jump_plans(params, sweeps):
        p = params[terrain]
        limits = p.limits
        sim = simulate(p, plan.command(), saturate_current=False, until="rest")
        what = (terrain, plan.target_apex_height_m)
        assert sim.settled, (what, sim.message)
        assert np.max(np.abs(sim.states[[1, 3, 5], -1])) < 1e-3, what  # at rest
        after = sim.time_s >= plan.apex_time_s
        assert sim.landing_time_s is not None and sim.landing_time_s > plan.apex_time_s
        assert np.abs(sim.motor_force_n).max() <= limits.max_motor_force_n, what
        stroke = np.abs(sim.state("z_m") - sim.state("z_r"))[after].max()
        assert stroke <= limits.max_actuator_stroke_m, (what, stroke)
        rod_foot = (sim.state("z_r") - sim.state("z_f")).min()
        assert rod_foot >= limits.min_rod_foot_distance_m, (what, rod_foot)
        motor, _ = sim.landing_peaks()
        assert plan.landing_peak_motor_force_n == pytest.approx(motor, rel=1e-3), what
        assert plan.rest_time_s == pytest.approx(sim.rest_time_s, abs=0.06), what


def test_a_plan_lands_on_rigid_ground_into_the_static_balance(params):
    """Derived by hand: at rest after landing on rigid ground the spring carries motor
    and rod, k_s (l0 - (z_r - z_f)) = (m_m + m_r) g, which is the rest state the jump
    started from (the drive's integrator carries the motor's weight, so the stroke is the
    held landing posture z_d = 0): rod back at its rest height, stroke 0."""
    p = params["rigid"]
    outcome = plan_jump(p, 0.06, time_limit_s=WALL_GUARD_S)
    assert outcome.success, outcome.message
    plan = outcome.plan
    r = p.robot
    g, k = r.gravity_m_per_s2, r.spring_stiffness_n_per_m
    # residual ringing allowed at rest (1 mm/s): amplitude 1e-3 / omega
    omega = math.sqrt(k / (r.motor_mass_kg + r.rod_mass_kg))
    ring = 1e-3 / omega
    assert plan.landing_z_d[-1] == 0.0
    assert abs(plan.settled_rod_height_m) <= ring
    assert abs(plan.settled_stroke_m) <= ring
    assert abs(plan.settled_foot_height_m) < 1e-8
    sim = simulate(p, plan.command(), saturate_current=False, until="rest")
    z_r, z_f = sim.states[2, -1], sim.states[4, -1]
    spring = k * (r.spring_rest_length_m - (z_r - z_f))
    assert spring == pytest.approx((r.motor_mass_kg + r.rod_mass_kg) * g, abs=k * ring)
