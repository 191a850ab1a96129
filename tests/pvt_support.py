"""PVT points for the plugin tests: PVT points of a command, and smooth test commands.

The points are made here from the plan's command (uniform in time, point 0 at
t = 0, each with the command's z_d and zdot_d), independently of the
executor's own segment builder, so that a physics check of a plugin does not
rest on the code that feeds it in production.
"""

from __future__ import annotations

import math

import numpy as np

from terrain_jump.commands import HermiteCommand
from terrain_jump.hardware.interface import Segment

SEGMENT_S = 0.002


def pvt_points(command: HermiteCommand, segment_s: float = SEGMENT_S) -> list[Segment]:
    """The command sampled every segment_s from 0 through its end (held after it)."""
    n = int(math.ceil(command.end_time_s / segment_s - 1e-9))
    times = np.arange(n + 1) * segment_s
    z, zdot, _ = command.evaluate(times)
    return [Segment(k, float(times[k]), 0.0 if k == 0 else segment_s, float(z[k]),
                    float(zdot[k])) for k in range(n + 1)]


def resampled(points: list[Segment]) -> HermiteCommand:
    """The curve a PVT drive interpolates through these points."""
    return HermiteCommand.from_samples([p.time_s for p in points],
                                       [p.position_m for p in points],
                                       [p.velocity_m_per_s for p in points])


def smooth_points(duration_s: float, amplitude_m: float,
                  segment_s: float = SEGMENT_S) -> list[Segment]:
    """A raised-cosine out and back (z_d 0 -> amplitude -> 0, zero velocity at the ends)."""
    n = int(round(duration_s / segment_s))
    t = np.arange(n + 1) * segment_s
    w = 2.0 * math.pi / duration_s
    z = 0.5 * amplitude_m * (1.0 - np.cos(w * t))
    v = 0.5 * amplitude_m * w * np.sin(w * t)
    return [Segment(k, float(t[k]), 0.0 if k == 0 else segment_s, float(z[k]), float(v[k]))
            for k in range(n + 1)]
