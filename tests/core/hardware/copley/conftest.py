"""Fixtures of the Copley driver's tests: a planned jump (solved once per session), a
simulated drive on a pty in this process (protocol tests: nothing timed) and drive-sim
processes (jumps: a drive sharing this interpreter would wait on the host for the GIL)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from copley_support import COUNTS_PER_M, ORIGIN_COUNTS, DriveProcess
from terrain_jump.hardware.copley import SimulatedCopleyDrive
from terrain_jump.params import ModelParams, load_model_params
from terrain_jump.plan import Plan
from terrain_jump.planning import PlanStatus, plan_jump
from terrain_jump.resources import default_params_dir


@pytest.fixture(scope="session")
def rigid() -> ModelParams:
    return load_model_params("rigid", default_params_dir())


@pytest.fixture(scope="session")
def plan(rigid: ModelParams) -> Plan:
    """A whole 5 cm jump on rigid ground, from the planner (solved once per session)."""
    outcome = plan_jump(rigid, 0.05)
    assert outcome.status is PlanStatus.PLANNED, outcome.message
    assert outcome.plan is not None
    return outcome.plan


@pytest.fixture
def drive(rigid: ModelParams, plan: Plan) -> Iterator[SimulatedCopleyDrive]:
    sim = SimulatedCopleyDrive(rigid, counts_per_m=COUNTS_PER_M, origin_counts=ORIGIN_COUNTS,
                               start_position_m=plan.z_d[0])
    sim.start()
    yield sim
    sim.close()




@pytest.fixture
def drive_process(tmp_path: Path) -> Iterator[Callable[..., DriveProcess]]:
    """``drive_process(baud=..., inject=[...])``: a drive-sim process; stopped at teardown."""
    started: list[DriveProcess] = []

    def start(**options: Any) -> DriveProcess:
        process = DriveProcess(tmp_path / f"drive{len(started)}", **options)
        started.append(process)
        return process

    yield start
    for process in started:
        if process.process.poll() is None:
            process.process.kill()
            process.process.wait(timeout=10)
