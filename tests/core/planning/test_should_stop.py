"""The stop hook of a solve: ``should_stop`` ends IPOPT at its next iteration (a node
shutting down must not wait for a long solve to end on its own)."""

from __future__ import annotations

from terrain_jump.params import load_model_params
from terrain_jump.planning.outcome import PlanStatus
from terrain_jump.planning.planner import plan_jump
from terrain_jump.resources import default_params_dir


def test_should_stop_ends_the_solve_after_the_iteration_it_turns_true() -> None:
    params = load_model_params("poppy_seeds", default_params_dir())
    asked = [0]

    def should_stop() -> bool:
        asked[0] += 1
        return asked[0] > 3  # three iterations, then stop

    outcome = plan_jump(params, 0.06, nodes_per_phase=31, time_limit_s=60.0,
                        should_stop=should_stop)
    assert outcome.status is PlanStatus.SOLVER_FAILED
    assert "stopped" in outcome.message and "User_Requested_Stop" in outcome.message
    assert outcome.iterations <= 3
    assert asked[0] == 4  # asked once more per iteration, not after the stop


def test_a_should_stop_that_stays_false_changes_nothing() -> None:
    params = load_model_params("rigid", default_params_dir())
    outcome = plan_jump(params, 0.05, nodes_per_phase=31, time_limit_s=60.0,
                        should_stop=lambda: False)
    assert outcome.status is PlanStatus.PLANNED, outcome.message
