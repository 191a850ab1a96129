"""Fixtures of the hardware tests: parameter sets and a real plan."""

from __future__ import annotations

import pytest

from terrain_jump.params import ModelParams, load_model_params
from terrain_jump.plan import Plan
from terrain_jump.planning import plan_jump


@pytest.fixture(scope="session")
def poppy_params() -> ModelParams:
    return load_model_params("poppy_seeds")


@pytest.fixture(scope="session")
def rigid_params() -> ModelParams:
    return load_model_params("rigid")


@pytest.fixture(scope="session")
def poppy_plan(poppy_params: ModelParams) -> Plan:
    """A whole 60 mm jump on poppy seeds (through landing to rest)."""
    outcome = plan_jump(poppy_params, 0.06)
    assert outcome.success and outcome.plan is not None, outcome.message
    return outcome.plan
