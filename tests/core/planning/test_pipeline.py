"""The planning pipeline stage by stage (initial guess, solve, verify, correct,
package), the status of each way a plan can end, and of each kind of response the
planning service gives.

Verification is checked against the forward simulator run apart at its default,
100 times tighter tolerance, and against the offset deliberately put into the NLP's
target; correction is checked by re-solving and simulating again.
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest

from terrain_jump.params import load_model_params
from terrain_jump.planning import nlp
from terrain_jump.planning.outcome import NO_HINTS, PlanStatus, WarmHints
from terrain_jump.planning.planner import (
    LIMIT_BACKOFF,
    MAX_CORRECTIONS,
    VERIFY_TOLERANCE,
    Aim,
    CorrectionInput,
    GuessInput,
    Neighbour,
    PackageInput,
    SolveInput,
    VerifyInput,
    correct_aim,
    initial_guess,
    package_plan,
    plan_jump,
    solve_nlp,
    verify_solution,
)
from terrain_jump.planning.request import PlanRequest, RequestError
from terrain_jump.planning.service import PlanningService
from terrain_jump.resources import default_params_dir
from terrain_jump.simulation.simulator import simulate

PARAMS_DIR = default_params_dir()
TARGET_M = 0.05
OFFSET_M = 0.003  # put into the NLP's target on purpose: the hop must miss by about this


@pytest.fixture(scope="module")
def rigid():
    return load_model_params("rigid", PARAMS_DIR)


@pytest.fixture(scope="module")
def problem(rigid):
    return nlp.get_nlp(rigid)


@pytest.fixture(scope="module")
def on_target(problem):
    """A cold solve aimed at the target itself."""
    return solve_nlp(SolveInput(problem, Aim(TARGET_M)))


@pytest.fixture(scope="module")
def offset(problem):
    """A cold solve aimed OFFSET_M above the target."""
    return solve_nlp(SolveInput(problem, Aim(TARGET_M + OFFSET_M)))


def guess_of(solution):
    return (solution.primal, solution.lam_x, solution.lam_g)


# --- initial guess -------------------------------------------------------------------


def test_without_a_neighbour_the_solve_starts_from_zeros(problem):
    start = initial_guess(GuessInput(problem))
    assert not start.warm and start.guess is None and start.source == ""
    assert start.hints == NO_HINTS and not start.dropped


def test_a_neighbour_of_the_same_nlp_is_kept_with_its_offset(problem, on_target):
    neighbour = Neighbour(guess_of(on_target.solution), "cache:rigid:50.0mm",
                          WarmHints(target_offset_m=-0.0013))
    start = initial_guess(GuessInput(problem, neighbour))
    assert start.warm and start.guess is neighbour.guess
    assert start.source == "cache:rigid:50.0mm" and start.hints.target_offset_m == -0.0013


def test_a_neighbour_of_another_node_count_is_dropped(rigid, problem):
    other = solve_nlp(SolveInput(nlp.get_nlp(rigid, 11), Aim(TARGET_M))).solution
    assert len(other.primal) != problem.n_vars
    start = initial_guess(GuessInput(problem, Neighbour(guess_of(other), "plan-11",
                                                        WarmHints(target_offset_m=-0.002))))
    assert start.dropped and not start.warm and start.guess is None
    # its offset belongs to its own collocation error: dropped with it
    assert start.source == "" and start.hints == NO_HINTS


# --- solve ---------------------------------------------------------------------------


def test_a_converged_solve_meets_the_nlp_hop_condition(on_target, offset):
    for solved, aim in ((on_target, TARGET_M), (offset, TARGET_M + OFFSET_M)):
        assert solved.converged and solved.failure is None and solved.reason == ""
        states = solved.solution.states
        assert abs(states[2, -1] - states[2, 0] - aim) < 1e-6  # z_r(apex) - z_r(0)


def test_a_solve_out_of_time_is_time_limit(rigid):
    solved = solve_nlp(SolveInput(nlp.get_nlp(load_model_params("poppy_seeds", PARAMS_DIR)),
                                  Aim(0.06), time_limit_s=1e-3))
    assert solved.failure is PlanStatus.TIME_LIMIT and not solved.converged
    assert solved.reason == ("IPOPT hit the time limit of 0.001 s "
                             "(Maximum_WallTime_Exceeded)")


def test_a_solve_out_of_iterations_is_solver_failed(problem):
    solved = solve_nlp(SolveInput(problem, Aim(0.06), max_iter=3))
    assert solved.failure is PlanStatus.SOLVER_FAILED
    assert solved.reason == "IPOPT hit its iteration limit of 3 (Maximum_Iterations_Exceeded)"
    assert solved.solution.iterations == 6  # 3, then 3 more with the fallback scaling


# --- verify --------------------------------------------------------------------------


def test_verify_reports_the_miss_of_a_deliberately_offset_target(rigid, on_target, offset):
    exact = verify_solution(VerifyInput(rigid, on_target.solution, TARGET_M))
    shifted = verify_solution(VerifyInput(rigid, offset.solution, TARGET_M))
    # Aimed at the target, the hop misses by the trapezoidal rule's error (1-3 %).
    assert 0.005 * TARGET_M < abs(exact.miss_m) < 0.04 * TARGET_M
    # Aimed 3 mm higher, it misses by 3 mm more (up to that error's change over 3 mm).
    assert abs(shifted.miss_m - exact.miss_m - OFFSET_M) < 0.15 * OFFSET_M
    assert not shifted.passed and shifted.within_limits
    assert shifted.miss_m == shifted.hop_height_m - TARGET_M
    # The hop and peaks it reports are the simulator's, at a 1000 times finer tolerance:
    # the verification's rtol 1e-5 puts its hop within ~1.5 um (its check is 0.2 %, here
    # 108 um).
    solution = offset.solution
    command = package_plan(PackageInput(rigid, solution, TARGET_M)).command()
    fine = simulate(rigid, command, saturate_current=False)
    assert abs(shifted.hop_height_m - fine.hop_height_m) < 3e-6
    during = fine.time_s <= solution.time_s[-1]
    peak_force = np.abs(fine.motor_force_n[during]).max()
    assert abs(shifted.force_excess - peak_force / rigid.limits.max_motor_force_n) < 1e-3


# --- correct -------------------------------------------------------------------------


def test_correct_moves_the_target_by_exactly_the_miss_and_the_re_solve_hits(
    rigid, problem, offset
):
    aim = Aim(TARGET_M + OFFSET_M)
    verification = verify_solution(VerifyInput(rigid, offset.solution, TARGET_M))
    corrected = correct_aim(CorrectionInput(aim, verification))
    assert corrected.nlp_target_m == aim.nlp_target_m - verification.miss_m
    assert corrected.limit_scale == (1.0, 1.0)  # no limit was overshot
    again = solve_nlp(SolveInput(problem, corrected, guess_of(offset.solution)))
    assert again.converged
    after = verify_solution(VerifyInput(rigid, again.solution, TARGET_M))
    assert after.passed and abs(after.miss_m) <= VERIFY_TOLERANCE * TARGET_M


def test_correct_tightens_each_overshot_limit_by_its_overshoot(rigid, offset):
    verification = verify_solution(VerifyInput(rigid, offset.solution, TARGET_M))
    over_force = dataclasses.replace(verification, force_excess=1.1)
    corrected = correct_aim(CorrectionInput(Aim(0.05, (0.9, 0.8)), over_force))
    assert corrected.limit_scale == (0.9 / 1.1 * LIMIT_BACKOFF, 0.8)
    over_both = dataclasses.replace(verification, force_excess=1.05, stroke_excess=1.2)
    corrected = correct_aim(CorrectionInput(Aim(0.05), over_both))
    assert corrected.limit_scale == (1.0 / 1.05 * LIMIT_BACKOFF, 1.0 / 1.2 * LIMIT_BACKOFF)


# --- package -------------------------------------------------------------------------


def test_package_predicts_the_simulated_hop_and_carries_the_command(rigid, offset):
    solution = offset.solution
    verification = verify_solution(VerifyInput(rigid, solution, TARGET_M))
    plan = package_plan(PackageInput(rigid, solution, TARGET_M, verification,
                                     solve_time_s=0.25, iterations=42,
                                     warm_start_from="cache:rigid:50.0mm"))
    plan.validate()
    assert plan.target_apex_height_m == TARGET_M
    assert plan.predicted_apex_height_m == verification.hop_height_m
    assert plan.iterations == 42 and plan.solve_time_s == 0.25
    assert plan.warm_start_from == "cache:rigid:50.0mm" and plan.terrain == "rigid"
    # Unverified, the prediction is the NLP's own hop (what it was aimed at).
    unverified = package_plan(PackageInput(rigid, solution, TARGET_M))
    assert abs(unverified.predicted_apex_height_m - (TARGET_M + OFFSET_M)) < 1e-6
    # The plan's command passes through its samples, with their slopes.
    z, zdot, _ = plan.command().evaluate(plan.time)
    np.testing.assert_allclose(z, plan.z_d, atol=1e-15)
    np.testing.assert_allclose(zdot, plan.zdot_d, atol=1e-12)


# --- plan_jump: the status of each way a plan ends -------------------------------------


def test_a_verified_plan_is_planned(rigid):
    outcome = plan_jump(rigid, TARGET_M)
    assert outcome.status is PlanStatus.PLANNED and outcome.success
    assert outcome.message.startswith("planned 50.0 mm on rigid: predicted ")


def test_plan_jump_statuses_of_the_time_and_iteration_limits(rigid):
    poppy = load_model_params("poppy_seeds", PARAMS_DIR)
    timed_out = plan_jump(poppy, 0.06, time_limit_s=1e-3)
    assert timed_out.status is PlanStatus.TIME_LIMIT and not timed_out.success
    out_of_iterations = plan_jump(rigid, 0.06, max_iter=3)
    assert out_of_iterations.status is PlanStatus.SOLVER_FAILED
    assert out_of_iterations.message == (
        "no plan for 60.0 mm on rigid: IPOPT hit its iteration limit of 3 "
        "(Maximum_Iterations_Exceeded)")
    assert out_of_iterations.plan is None and out_of_iterations.iterations == 6


def test_an_unreachable_target_is_refused_out_of_range(rigid):
    outcome = plan_jump(rigid, 0.5, reachable=(0.005, 0.2))
    assert outcome.status is PlanStatus.OUT_OF_RANGE and outcome.status.refused
    assert outcome.solution is None and outcome.iterations == 0


def test_a_plan_that_misses_after_every_correction_fails_verification(rigid):
    # 5 nodes per phase: the trapezoid's error changes too fast with the target for
    # the corrections to converge to 0.2 % of the hop.
    outcome = plan_jump(rigid, 0.06, nodes_per_phase=5)
    assert outcome.status is PlanStatus.VERIFICATION_FAILED and outcome.plan is None
    assert outcome.corrections == MAX_CORRECTIONS
    hop = outcome.simulation.hop_height_m
    assert abs(hop - 0.06) > VERIFY_TOLERANCE * 0.06
    assert (f"reaches {hop * 1e3:.2f} mm in simulation after {MAX_CORRECTIONS} corrections"
            in outcome.message)


def test_a_bad_argument_is_a_request_error_naming_it(rigid):
    with pytest.raises(RequestError) as info:
        plan_jump(rigid, 0.05, nodes_per_phase=4)
    assert info.value.field == "nodes per phase" and info.value.status is PlanStatus.BAD_REQUEST


# --- the service: the status of every kind of response ---------------------------------


@pytest.fixture
def service(tmp_path: Path) -> PlanningService:
    params_dir = tmp_path / "params"
    shutil.copytree(PARAMS_DIR, params_dir)
    # A profile that is listed but cannot be loaded: the service's fault, not the client's.
    (params_dir / "terrains" / "broken.yaml").write_text(
        "terrain:\n  name: broken\n  model: quicksand\n  phase_schedule: [stance, flight]\n")
    return PlanningService(params_dir=params_dir, default_terrain="rigid",
                           cache_dir=tmp_path / "cache")


def test_every_kind_of_response_has_its_status(service):
    service.cache_for("rigid", 31).store_reachable(0.005, 0.2)
    cases = [
        (PlanRequest(0.05), PlanStatus.PLANNED, "planned 50.0 mm on rigid"),
        (PlanRequest(float("nan")), PlanStatus.BAD_REQUEST, "target_apex_height must be"),
        (PlanRequest(0.05, nodes_per_phase=3), PlanStatus.BAD_REQUEST, "nodes_per_phase"),
        (PlanRequest(0.05, time_limit_s=-1.0), PlanStatus.BAD_REQUEST, "time_limit"),
        (PlanRequest(0.05, "sand"), PlanStatus.UNKNOWN_TERRAIN, "unknown terrain 'sand'"),
        (PlanRequest(0.3), PlanStatus.OUT_OF_RANGE, "outside the reachable range on rigid"),
        (PlanRequest(0.06, "poppy_seeds", time_limit_s=1e-3), PlanStatus.TIME_LIMIT,
         "no plan for 60.0 mm on poppy_seeds: IPOPT hit the time limit of 0.001 s"),
        # Above the range known at 31 nodes: refused at 5 too, saying whose range it is.
        (PlanRequest(0.5, "rigid", 5), PlanStatus.OUT_OF_RANGE,
         "that is the range at 31 nodes per phase, the one at 5 is not known yet"),
        (PlanRequest(0.5, "poppy_seeds", 5), PlanStatus.SOLVER_FAILED,
         "no plan for 500.0 mm on poppy_seeds: IPOPT hit its iteration limit of 60"),
        (PlanRequest(0.06, "rigid", 5), PlanStatus.VERIFICATION_FAILED,
         "the plan for 60.0 mm on rigid reaches"),
        (PlanRequest(0.05, "broken"), PlanStatus.INTERNAL_ERROR, "broken.yaml"),
    ]
    seen = set()
    for request, status, words in cases:
        response = service.plan(request)
        assert response.status is status, (request, response.message)
        assert words in response.message, (request, response.message)
        assert response.success == (status is PlanStatus.PLANNED)
        assert (response.plan is not None) == response.success
        # Only a failure that the target itself may cause names the unknown range
        # (the 5-node cache has none; the 31-node one was given one above).
        hinted = "terrain-jump reach --terrain" in response.message
        assert hinted == (request.nodes_per_phase == 5), response.message
        seen.add(response.status)
    # Every status but BUSY, which only a node answering for a busy service gives.
    assert seen == set(PlanStatus) - {PlanStatus.BUSY}


def test_the_landing_screens_a_neighbours_candidate_first(rigid):
    """At 30 mm on rigid ground the table's first candidates bounce or break a limit: the
    plan takes a later one and says which. Screened first, that one is taken at once, the
    same landing; a candidate that is no index of the table changes nothing."""
    from terrain_jump.planning.planner import LANDING_CANDIDATES, LandingInput, plan_landing

    outcome = plan_jump(rigid, 0.03)
    assert outcome.success, outcome.message
    chosen = outcome.hints.landing_candidate
    assert 0 < chosen < len(LANDING_CANDIDATES)
    plain = plan_landing(LandingInput(rigid, outcome.solution))
    first = plan_landing(LandingInput(rigid, outcome.solution, first_candidate=chosen))
    ignored = plan_landing(LandingInput(rigid, outcome.solution, first_candidate=99))
    assert plain.candidate == first.candidate == ignored.candidate == chosen
    assert first.passed and first.landings == 1
    assert first.z_d == plain.z_d and first.time_s == plain.time_s
    assert first.simulation.rest_time_s == pytest.approx(plain.simulation.rest_time_s,
                                                         abs=1e-9)
    # and a request warm from this plan's solution hands the candidate on
    s = outcome.solution
    again = plan_jump(rigid, 0.031, guess=(s.primal, s.lam_x, s.lam_g),
                      hints=outcome.hints)
    assert again.success and again.hints.landing_candidate == chosen


def _full_screen_choice(params, solution, candidates):
    """The landing rule with every candidate screened in full (written here apart from
    plan_landing, which stops a screen at its first bounce): the first candidate, in the
    table's order, that lands once within the limits, else the one within the limits with
    the fewest landings and then the lowest peak force."""
    from terrain_jump.planning import planner as pl
    from terrain_jump.simulation.simulator import MAX_REST_WAIT_S, simulate

    prefix = verify_solution(VerifyInput(params, solution, 0.0)).prefix
    apex = float(solution.time_s[-1])
    brake = pl._brake(solution)
    t_pre = max(pl._pre_landing_time(params, solution), (brake[0] or [apex])[0] + 1e-3)
    best = None
    for index, candidate in enumerate(candidates):
        probe = pl._whole_command(solution, pl._landing_samples(t_pre, None, candidate, brake))
        touchdown = prefix.first_landing_s(probe, within_s=pl.LANDING_PROBE_S)
        command = pl._whole_command(solution,
                                    pl._landing_samples(t_pre, touchdown, candidate, brake))
        screen = simulate(params, command, prefix=prefix, until="rest",
                          max_rest_wait_s=pl.LANDING_SCREEN_S,
                          closed_form_wait_s=MAX_REST_WAIT_S)
        after = screen.time_s >= apex
        lim = params.limits
        landings = sum(1 for e in screen.events if e.name == "landing" and e.time_s > apex)
        force = np.abs(screen.motor_force_n[after]).max() / lim.max_motor_force_n
        stroke = (np.abs(screen.state("z_m") - screen.state("z_r"))[after].max()
                  / lim.max_actuator_stroke_m)
        rod_foot = lim.min_rod_foot_distance_m / (screen.state("z_r")
                                                  - screen.state("z_f"))[after].min()
        inside = max(force, stroke, rod_foot) <= 1.0
        if inside and landings == 1:
            return index, landings
        key = (0.0 if inside else 1.0, landings, force)
        if best is None or key < best[0]:
            best = (key, index, landings)
    return best[1], best[2]


@pytest.mark.parametrize("bouncing_only", [False, True])
def test_a_landing_screen_stopped_at_its_first_bounce_chooses_as_a_full_screen(
    rigid, monkeypatch, bouncing_only
):
    """At 30 mm on rigid ground the table's first candidates bounce: plan_landing stops
    their screens at the second touchdown. It takes the candidate that the rule with every
    screen run in full takes; and with a table of bouncing candidates only, where the best
    of the bounces is chosen, the same one as well, with its landings counted in full."""
    from terrain_jump.planning import planner as pl

    outcome = plan_jump(rigid, 0.03)
    assert outcome.success, outcome.message
    table = pl.LANDING_CANDIDATES
    if bouncing_only:  # the candidates before the one chosen, which all bounce
        table = table[: outcome.hints.landing_candidate]
        monkeypatch.setattr(pl, "LANDING_CANDIDATES", table)
    landing = pl.plan_landing(pl.LandingInput(rigid, outcome.solution))
    index, landings = _full_screen_choice(rigid, outcome.solution, table)
    assert (landing.candidate, landing.landings) == (index, landings)
    assert (landings > 1) == bouncing_only


def test_a_warm_request_starts_from_the_neighbours_limit_factors(rigid):
    """At 85 mm on rigid ground the motor force overshoots its limit between nodes, so the
    plan tightens the NLP's force limit in a correcting re-solve and says by how much. A
    request 5 mm higher, warm from it, overshoots as well: started with the neighbour's
    factors it needs no correction for it; without them, it does. Nonsense factors are
    hints: ignored."""
    base = plan_jump(rigid, 0.085)
    assert base.success, base.message
    assert base.hints.limit_scale[0] < 1.0 and base.corrections >= 1
    s = base.solution
    guess = (s.primal, s.lam_x, s.lam_g)
    with_factors = plan_jump(rigid, 0.09, guess=guess, hints=base.hints)
    without = plan_jump(rigid, 0.09, guess=guess, hints=dataclasses.replace(
        base.hints, limit_scale=(1.0, 1.0), contact_scale=()))
    assert with_factors.success and without.success
    assert with_factors.corrections < without.corrections
    assert with_factors.hints.limit_scale[0] <= base.hints.limit_scale[0]
    nonsense = plan_jump(rigid, 0.09, guess=guess, hints=dataclasses.replace(
        base.hints, limit_scale=(float("nan"), 7.0), contact_scale=(-1.0,)))
    assert nonsense.success and nonsense.corrections == without.corrections
