"""Actuator commands z_d(t): piecewise cubic Hermite curves.

A plan's samples (z_d and zdot_d at the nodes) define a C1 cubic Hermite
curve, which is also what the Copley drive's PVT mode interpolates. Any other
command (a sine, a Python function) is sampled at a rate into the same form,
so the simulator has one kind of command to integrate. After its last sample a
command holds its final position with zero velocity.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from terrain_jump.errors import CommandError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class HermiteCommand:
    """z_d(t) through samples (t_k, z_k, zdot_k), cubic Hermite in between."""

    time_s: FloatArray
    position_m: FloatArray
    velocity_m_per_s: FloatArray

    def __post_init__(self) -> None:
        t, z, v = self.time_s, self.position_m, self.velocity_m_per_s
        if not (t.ndim == z.ndim == v.ndim == 1) or not (len(t) == len(z) == len(v)):
            raise CommandError(
                f"command arrays must be 1-D of equal length, got {len(t)}, {len(z)}, {len(v)}"
            )
        if len(t) < 2:
            raise CommandError(f"a command needs at least 2 samples, got {len(t)}")
        for name, arr in (("time", t), ("z_d", z), ("zdot_d", v)):
            if not np.all(np.isfinite(arr)):
                k = int(np.argmin(np.isfinite(arr)))
                raise CommandError(
                    f"command {name}[{k}] is {float(arr[k])!r}: values must be finite"
                )
        steps = np.diff(t)
        if np.any(steps <= 0.0):
            k = int(np.argmax(steps <= 0.0))
            raise CommandError(
                f"command times must be strictly increasing: "
                f"time[{k + 1}] = {float(t[k + 1])!r} s after time[{k}] = {float(t[k])!r} s"
            )

    @classmethod
    def from_samples(
        cls, time_s: object, position_m: object, velocity_m_per_s: object
    ) -> HermiteCommand:
        """Build from any array-likes (validated)."""
        try:
            arrays = [np.asarray(a, dtype=float).copy() for a in (time_s, position_m,
                                                                  velocity_m_per_s)]
        except (TypeError, ValueError) as exc:
            raise CommandError(f"command samples must be numbers: {exc}") from None
        return cls(*arrays)

    @classmethod
    def from_function(
        cls,
        position: Callable[[FloatArray], FloatArray],
        velocity: Callable[[FloatArray], FloatArray],
        *,
        duration_s: float,
        sample_rate_hz: float = 2000.0,
    ) -> HermiteCommand:
        """Sample a function and its derivative, as a drive's PVT stream would."""
        if not (math.isfinite(duration_s) and duration_s > 0.0):
            raise CommandError(f"command duration must be > 0 s, got {duration_s!r}")
        if not (math.isfinite(sample_rate_hz) and sample_rate_hz > 0.0):
            raise CommandError(f"sample rate must be > 0 Hz, got {sample_rate_hz!r}")
        n = max(2, int(math.ceil(duration_s * sample_rate_hz)) + 1)
        t = np.linspace(0.0, duration_s, n)
        return cls.from_samples(t, position(t), velocity(t))

    @classmethod
    def sine(
        cls,
        *,
        amplitude_m: float,
        frequency_hz: float,
        cycles: float = 1.0,
        sample_rate_hz: float = 2000.0,
    ) -> HermiteCommand:
        """z_d = A sin(2 pi f t) for the given number of cycles, then held at its end value."""
        for name, value in (("amplitude", amplitude_m), ("frequency", frequency_hz),
                            ("cycles", cycles)):
            if not math.isfinite(value):
                raise CommandError(f"sine {name} must be finite, got {value!r}")
        if frequency_hz <= 0.0 or cycles <= 0.0:
            raise CommandError("sine frequency and cycles must be > 0")
        w = 2.0 * math.pi * frequency_hz
        return cls.from_function(
            lambda t: amplitude_m * np.sin(w * t),
            lambda t: amplitude_m * w * np.cos(w * t),
            duration_s=cycles / frequency_hz,
            sample_rate_hz=sample_rate_hz,
        )

    @property
    def start_time_s(self) -> float:
        """Time of the first sample."""
        return float(self.time_s[0])

    @property
    def end_time_s(self) -> float:
        """Time of the last sample (held afterwards)."""
        return float(self.time_s[-1])

    def coefficients(self) -> FloatArray:
        """Per-interval cubic coefficients c0..c3 in local time s = t - t_k, shape (n-1, 4)."""
        t, z, v = self.time_s, self.position_m, self.velocity_m_per_s
        h = np.diff(t)
        dz = np.diff(z)
        c0 = z[:-1]
        c1 = v[:-1]
        c2 = (3.0 * dz / h - 2.0 * v[:-1] - v[1:]) / h
        c3 = (-2.0 * dz / h + v[:-1] + v[1:]) / h**2
        return np.column_stack([c0, c1, c2, c3])

    def evaluate(self, t: object) -> tuple[FloatArray, FloatArray, FloatArray]:
        """z_d, zdot_d and zddot_d at times t (held before the start and after the end)."""
        tq = np.atleast_1d(np.asarray(t, dtype=float))
        times = self.time_s
        coef = self.coefficients()
        k = np.clip(np.searchsorted(times, tq, side="right") - 1, 0, len(times) - 2)
        s = tq - times[k]
        c0, c1, c2, c3 = coef[k].T
        z = c0 + s * (c1 + s * (c2 + s * c3))
        zd = c1 + s * (2.0 * c2 + 3.0 * s * c3)
        zdd = 2.0 * c2 + 6.0 * s * c3
        before, after = tq < times[0], tq > times[-1]
        z = np.where(before, self.position_m[0], np.where(after, self.position_m[-1], z))
        zd = np.where(before | after, 0.0, zd)
        zdd = np.where(before | after, 0.0, zdd)
        return z, zd, zdd
