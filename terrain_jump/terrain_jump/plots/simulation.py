"""Figures of simulated jumps: :func:`plot_simulation` (the three-panel figure of
one run) and :func:`plot_comparison` (several runs' rod height and motor force on
shared axes). The style (phase bands, figures, saving) is :mod:`terrain_jump.plots.style`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from matplotlib.figure import Figure

from terrain_jump.plots.style import new_figure, phase_legend_handles, save_figure, shade_phases

if TYPE_CHECKING:  # pragma: no cover
    from terrain_jump.simulation.simulator import SimulationResult


def draw_simulation(
    fig: Figure,
    result: SimulationResult,
    *,
    title: str | None = None,
    motor_force_limit_n: float | None = None,
) -> None:
    """Draw the standard three panels of one run onto ``fig``.

    1. heights of motor, rod and foot [mm] (the foot relative to the
       undisturbed ground surface; a dotted line marks the ground);
    2. the actuator extension z_m - z_r and the command z_d it tracks [mm];
    3. the motor force F_m with the drive's limit, and the spring force F_s [N].

    Phases are shaded in every panel; liftoff and apex are marked.
    """
    ms = 1e3
    t = result.time_s * ms
    z_m, z_r, z_f = (result.state(n) * 1e3 for n in ("z_m", "z_r", "z_f"))
    axes = fig.subplots(3, 1, sharex=True)
    for ax in axes:
        shown = shade_phases(ax, result.time_s, result.phase, scale=ms)
        for when in (result.liftoff_time_s, result.apex_time_s):
            if when is not None:
                ax.axvline(when * ms, color="k", ls="--", lw=0.8, zorder=1)
        ax.grid(True, alpha=0.3)

    ax = axes[0]
    ax.plot(t, z_m, label="$z_m$ motor", color="tab:blue")
    ax.plot(t, z_r, label="$z_r$ rod", color="tab:orange")
    ax.plot(t, z_f, label="$z_f$ foot", color="tab:brown")
    ax.axhline(0.0, color="k", ls=":", lw=0.8)
    ax.set_ylabel("height [mm]")
    lines = ax.get_legend_handles_labels()[0]
    ax.legend(handles=lines + phase_legend_handles(shown), loc="upper left", fontsize=8,
              ncol=2)
    for name, when in (("liftoff", result.liftoff_time_s), ("apex", result.apex_time_s)):
        if when is not None:
            ax.annotate(name, (when * ms, 1.0), xycoords=("data", "axes fraction"),
                        xytext=(3, -12), textcoords="offset points", fontsize=8)

    ax = axes[1]
    ax.plot(t, (result.state("z_m") - result.state("z_r")) * 1e3,
            label="$z_m - z_r$ extension", color="tab:purple")
    ax.plot(t, result.z_d * 1e3, label="$z_d$ command", color="k", ls="--", lw=1.0)
    ax.set_ylabel("actuator [mm]")
    ax.legend(loc="upper left", fontsize=8)

    ax = axes[2]
    ax.plot(t, result.motor_force_n, label="$F_m$ motor", color="tab:red")
    ax.plot(t, result.spring_force_n, label="$F_s$ spring", color="tab:green", lw=0.9)
    if motor_force_limit_n:
        for sign in (1.0, -1.0):
            ax.axhline(sign * motor_force_limit_n, color="tab:red", ls=":", lw=0.8,
                       label="drive limit" if sign > 0 else None)
    ax.set_ylabel("force [N]")
    ax.set_xlabel("time [ms]")
    ax.legend(loc="upper left", fontsize=8)

    if title is None:
        title = result.message
    if title:
        fig.suptitle(title, fontsize=11)


def plot_simulation(
    result: SimulationResult,
    path: str | os.PathLike[str],
    *,
    title: str | None = None,
    motor_force_limit_n: float | None = None,
) -> Path:
    """Write the standard figure of one simulated jump to ``path`` (atomically).

    ``title`` defaults to the result's message; ``motor_force_limit_n`` draws
    the drive's force limit on the force panel.
    """
    fig = new_figure()
    draw_simulation(fig, result, title=title, motor_force_limit_n=motor_force_limit_n)
    return save_figure(fig, path)


def plot_comparison(
    results: Sequence[SimulationResult],
    labels: Sequence[str],
    path: str | os.PathLike[str],
    *,
    title: str | None = None,
) -> Path:
    """Several runs on shared axes: rod height above rest [mm] and motor force [N].

    For terrains, model mismatch or plan-vs-execution comparisons. Phases are
    not shaded (they differ between runs); liftoffs are marked per run.
    """
    if len(results) != len(labels):
        raise ValueError(f"{len(results)} results but {len(labels)} labels")
    fig = new_figure(9.0, 6.0)
    ax_z, ax_f = fig.subplots(2, 1, sharex=True)
    for result, label in zip(results, labels):
        t = result.time_s * 1e3
        rise = (result.state("z_r") - result.rest_state[2]) * 1e3
        (line,) = ax_z.plot(t, rise, label=label)
        ax_f.plot(t, result.motor_force_n, color=line.get_color(), label=label)
        if result.liftoff_time_s is not None:
            for ax in (ax_z, ax_f):
                ax.axvline(result.liftoff_time_s * 1e3, color=line.get_color(), ls="--", lw=0.8)
    ax_z.set_ylabel("rod above rest [mm]")
    ax_f.set_ylabel("$F_m$ [N]")
    ax_f.set_xlabel("time [ms]")
    for ax in (ax_z, ax_f):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
    if title:
        fig.suptitle(title, fontsize=11)
    return save_figure(fig, path)
