"""The plots' one style: the phase palette, phase bands, figures and their saving.

No pyplot and no global backend switch: every figure is a
:class:`matplotlib.figure.Figure` on its own Agg canvas, so plotting is safe in
scripts, tests, ROS nodes and worker threads, with or without a display. Files
are written with :func:`terrain_jump.files.atomic_write`, so a reader never sees
half a PNG.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from numpy.typing import ArrayLike

from terrain_jump.files import atomic_write

# One colour per phase of terrain_jump.model.PHASES (light, so lines stay readable).
PHASE_COLOURS: dict[str, str] = {
    "stance": "#d9d9d9",
    "hold": "#c6dbef",
    "penetration": "#fdd0a2",
    "flight": "#c7e9c0",
}
_FALLBACK_COLOUR = "#eeeeee"


def phase_spans(time_s: ArrayLike, phases: Sequence[str]) -> list[tuple[str, float, float]]:
    """Contiguous runs of one phase as (phase, t_start, t_end).

    A run ends where the next one starts (at the phase-change sample), so the
    bands tile the time axis without gaps.
    """
    t = np.asarray(time_s, dtype=float)
    if len(t) != len(phases):
        raise ValueError(f"{len(t)} times but {len(phases)} phase labels")
    spans: list[tuple[str, float, float]] = []
    if len(t) == 0:
        return spans
    start = 0
    for i in range(1, len(t) + 1):
        if i == len(t) or phases[i] != phases[start]:
            end_t = float(t[i]) if i < len(t) else float(t[-1])
            spans.append((phases[start], float(t[start]), end_t))
            start = i
    return spans


def shade_phases(
    ax: Axes, time_s: ArrayLike, phases: Sequence[str], *, scale: float = 1.0
) -> list[str]:
    """Shade each phase's time span on ``ax``; returns the phases drawn, in order of appearance.

    ``scale`` multiplies the times (e.g. 1e3 for an axis in milliseconds).
    """
    seen: list[str] = []
    for phase, t0, t1 in phase_spans(time_s, phases):
        if t1 <= t0:
            continue
        ax.axvspan(
            t0 * scale, t1 * scale, color=PHASE_COLOURS.get(phase, _FALLBACK_COLOUR),
            alpha=0.6, lw=0, zorder=0,
        )
        if phase not in seen:
            seen.append(phase)
    return seen


def phase_legend_handles(phases: Sequence[str]) -> list[Patch]:
    """Legend patches for the shaded phases."""
    return [
        Patch(facecolor=PHASE_COLOURS.get(p, _FALLBACK_COLOUR), alpha=0.6, label=p)
        for p in phases
    ]


def new_figure(width_in: float = 9.0, height_in: float = 8.0) -> Figure:
    """A figure on its own Agg canvas (no pyplot state)."""
    fig = Figure(figsize=(width_in, height_in), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: str | os.PathLike[str]) -> Path:
    """Write ``fig`` atomically; the format follows the suffix (``.png``, ``.pdf``, ``.svg``)."""
    fmt = Path(path).suffix.lstrip(".").lower() or "png"
    return atomic_write(path, lambda fh: fig.savefig(fh, format=fmt))
