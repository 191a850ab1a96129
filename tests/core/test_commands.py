"""terrain_jump.commands: cubic Hermite commands, checked against exact polynomials and bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from terrain_jump.commands import HermiteCommand
from terrain_jump.errors import CommandError


def cubic(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A cubic and its derivatives: Hermite interpolation reproduces it exactly."""
    return (0.01 + 0.2 * t - 3.0 * t**2 + 40.0 * t**3, 0.2 - 6.0 * t + 120.0 * t**2,
            -6.0 + 240.0 * t)


@pytest.mark.parametrize("times", [[0.0, 0.1], [0.0, 0.013, 0.02, 0.061, 0.1],
                                   list(np.linspace(-0.05, 0.1, 31))])
def test_cubic_is_reproduced_exactly(times: list[float]) -> None:
    t = np.array(times)
    z, v, _ = cubic(t)
    cmd = HermiteCommand.from_samples(t, z, v)
    tq = np.linspace(t[0], t[-1], 257)
    z_q, v_q, a_q = cmd.evaluate(tq)
    ez, ev, ea = cubic(tq)
    assert z_q == pytest.approx(ez, abs=1e-13)
    assert v_q == pytest.approx(ev, abs=1e-11)
    assert a_q == pytest.approx(ea, abs=1e-8)


def test_samples_are_interpolated_and_curve_is_c1() -> None:
    t = np.array([0.0, 0.01, 0.025, 0.03])
    z = np.array([0.0, 0.004, -0.002, 0.001])
    v = np.array([0.0, 0.3, -0.1, 0.0])
    cmd = HermiteCommand.from_samples(t, z, v)
    z_s, v_s, _ = cmd.evaluate(t)
    assert z_s == pytest.approx(z, abs=1e-15)
    assert v_s == pytest.approx(v, abs=1e-13)
    eps = 1e-9
    for knot in t[1:-1]:
        (z_l, z_r), (v_l, v_r) = cmd.evaluate([knot - eps, knot + eps])[:2]
        assert z_l == pytest.approx(z_r, abs=1e-9) and v_l == pytest.approx(v_r, abs=1e-5)


def test_held_before_start_and_after_end() -> None:
    cmd = HermiteCommand.from_samples([0.0, 0.1], [0.001, 0.003], [0.5, 0.2])
    z, v, a = cmd.evaluate([-1.0, 0.2, 5.0])
    assert list(z) == [0.001, 0.003, 0.003]
    assert list(v) == [0.0, 0.0, 0.0] and list(a) == [0.0, 0.0, 0.0]
    assert cmd.start_time_s == 0.0 and cmd.end_time_s == 0.1


def test_coefficients_by_hand() -> None:
    """One interval [0, h]: z = z0 + v0 s + c2 s^2 + c3 s^3 with the textbook Hermite c2, c3."""
    h, z0, z1, v0, v1 = 0.02, 0.001, 0.004, 0.1, -0.2
    cmd = HermiteCommand.from_samples([0.0, h], [z0, z1], [v0, v1])
    c = cmd.coefficients()
    assert c.shape == (1, 4)
    c2 = (3 * (z1 - z0) / h**2) - (2 * v0 + v1) / h
    c3 = (2 * (z0 - z1) / h**3) + (v0 + v1) / h**2
    assert c[0] == pytest.approx([z0, v0, c2, c3], rel=1e-12)


@pytest.mark.parametrize(("amplitude", "frequency", "cycles"), [(0.02, 10.0, 1.0),
                                                               (0.015, 20.0, 2.5)])
def test_sine_matches_within_hermite_error_bound(amplitude: float, frequency: float,
                                                 cycles: float) -> None:
    """Cubic Hermite error <= h^4 / 384 max|f''''| = h^4 A w^4 / 384 between samples."""
    rate = 2000.0
    cmd = HermiteCommand.sine(amplitude_m=amplitude, frequency_hz=frequency, cycles=cycles,
                              sample_rate_hz=rate)
    w = 2 * math.pi * frequency
    duration = cycles / frequency
    assert cmd.end_time_s == pytest.approx(duration, rel=1e-12)
    n = int(math.ceil(duration * rate)) + 1
    assert len(cmd.time_s) == n
    h = duration / (n - 1)
    assert cmd.position_m == pytest.approx(amplitude * np.sin(w * cmd.time_s), abs=1e-15)
    assert cmd.velocity_m_per_s == pytest.approx(amplitude * w * np.cos(w * cmd.time_s),
                                                 abs=1e-12)
    tq = np.linspace(0.0, duration, 5003)
    z, _, _ = cmd.evaluate(tq)
    bound = h**4 * amplitude * w**4 / 384
    err = np.max(np.abs(z - amplitude * np.sin(w * tq)))
    assert err <= bound * 1.001
    assert err > bound * 0.05  # the bound is close to sharp: the comparison is meaningful


def test_from_function_samples_at_rate() -> None:
    cmd = HermiteCommand.from_function(lambda t: 0.01 * t, lambda t: 0.01 + 0 * t,
                                       duration_s=0.1, sample_rate_hz=100.0)
    assert len(cmd.time_s) == 11
    assert cmd.evaluate(0.055)[0][0] == pytest.approx(0.00055, abs=1e-15)


@pytest.mark.parametrize(
    ("arrays", "message"),
    [
        (([0.0, 0.1, 0.1], [0, 0, 0], [0, 0, 0]),
         r"command times must be strictly increasing: time\[2\] = 0.1 s after time\[1\] = 0.1 s"),
        (([0.0, 0.2, 0.1], [0, 0, 0], [0, 0, 0]), "strictly increasing"),
        (([0.0, 0.1, 0.2], [0.0, float("nan"), 0.0], [0, 0, 0]),
         r"command z_d\[1\] is nan: values must be finite"),
        (([0.0, 0.1, 0.2], [0, 0, 0], [0.0, 0.0, float("inf")]), r"zdot_d\[2\] is inf"),
        (([0.0, float("nan")], [0, 0], [0, 0]), r"time\[1\] is nan"),
        (([0.0, 0.1], [0, 0, 0], [0, 0]), "1-D of equal length, got 2, 3, 2"),
        (([0.0], [0.0], [0.0]), "at least 2 samples, got 1"),
        (([0.0, "x"], [0, 0], [0, 0]), "command samples must be numbers"),
    ],
)
def test_bad_samples_are_refused(arrays: tuple, message: str) -> None:
    with pytest.raises(CommandError, match=message):
        HermiteCommand.from_samples(*arrays)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"amplitude_m": float("nan"), "frequency_hz": 10.0}, "amplitude must be finite"),
        ({"amplitude_m": 0.01, "frequency_hz": 0.0}, "frequency and cycles must be > 0"),
        ({"amplitude_m": 0.01, "frequency_hz": 10.0, "cycles": -1.0}, "must be > 0"),
        ({"amplitude_m": 0.01, "frequency_hz": float("inf")}, "frequency must be finite"),
        ({"amplitude_m": 0.01, "frequency_hz": 10.0, "sample_rate_hz": 0.0},
         "sample rate must be > 0 Hz"),
    ],
)
def test_bad_sine_is_refused(kwargs: dict, message: str) -> None:
    with pytest.raises(CommandError, match=message):
        HermiteCommand.sine(**kwargs)


@pytest.mark.parametrize("duration", [0.0, -1.0, float("nan")])
def test_bad_duration_is_refused(duration: float) -> None:
    with pytest.raises(CommandError, match="command duration must be > 0 s"):
        HermiteCommand.from_function(np.sin, np.cos, duration_s=duration)


def test_function_returning_nan_is_refused() -> None:
    with pytest.raises(CommandError, match=r"z_d\[\d+\] is nan"):
        HermiteCommand.from_function(lambda t: np.where(t > 0.05, np.nan, 0.0),
                                     lambda t: 0.0 * t, duration_s=0.1)
