"""Figures (matplotlib, no display needed).

* :mod:`~terrain_jump.plots.simulation`: a simulated jump, and several side by side;
* :mod:`~terrain_jump.plots.plan`: a plan's command and predicted states, and sweeps;
* :mod:`~terrain_jump.plots.campaign`: a campaign's achieved vs target apex by group
  (the paper's Fig. 5), its motor trajectories (Fig. 6) and its error table.

Imported only by the subcommands that draw (matplotlib is slow to import).
"""
