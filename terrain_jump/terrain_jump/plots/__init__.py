"""Figures (matplotlib, no display needed).

* :mod:`~terrain_jump.plots.simulation`: a simulated jump, and several side by side;
* :mod:`~terrain_jump.plots.plan`: a plan's command and predicted states, and sweeps.

Imported only by the subcommands that draw (matplotlib is slow to import).
"""
