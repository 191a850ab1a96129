"""Figures of a jumping campaign, from its summary's plain data (no analysis import).

* :func:`plot_achieved_vs_target`: achieved vs target apex height per group (the
  paper's Fig. 5), each height's repeats as mean +/- std;
* :func:`plot_motor_trajectories`: the executed motor trajectory z_m - z_r by terrain,
  coloured by target height (the paper's Fig. 6);
* :func:`plot_table`: the error-by-group table as an image.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

from terrain_jump.plots.style import new_figure, save_figure

__all__ = ["plot_achieved_vs_target", "plot_motor_trajectories", "plot_table"]

_MARKERS = ("o", "s", "^", "D", "v", "P", "X")
_LINES = ("-", "--", "-.", ":")


def plot_achieved_vs_target(
    jumps: Sequence[Mapping[str, Any]], path: str | os.PathLike[str], *,
    reference: Mapping[str, Sequence[tuple[float, float]]] | None = None,
) -> Path:
    """Achieved apex against target apex [mm], one series per ``group`` of ``jumps``
    (dicts with group, target_apex_height_m, achieved_apex_height_m), with y = x;
    ``reference``: label -> (target, achieved) points [m] drawn as crosses (the
    paper's measurements, say)."""
    fig = new_figure(6.0, 5.0)
    ax = fig.subplots()
    groups: dict[str, dict[float, list[float]]] = {}
    for jump in jumps:
        by_height = groups.setdefault(str(jump["group"]), {})
        achieved = jump.get("achieved_apex_height_m")
        values = by_height.setdefault(float(jump["target_apex_height_m"]), [])
        if achieved is not None:
            values.append(float(achieved))
    targets = [t for by_height in groups.values() for t in by_height]
    lo, hi = (min(targets), max(targets)) if targets else (0.0, 0.1)
    ax.plot([0.0, hi * 1.1e3], [0.0, hi * 1.1e3], color="0.6", lw=1, ls="--",
            label="achieved = target")
    for k, (group, by_height) in enumerate(groups.items()):
        xs = [t for t in sorted(by_height) if by_height[t]]
        means = [float(np.mean(by_height[t])) * 1e3 for t in xs]
        stds = [float(np.std(by_height[t], ddof=1)) * 1e3 if len(by_height[t]) > 1 else 0.0
                for t in xs]
        # Hollow markers shrinking with k and own dash patterns: groups that coincide
        # (each plan on its own terrain hits its target) stay visible.
        ax.errorbar([x * 1e3 for x in xs], means, yerr=stds, marker=_MARKERS[k % len(_MARKERS)],
                    ms=max(3, 9 - 2 * k), mfc="none", capsize=3, lw=1,
                    ls=_LINES[k % len(_LINES)], label=group)
    for label, points in (reference or {}).items():
        ax.plot([t * 1e3 for t, _ in points], [a * 1e3 for _, a in points], "kx", ms=8,
                mew=1.5, ls="none", label=label)
    ax.set_xlim(min(0.0, lo * 1e3 - 5), hi * 1.1e3)
    ax.set_xlabel("target apex height [mm]")
    ax.set_ylabel("achieved apex height [mm]")
    ax.set_title("Achieved vs target apex height by group", fontsize=11)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    return save_figure(fig, path)


def plot_motor_trajectories(
    by_terrain: Mapping[str, Sequence[tuple[float, Sequence[float], Sequence[float]]]],
    path: str | os.PathLike[str],
) -> Path:
    """One panel per terrain: (target [m], time [s], z_m - z_r [m]) curves, coloured by
    target height."""
    terrains = list(by_terrain)
    fig = new_figure(5.5 * max(1, len(terrains)), 4.2)
    axes = fig.subplots(1, max(1, len(terrains)), squeeze=False, sharey=True)
    heights = [h for curves in by_terrain.values() for h, _, _ in curves]
    lo, hi = (min(heights), max(heights)) if heights else (0.0, 1.0)
    cmap = matplotlib.colormaps["viridis"]
    for ax, terrain in zip(axes[0], terrains):
        for height, time_s, stroke_m in sorted(by_terrain[terrain], key=lambda c: c[0]):
            frac = 0.0 if hi == lo else (height - lo) / (hi - lo)
            ax.plot(np.asarray(time_s) * 1e3, np.asarray(stroke_m) * 1e3, color=cmap(frac),
                    lw=1.2, label=f"{height * 1e3:.0f} mm")
        ax.set_title(f"plans for {terrain}, executed on {terrain}", fontsize=10)
        ax.set_xlabel("time [ms]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, title="target", loc="best")
    axes[0][0].set_ylabel("motor trajectory $z_m - z_r$ [mm]")
    fig.suptitle("Executed motor trajectories by terrain and height", fontsize=11)
    return save_figure(fig, path)


def plot_table(rows: Sequence[Sequence[str]], path: str | os.PathLike[str]) -> Path:
    """``rows`` (header first) drawn as a table."""
    fig = new_figure(9.0, 0.5 + 0.35 * len(rows))
    ax = fig.subplots()
    ax.axis("off")
    table = ax.table(cellText=[list(r) for r in rows[1:]] or [[""] * len(rows[0])],
                     colLabels=list(rows[0]), loc="center", cellLoc="center")
    table.auto_set_font_size(False)
    table.set_fontsize(8)
    table.auto_set_column_width(list(range(len(rows[0]))))
    return save_figure(fig, path)
