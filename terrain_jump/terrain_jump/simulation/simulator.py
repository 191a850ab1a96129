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
    sample_forces,
)

FloatArray = NDArray[np.float64]

__all__ = [
    "GRID_POINTS", "MAX_CHUNK_S", "WINDOW_INTERVALS", "SimulationEvent", "SimulationResult",
    "simulate",
]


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
    ``saturate_current``. A run that reaches ``max_events`` events stops there
    and says so in its message.
    """
    if not (0.0 < rtol < 1.0 and 0.0 < atol < 1.0):
        raise CommandError(f"tolerances must be in (0, 1), got rtol={rtol}, atol={atol}")
    plant = Plant(
        params, start_position_m=float(command.position_m[0]),
        start_time_s=command.start_time_s, saturate_current=saturate_current, rtol=rtol,
        atol=atol, event_time_tol_s=event_time_tol_s, max_events=max_events,
        min_hop_height_m=min_hop_height_m,
    )
    plant.append(command.time_s, command.position_m, command.velocity_m_per_s)
    plant.finish()
    t_stop = command.end_time_s + settle_time_s
    rest = plant.rest_state

    steps: list[PlantStep] = [plant.advance_to(t_stop, stop_on=("apex",), samples=True)]
    ended_at_landing = False
    apex_time = plant.apex_time_s
    if apex_time is not None and post_apex_s > 0.0:
        steps.append(plant.advance_to(min(apex_time + post_apex_s, t_stop),
                                      stop_on=("landing",), samples=True))
        ended_at_landing = steps[-1].stopped_on is not None

    time_arr = np.concatenate([[command.start_time_s], *(s.time_s for s in steps)])
    states = np.hstack([rest[:, None], *(s.states for s in steps)])
    phases = [model.initial_phase(params)] + [ph for s in steps for ph in s.phase]
    if ended_at_landing:
        phases[-1] = "flight"  # the run ends at the impact: its sample closes the flight
    z_d, zdot_d, zddot_d = command.evaluate(time_arr)
    forces = sample_forces(params, states, phases, (z_d, zdot_d, zddot_d),
                           saturate_current=saturate_current)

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
    return SimulationResult(
        time_s=time_arr,
        states=states,
        phase=phases,
        z_d=z_d,
        zdot_d=zdot_d,
        motor_force_n=forces[0],
        spring_force_n=forces[1],
        ground_force_n=forces[2],
        events=plant.events,
        left_ground=left_ground,
        liftoff_time_s=liftoff if left_ground else None,
        apex_time_s=apex_time,
        hop_height_m=hop,
        rod_peak_height_m=rod_peak,
        rest_state=[float(v) for v in rest],
        message=message,
        extra={"com_rest_m": plant.com_rest_m, "rest_depth_m": -float(rest[4])},
    )
