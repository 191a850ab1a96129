"""Shared by the hardware and execution tests: small plugins that fault on purpose, and
short plans built without a solve.

The faulty plugins are real plugins (the loopback drive with one call changed), run through
the real HardwareComponent; nothing is mocked.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence

import numpy as np

from terrain_jump.hardware.interface import Result, ReturnType, Segment, WriteResult
from terrain_jump.hardware.loopback import LoopbackDrive
from terrain_jump.params import ModelParams, load_model_params
from terrain_jump.plan import Plan


def model(terrain: str = "poppy_seeds") -> ModelParams:
    """The repository's parameter set on a terrain."""
    return load_model_params(terrain)


def short_plan(params: ModelParams, *, duration_s: float = 0.1, amplitude_m: float = 0.01,
               samples: int = 41, landing_s: float = 0.05, plan_id: str = "short") -> Plan:
    """A smooth raised-cosine stroke of ``amplitude_m`` over ``duration_s`` (zero speed at both
    ends, within every limit), then ``landing_s`` of landing samples holding at rest."""
    t = np.linspace(0.0, duration_s, samples)
    w = 2.0 * math.pi / duration_s
    z = 0.5 * amplitude_m * (1.0 - np.cos(w * t))
    v = 0.5 * amplitude_m * w * np.sin(w * t)
    landing_t = duration_s + np.linspace(landing_s / 4, landing_s, 4) if landing_s > 0 else []
    return Plan(
        id=plan_id, terrain=params.terrain.name, target_apex_height_m=0.01,
        predicted_apex_height_m=0.01, time=t.tolist(), z_d=z.tolist(), zdot_d=v.tolist(),
        phase_names=["stance"], phase_start_index=[0], liftoff_time_s=duration_s / 2,
        apex_time_s=duration_s, parameters_yaml=params.to_yaml(),
        landing_time=list(map(float, landing_t)), landing_z_d=[0.0] * len(landing_t),
        landing_zdot_d=[0.0] * len(landing_t),
        rest_time_s=float(duration_s + landing_s) if landing_s > 0 else 0.0,
    )


class RaisingDrive(LoopbackDrive):
    """A loopback drive whose write raises once it has received ``fail_after`` segments."""

    fail_after = 40

    def write(self, segments: Sequence[Segment]) -> WriteResult:
        if len(self.received) >= self.fail_after:
            raise RuntimeError("serial port vanished (test fault)")
        return super().write(segments)


class StallingDrive(LoopbackDrive):
    """A loopback drive whose write blocks once it has received ``stall_after`` segments,
    until an emergency stop releases it (as a driver aborting its I/O would) or
    ``stall_s`` passes."""

    stall_after = 40
    stall_s = 30.0

    def __init__(self) -> None:
        super().__init__()
        self.released = threading.Event()
        self.stalled_writes = 0

    def write(self, segments: Sequence[Segment]) -> WriteResult:
        if len(self.received) >= self.stall_after:
            self.stalled_writes += 1
            self.released.wait(self.stall_s)
            return WriteResult(ReturnType.ERROR, "write aborted")
        return super().write(segments)

    def emergency_stop(self, reason: str) -> Result:
        result = super().emergency_stop(reason)
        self.released.set()
        return result
