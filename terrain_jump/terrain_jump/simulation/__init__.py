"""Simulation: the hybrid plant of the model, integrated forward in time.

* :mod:`~terrain_jump.simulation.simulator`: :func:`simulate`, a whole command
  executed open loop from rest (events, reset maps, forces), what the planner
  verifies its plans with.

The right-hand side is :func:`terrain_jump.model.phase_dynamics`, the same
expressions the NLP is built from. Errors: :class:`~terrain_jump.errors.CommandError`.
"""

from terrain_jump.errors import CommandError
from terrain_jump.simulation.simulator import SimulationEvent, SimulationResult, simulate

__all__ = ["CommandError", "SimulationEvent", "SimulationResult", "simulate"]
