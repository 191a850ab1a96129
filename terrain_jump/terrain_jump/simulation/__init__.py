"""Simulation: the hybrid plant of the model, integrated forward in time.

* :mod:`~terrain_jump.simulation.plant`: :class:`Plant`, the stepped hybrid
  plant (drive loop, hopper, terrain, events, reset maps) advanced from t to
  t + dt given the command received so far, as a simulated rig or drive
  feeds it segment by segment at its servo rate.
* :mod:`~terrain_jump.simulation.simulator`: :func:`simulate`, a whole command
  executed open loop from rest (a loop over a plant that received it all at
  once; events, reset maps, forces), what the planner verifies its plans with.
* :mod:`~terrain_jump.simulation.mismatch`: mismatch files (parameter scale factors
  with distributions, camera noise) and :func:`apply_scale_factors` on ModelParams,
  for executing a plan in a world that differs from its model.

The right-hand side is :func:`terrain_jump.model.phase_dynamics`, the same
expressions the NLP is built from. Errors: :class:`~terrain_jump.errors.CommandError`
(bad command samples), :class:`SimulationError` (what the plant cannot do) and
its :class:`CommandUnderrunError` (an advance past the command received).
"""

from terrain_jump.errors import CommandError
from terrain_jump.simulation.mismatch import (
    MismatchError,
    MismatchSpec,
    apply_scale_factors,
    load_mismatch,
)
from terrain_jump.simulation.plant import (
    CommandUnderrunError,
    Plant,
    PlantForces,
    PlantStep,
    SimulationError,
    SimulationEvent,
    clear_integrator_cache,
    landings_after,
)
from terrain_jump.simulation.simulator import SimulationResult, simulate

__all__ = [
    "CommandError",
    "CommandUnderrunError",
    "MismatchError",
    "MismatchSpec",
    "Plant",
    "PlantForces",
    "PlantStep",
    "SimulationError",
    "SimulationEvent",
    "SimulationResult",
    "apply_scale_factors",
    "clear_integrator_cache",
    "landings_after",
    "load_mismatch",
    "simulate",
]
