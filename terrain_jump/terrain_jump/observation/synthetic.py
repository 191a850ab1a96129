"""Synthetic ball tracks with a known apex (tests, benchmarks, demos without a rig).

A track is rest, a push-off, a ballistic flight and a hold after landing:

* rest at ``rest_height_m`` until ``motion_start_s``;
* push-off: the cubic Hermite from (rest, 0 m/s) to (takeoff height, takeoff
  speed), ``stance_s`` long;
* flight: ``h(t) = rest + apex_rise_m - g/2 (t - T)^2``, with the takeoff speed
  ``sqrt(2 g (apex_rise_m - takeoff_rise_m))`` that puts the apex at exactly
  ``apex_rise_m`` above rest at ``T = takeoff time + speed / g``;
* after landing (back at the takeoff height) the height holds.

The apex is an input, so a test compares the detector with values fixed
before any code ran.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from terrain_jump.observation.apex import STANDARD_GRAVITY_M_PER_S2


@dataclass(frozen=True)
class SyntheticJump:
    """The true trajectory of a synthetic jump."""

    apex_rise_m: float = 0.05
    takeoff_rise_m: float = 0.015
    rest_height_m: float = 0.0
    motion_start_s: float = 0.2
    stance_s: float = 0.05
    gravity_m_per_s2: float = STANDARD_GRAVITY_M_PER_S2

    @property
    def takeoff_speed_m_per_s(self) -> float:
        """Vertical speed at takeoff."""
        return float(np.sqrt(2.0 * self.gravity_m_per_s2
                             * (self.apex_rise_m - self.takeoff_rise_m)))

    @property
    def takeoff_time_s(self) -> float:
        """End of the push-off."""
        return self.motion_start_s + self.stance_s

    @property
    def apex_time_s(self) -> float:
        """Time of the apex."""
        return self.takeoff_time_s + self.takeoff_speed_m_per_s / self.gravity_m_per_s2

    @property
    def landing_time_s(self) -> float:
        """Back at the takeoff height."""
        return 2.0 * self.apex_time_s - self.takeoff_time_s

    def height_m(self, time_s: NDArray[np.float64]) -> NDArray[np.float64]:
        """The true height at each time."""
        t = np.asarray(time_s, dtype=float)
        h = np.full(t.shape, self.rest_height_m)
        tau = (t - self.motion_start_s) / self.stance_s
        push = (tau > 0.0) & (tau < 1.0)
        s = tau[push]
        v1 = self.takeoff_speed_m_per_s * self.stance_s  # end slope in units of tau
        h01, h11 = 3 * s**2 - 2 * s**3, s**3 - s**2  # Hermite bases for p(1) and p'(1)
        h[push] = self.rest_height_m + self.takeoff_rise_m * h01 + v1 * h11
        flight = (t >= self.takeoff_time_s) & (t <= self.landing_time_s)
        h[flight] = (self.rest_height_m + self.apex_rise_m
                     - 0.5 * self.gravity_m_per_s2 * (t[flight] - self.apex_time_s) ** 2)
        h[t > self.landing_time_s] = self.rest_height_m + self.takeoff_rise_m
        return h


def synthetic_track(jump: SyntheticJump, *, rate_hz: float, duration_s: float = 0.7,
                    noise_m: float = 0.0, drop_fraction: float = 0.0,
                    outlier_fraction: float = 0.0, outlier_m: float = 0.02,
                    seed: int = 0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(time, height) sampled at ``rate_hz`` with white noise, frames dropped at
    random and outliers (a jump of +-``outlier_m`` or more, as a mistaken blob gives)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    h = jump.height_m(t) + rng.normal(0.0, noise_m, t.size)
    if outlier_fraction > 0.0:
        n = int(round(outlier_fraction * t.size))
        idx = rng.choice(t.size, size=n, replace=False)
        h[idx] += rng.choice([-1.0, 1.0], n) * outlier_m * (1.0 + rng.random(n))
    if drop_fraction > 0.0:
        keep = rng.random(t.size) >= drop_fraction
        t, h = t[keep], h[keep]
    return t, h
