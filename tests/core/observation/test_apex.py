"""Apex detection on synthetic ballistic tracks whose apex is fixed beforehand
(observation/synthetic.py: the apex rise and time are the jump's inputs)."""

from __future__ import annotations

import numpy as np
import pytest

from terrain_jump.observation.apex import ObservationError, detect_apex
from terrain_jump.observation.synthetic import SyntheticJump, synthetic_track

SEEDS = range(25)


def _errors(jump: SyntheticJump, **track) -> tuple[float, float]:
    t, h = synthetic_track(jump, **track)
    obs = detect_apex(t, h, plan_id="p")
    return abs(obs.apex_height_m - jump.apex_rise_m), abs(obs.apex_time_s - jump.apex_time_s)


def test_the_synthetic_jump_is_ballistic_with_the_apex_asked_for() -> None:
    """The generator itself, checked against its closed form before it checks anything."""
    jump = SyntheticJump(apex_rise_m=0.04, rest_height_m=0.3)
    t = np.linspace(jump.takeoff_time_s, jump.landing_time_s, 2001)
    h = jump.height_m(t)
    assert h.max() == pytest.approx(0.34, abs=1e-9)
    assert t[np.argmax(h)] == pytest.approx(jump.apex_time_s, abs=1e-3)
    accel = np.diff(h, 2) / (t[1] - t[0]) ** 2
    assert np.allclose(accel, -9.80665, rtol=1e-6)
    # the push-off joins the flight with the same height and speed
    eps = 1e-7
    before, after = jump.height_m(np.array([jump.takeoff_time_s - eps, jump.takeoff_time_s]))
    assert after - before == pytest.approx(jump.takeoff_speed_m_per_s * eps, rel=1e-3)


@pytest.mark.parametrize("seed", SEEDS)
def test_1000_hz_with_half_a_millimetre_of_noise_is_within_0_2_mm(seed: int) -> None:
    dh, dt = _errors(SyntheticJump(), rate_hz=1000.0, noise_m=0.0005, seed=seed)
    assert dh < 0.0002 and dt < 0.002


@pytest.mark.parametrize("seed", SEEDS)
def test_200_hz_is_within_0_5_mm(seed: int) -> None:
    dh, dt = _errors(SyntheticJump(apex_rise_m=0.03), rate_hz=200.0, noise_m=0.0005, seed=seed)
    assert dh < 0.0005 and dt < 0.004


@pytest.mark.parametrize("seed", SEEDS)
def test_dropped_frames_and_outliers_stay_within_0_5_mm(seed: int) -> None:
    jump = SyntheticJump(apex_rise_m=0.06, rest_height_m=-0.12)
    t, h = synthetic_track(jump, rate_hz=1000.0, noise_m=0.0005, drop_fraction=0.10,
                           outlier_fraction=0.01, seed=seed)
    obs = detect_apex(t, h)
    assert abs(obs.apex_height_m - jump.apex_rise_m) < 0.0005
    assert obs.rest_height_m == pytest.approx(-0.12, abs=0.0002)
    assert obs.fit_rms_residual_m < 0.0008


def test_outliers_at_the_apex_are_rejected_not_averaged_in() -> None:
    jump = SyntheticJump()
    t, h = synthetic_track(jump, rate_hz=1000.0, noise_m=0.0005, seed=7)
    near = np.flatnonzero(np.abs(t - jump.apex_time_s) < 0.02)[::10]
    h[near] += 0.01  # a spurious blob 10 mm high, in four frames
    obs = detect_apex(t, h)
    assert obs.samples_rejected >= near.size
    assert abs(obs.apex_height_m - jump.apex_rise_m) < 0.0003


def test_a_noiseless_track_gives_the_exact_apex_and_gravity_can_be_fitted() -> None:
    jump = SyntheticJump(apex_rise_m=0.05, gravity_m_per_s2=9.0)
    t, h = synthetic_track(jump, rate_hz=500.0)
    obs = detect_apex(t, h, fit_gravity=True)
    assert obs.gravity_m_per_s2 == pytest.approx(9.0, rel=1e-6)
    assert obs.apex_height_m == pytest.approx(0.05, abs=1e-9)
    assert obs.apex_time_s == pytest.approx(jump.apex_time_s, abs=1e-9)
    assert obs.motion_start_time_s == pytest.approx(jump.motion_start_s, abs=0.01)


def test_nan_heights_are_dropped_and_counted() -> None:
    jump = SyntheticJump()
    t, h = synthetic_track(jump, rate_hz=500.0, noise_m=0.0002, seed=3)
    h[::50] = np.nan
    obs = detect_apex(t, h)
    assert obs.samples_rejected >= len(h[::50])
    assert abs(obs.apex_height_m - 0.05) < 0.0005


def test_a_track_at_rest_has_no_flight() -> None:
    t = np.arange(0.0, 0.5, 0.001)
    h = np.random.default_rng(0).normal(0.1, 0.0005, t.size)
    with pytest.raises(ObservationError, match="no flight"):
        detect_apex(t, h)


def test_a_small_twitch_is_not_a_flight() -> None:
    jump = SyntheticJump(apex_rise_m=0.0015, takeoff_rise_m=0.0005)
    t, h = synthetic_track(jump, rate_hz=1000.0, noise_m=0.0001)
    with pytest.raises(ObservationError, match="no flight"):
        detect_apex(t, h)


def test_too_few_samples_and_bad_times_are_refused() -> None:
    with pytest.raises(ObservationError, match="too few samples"):
        detect_apex([0.0, 0.1, 0.2], [0.0, 0.1, 0.0])
    t, h = synthetic_track(SyntheticJump(), rate_hz=500.0)
    t[100] = t[99]
    with pytest.raises(ObservationError, match="increase strictly"):
        detect_apex(t, h)
    t[100] = t[98]
    with pytest.raises(ObservationError, match="sample 100"):
        detect_apex(t, h)
    with pytest.raises(ObservationError, match="equal length"):
        detect_apex(t, h[:-1])
    with pytest.raises(ObservationError, match="finite"):
        detect_apex(np.full(20, np.nan), np.zeros(20))


def test_a_track_that_starts_moving_or_ends_before_the_apex_is_refused() -> None:
    jump = SyntheticJump(motion_start_s=-0.01)  # the camera started mid push-off
    t, h = synthetic_track(jump, rate_hz=1000.0, noise_m=0.0001)
    with pytest.raises(ObservationError, match="start at rest"):
        detect_apex(t, h)
    jump = SyntheticJump()
    t, h = synthetic_track(jump, rate_hz=1000.0, noise_m=0.0001,
                           duration_s=jump.apex_time_s - 0.03)
    with pytest.raises(ObservationError, match="ends before the apex"):
        detect_apex(t, h)


def test_a_200_hz_flight_too_short_for_the_window_is_refused() -> None:
    jump = SyntheticJump(apex_rise_m=0.01, takeoff_rise_m=0.005)
    t, h = synthetic_track(jump, rate_hz=200.0)
    assert detect_apex(t, h).samples_used >= 6  # the top half: +-32 ms, 13 samples
    with pytest.raises(ObservationError, match="too few samples over the top"):
        detect_apex(t, h, top_fraction=0.05)  # +-10 ms: at most 5 samples
