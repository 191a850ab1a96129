"""Figures of plans and sweeps: :func:`plot_plan` (a plan's command, heights and
forces), :func:`plot_whole_jump` (a plan's whole jump through landing, simulated)
and :func:`plot_sweep` (strategies by height, the paper's Fig. 6). The
style (phase bands, figures, saving) is :mod:`terrain_jump.plots.style`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.axes import Axes

from terrain_jump.plan import Plan
from terrain_jump.plots.style import new_figure, save_figure, shade_phases
from terrain_jump.simulation.simulator import SimulationResult


def _node_phases(plan: Plan) -> list[str]:
    """The phase of every node (a phase's first node belongs to it)."""
    starts = list(plan.phase_start_index) + [len(plan.time)]
    phases: list[str] = []
    for name, a, b in zip(plan.phase_names, starts, starts[1:]):
        phases.extend([name] * (b - a))
    return phases


def _shade_phases(ax: Axes, plan: Plan) -> None:
    shade_phases(ax, plan.time, _node_phases(plan), scale=1e3)


def plot_plan(
    plan: Plan, path: str | os.PathLike[str], *, simulation: SimulationResult | None = None
) -> Path:
    """Motor trajectory z_m - z_r with the command, and the predicted heights."""
    t = np.asarray(plan.time) * 1e3
    fig = new_figure(8.0, 8.0)
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
    for ax in (ax1, ax2, ax3):
        _shade_phases(ax, plan)
    extension = (np.asarray(plan.z_m) - np.asarray(plan.z_r)) * 1e3
    ax1.plot(t, np.asarray(plan.z_d) * 1e3, "--", color="k", label="command $z_d$")
    ax1.plot(t, extension, ".-", color="C0", label="planned $z_m - z_r$")
    if simulation is not None:
        ts = simulation.time_s * 1e3
        ext = (simulation.state("z_m") - simulation.state("z_r")) * 1e3
        ax1.plot(ts, ext, color="C3", lw=1, label="simulated $z_m - z_r$")
    ax1.set_ylabel("actuator [mm]")
    ax1.legend(loc="best", fontsize=8)
    ax2.plot(t, np.asarray(plan.z_r) * 1e3, ".-", color="C1", label="rod $z_r$ (planned)")
    ax2.plot(t, np.asarray(plan.z_f) * 1e3, ".-", color="C2", label="foot $z_f$ (planned)")
    if simulation is not None:
        rest = simulation.rest_state
        ax2.plot(simulation.time_s * 1e3, (simulation.state("z_r") - rest[2]) * 1e3,
                 color="C3", lw=1, label="rod (simulated)")
    ax2.axhline(plan.target_apex_height_m * 1e3, color="k", lw=0.8, ls=":",
                label=f"target {plan.target_apex_height_m * 1e3:.1f} mm")
    ax2.set_ylabel("height [mm]")
    ax2.legend(loc="best", fontsize=8)
    ax3.plot(t, plan.motor_force, ".-", color="C0", label="motor force $F_m$")
    ax3.plot(t, plan.ground_force, ".-", color="C2", label="ground force")
    ax3.set_ylabel("force [N]")
    ax3.set_xlabel("time [ms]")
    ax3.legend(loc="best", fontsize=8)
    fig.suptitle(
        f"{plan.terrain}: target {plan.target_apex_height_m * 1e3:.1f} mm, predicted "
        f"{plan.predicted_apex_height_m * 1e3:.2f} mm  (phases: {', '.join(plan.phase_names)})",
        fontsize=10,
    )
    return save_figure(fig, path)


def plot_sweep(plans_by_terrain: dict[str, Sequence[Plan]], path: str | os.PathLike[str]) -> Path:
    """The strategies side by side (paper Fig. 6): z_m - z_r over time, coloured by height."""
    terrains = list(plans_by_terrain)
    fig = new_figure(6.0 * len(terrains), 4.5)
    axes = fig.subplots(1, len(terrains), squeeze=False, sharey=True)
    all_heights = [p.target_apex_height_m for ps in plans_by_terrain.values() for p in ps]
    lo, hi = (min(all_heights), max(all_heights)) if all_heights else (0.0, 1.0)
    cmap = matplotlib.colormaps["viridis"]
    for ax, terrain in zip(axes[0], terrains):
        for plan in plans_by_terrain[terrain]:
            frac = 0.0 if hi == lo else (plan.target_apex_height_m - lo) / (hi - lo)
            ext = (np.asarray(plan.z_m) - np.asarray(plan.z_r)) * 1e3
            ax.plot(np.asarray(plan.time) * 1e3, ext, color=cmap(frac), lw=1.2,
                    label=f"{plan.target_apex_height_m * 1e3:.0f} mm")
        ax.set_title(f"{terrain}")
        ax.set_xlabel("time [ms]")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("motor trajectory $z_m - z_r$ [mm]")
    handles, labels = axes[0][-1].get_legend_handles_labels()
    if len(labels) > 12:
        keep = np.linspace(0, len(labels) - 1, 8).astype(int)
        handles = [handles[i] for i in keep]
        labels = [labels[i] for i in keep]
    axes[0][-1].legend(handles, labels, fontsize=7, loc="best", title="target")
    fig.suptitle("Planned strategies by target apex height", fontsize=11)
    return save_figure(fig, path)


def plot_whole_jump(
    plan: Plan, simulation: SimulationResult, path: str | os.PathLike[str], *,
    after_touchdown_s: float = 0.6, force_limit_n: float | None = None,
) -> Path:
    """The whole jump of a plan: its command (nodes and the landing command after the
    apex) with the simulated actuator extension, the heights of rod and foot, and the
    motor and ground forces, from the start through the landing, phases shaded from the
    simulation (``simulation`` is a run to rest, ``until="rest"``). The time axis ends
    ``after_touchdown_s`` after the touchdown (the rest that follows is a slow ringing
    of the body on its spring; the title says when it is at rest)."""
    ts = simulation.time_s
    end = (simulation.landing_time_s or float(ts[-1])) + after_touchdown_s
    keep = ts <= end
    t = ts[keep] * 1e3
    fig = new_figure(8.0, 9.0)
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
    for ax in (ax1, ax2, ax3):
        shade_phases(ax, ts[keep], [p for p, k in zip(simulation.phase, keep) if k],
                     scale=1e3)
        for name, when in (("takeoff", simulation.liftoff_time_s),
                           ("apex", simulation.apex_time_s),
                           ("touchdown", simulation.landing_time_s)):
            if when is not None:
                ax.axvline(when * 1e3, color="k", lw=0.6, ls=":")
                if ax is ax3:
                    ax.text(when * 1e3, 0.02, f" {name}", transform=ax.get_xaxis_transform(),
                            fontsize=7, va="bottom", rotation=90)
    command = plan.command()
    ax1.plot(t, command.evaluate(ts[keep])[0] * 1e3, "--", color="k", label="command $z_d$")
    samples = np.asarray(plan.landing_time) <= end
    ax1.plot(np.asarray(plan.landing_time)[samples] * 1e3,
             np.asarray(plan.landing_z_d)[samples] * 1e3, "o", color="k", ms=3,
             label="landing command samples")
    ext = (simulation.state("z_m") - simulation.state("z_r"))[keep] * 1e3
    ax1.plot(t, ext, color="C0", lw=1.2, label="simulated $z_m - z_r$")
    params_limit = _stroke_limit_mm(plan)
    if params_limit is not None:
        for sign in (-1, 1):
            ax1.axhline(sign * params_limit, color="C3", lw=0.8, ls="--")
    ax1.set_ylabel("actuator [mm]")
    ax1.legend(loc="lower right", fontsize=7)
    rest = simulation.rest_state
    ax2.plot(t, (simulation.state("z_r")[keep] - rest[2]) * 1e3, color="C1",
             label="rod $z_r$ (from rest)")
    ax2.plot(t, simulation.state("z_f")[keep] * 1e3, color="C2", label="foot $z_f$")
    ax2.plot(np.asarray(plan.time) * 1e3, np.asarray(plan.z_r) * 1e3, ".", color="C1", ms=3,
             label="rod, planned nodes")
    ax2.axhline(plan.target_apex_height_m * 1e3, color="k", lw=0.8, ls=":",
                label=f"target {plan.target_apex_height_m * 1e3:.1f} mm")
    ax2.set_ylabel("height [mm]")
    ax2.legend(loc="upper right", fontsize=7)
    ax3.plot(t, simulation.motor_force_n[keep], color="C0", label="motor force $F_m$")
    ax3.plot(t, simulation.ground_force_n[keep], color="C2", label="ground force")
    if force_limit_n is not None:
        for sign in (-1, 1):
            ax3.axhline(sign * force_limit_n, color="C3", lw=0.8, ls="--")
    ax3.set_ylabel("force [N]")
    ax3.set_xlabel("time [ms]")
    ax3.set_xlim(0.0, end * 1e3)
    ax3.legend(loc="upper right", fontsize=7)
    rest_note = ("" if simulation.rest_time_s is None
                 else f", at rest from {simulation.rest_time_s:.2f} s")
    fig.suptitle(
        f"{plan.terrain}: whole jump of the {plan.target_apex_height_m * 1e3:.0f} mm plan "
        f"(hop {(simulation.hop_height_m or 0.0) * 1e3:.2f} mm, landing peak "
        f"$F_m$ {simulation.landing_peaks()[0]:.1f} N{rest_note})", fontsize=10)
    return save_figure(fig, path)


def _stroke_limit_mm(plan: Plan) -> float | None:
    """The stroke limit of the plan's parameter set [mm], if it carries one."""
    import yaml

    try:
        data = yaml.safe_load(plan.parameters_yaml) or {}
        return float(data["limits"]["max_actuator_stroke_m"]) * 1e3
    except (KeyError, TypeError, ValueError, yaml.YAMLError):
        return None
