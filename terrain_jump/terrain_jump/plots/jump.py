"""The figure of a recorded jump: command and measured actuator, the rod's height, the apex."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from terrain_jump.plots.style import new_figure, save_figure


def plot_recorded_jump(path: str | os.PathLike[str], *, title: str,
                       actuator_time_s: ArrayLike, z_d_m: ArrayLike,
                       actuator_position_m: ArrayLike, track_time_s: ArrayLike,
                       rod_height_m: ArrayLike, apex_time_s: float, apex_height_m: float,
                       rest_height_m: float = 0.0, target_apex_height_m: float | None = None,
                       predicted_apex_height_m: float | None = None) -> Path:
    """Two panels over the jump's time (s since the start of motion): the commanded and
    measured actuator extension, and the camera's rod height with the fitted apex and
    the plan's target and prediction (heights above the rest height, mm)."""
    fig = new_figure(9.0, 6.5)
    top, bottom = fig.subplots(2, 1, sharex=True)
    top.plot(np.asarray(actuator_time_s), np.asarray(z_d_m) * 1e3, label="command z_d")
    top.plot(np.asarray(actuator_time_s), np.asarray(actuator_position_m) * 1e3,
             label="measured z_m - z_r", linestyle="--")
    top.set_ylabel("actuator extension [mm]")
    top.legend(loc="best")
    top.set_title(title)
    rise = (np.asarray(rod_height_m, dtype=float) - rest_height_m) * 1e3
    bottom.plot(np.asarray(track_time_s), rise, ".", markersize=2, label="camera: rod height")
    bottom.plot([apex_time_s], [apex_height_m * 1e3], "o", color="black",
                label=f"fitted apex {apex_height_m * 1e3:.2f} mm")
    if target_apex_height_m is not None:
        bottom.axhline(target_apex_height_m * 1e3, color="tab:green", linewidth=0.8,
                       label=f"target {target_apex_height_m * 1e3:.1f} mm")
    if predicted_apex_height_m is not None:
        bottom.axhline(predicted_apex_height_m * 1e3, color="tab:red", linewidth=0.8,
                       linestyle=":", label=f"predicted {predicted_apex_height_m * 1e3:.2f} mm")
    bottom.set_xlabel("time since the start of motion [s]")
    bottom.set_ylabel("rod above rest [mm]")
    bottom.legend(loc="best")
    return save_figure(fig, path)
