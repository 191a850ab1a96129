"""Apex detection: the rise of the tracked ball at the top of a jump's flight.

The track is the camera's ball height against time (any zero; the heights
reported are above the rest height seen before motion). Stages:

1. checks: equal lengths, finite strictly increasing times (else
   ``ObservationError``); non-finite heights are dropped and counted;
2. noise: sigma from the second differences (``1.4826 * MAD / sqrt(6)``:
   robust to outliers and nearly blind to a smooth trajectory at camera rates);
3. rest height: a trimmed mean of the samples before motion, motion being the
   first departure of the median-filtered track by more than
   ``max(min_motion_m, 6 sigma)``, walked back to where the departure began;
4. flight: the peak of the median-filtered track must rise by at least
   ``max(min_rise_m, 10 sigma)`` and not be at the end of the track;
5. the ballistic fit over the top of the flight (the samples within
   ``top_fraction`` of the rise below the peak, recentred once on the fit):
   ``h(t) = H - g/2 (t - T)^2`` by least squares, samples with a residual
   beyond ``reject_sigma`` robust sigmas (MAD of the residuals) rejected and
   the fit repeated until the inlier set settles.

Gravity is KNOWN by default (``gravity_m_per_s2``, standard gravity): in flight
the rod follows the body's ballistic arc, so fixing the curvature leaves a
straight-line fit (two parameters instead of three), whose apex height has
about 2.25 times less variance at the centre of the window and whose apex time
(``T = t_ref + b / g``) cannot blow up on a flat noisy top. ``fit_gravity=True``
fits the curvature too and reports the fitted g: a check of the camera's
metres-per-pixel calibration (a scale error shows as g off by the same factor)
and of an actuator that still moves the rod relative to the body at the apex.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import median_filter

from terrain_jump.errors import TerrainJumpError

#: Standard gravity [m/s^2] (the value the model uses for g).
STANDARD_GRAVITY_M_PER_S2 = 9.80665
#: Fewest samples a track may have at all, and over the top of the flight.
MIN_TRACK_SAMPLES = 10
MIN_FIT_SAMPLES = 6
MIN_REST_SAMPLES = 10
_MAD_TO_SIGMA = 1.4826


class ObservationError(TerrainJumpError, ValueError):
    """A track from which no apex can be found (no flight, too few samples, bad times)."""


@dataclass(frozen=True)
class ApexObservation:
    """The apex of one jump as the camera saw it.

    ``apex_time_s`` and ``motion_start_time_s`` are on the track's own time axis
    (for the suite's tracks: seconds since the start of motion).
    """

    plan_id: str
    apex_height_m: float  # rise above the rest height
    apex_time_s: float
    fit_rms_residual_m: float  # RMS residual of the inliers of the fit
    samples_used: int  # inliers of the ballistic fit
    samples_rejected: int  # outliers rejected by the fit, plus non-finite heights
    rest_height_m: float = 0.0  # on the track's own zero
    motion_start_time_s: float = 0.0
    gravity_m_per_s2: float = STANDARD_GRAVITY_M_PER_S2  # fixed or fitted (fit_gravity)
    fit_gravity: bool = False
    noise_sigma_m: float = 0.0  # the track's noise estimate


@dataclass(frozen=True)
class _Fit:
    apex_time_s: float
    apex_height_m: float  # on the track's zero
    gravity_m_per_s2: float
    rms_m: float
    inliers: NDArray[np.bool_]


def _robust_sigma(values: NDArray[np.float64]) -> float:
    return float(_MAD_TO_SIGMA * np.median(np.abs(values - np.median(values))))


def noise_sigma_m(height_m: NDArray[np.float64]) -> float:
    """The track's white-noise sigma from its second differences (robust, see the module)."""
    if height_m.size < 5:
        return 0.0
    return _robust_sigma(np.diff(height_m, 2)) / float(np.sqrt(6.0))


def _checked(time_s: ArrayLike, height_m: ArrayLike
             ) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
    t = np.asarray(time_s, dtype=float)
    h = np.asarray(height_m, dtype=float)
    if t.ndim != 1 or h.ndim != 1 or t.shape != h.shape:
        raise ObservationError(f"time and height must be 1-D of equal length, got shapes "
                               f"{t.shape} and {h.shape}")
    if not np.all(np.isfinite(t)):
        raise ObservationError("the track's times must be finite")
    finite = np.isfinite(h)
    t, h, dropped = t[finite], h[finite], int(t.size - np.count_nonzero(finite))
    if t.size < MIN_TRACK_SAMPLES:
        raise ObservationError(f"too few samples: {t.size} finite (at least "
                               f"{MIN_TRACK_SAMPLES} needed)")
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        i = int(np.argmax(steps <= 0.0))
        raise ObservationError(f"times must increase strictly: sample {i + 1} at "
                               f"{t[i + 1]:.6g} s follows {t[i]:.6g} s")
    return t, h, dropped


def _trimmed_mean(values: NDArray[np.float64], sigma: float, k: float) -> float:
    centre = float(np.median(values))
    keep = np.abs(values - centre) <= k * max(sigma, 1e-12)
    return float(np.mean(values[keep])) if np.any(keep) else centre


def _fit(t: NDArray[np.float64], h: NDArray[np.float64], *, gravity: float | None,
         reject_sigma: float, sigma_floor: float) -> _Fit:
    """The ballistic fit with residual-based rejection (see the module)."""
    t_ref = float(np.mean(t))
    x = t - t_ref
    inliers = np.ones(t.size, dtype=bool)
    for _ in range(30):
        if np.count_nonzero(inliers) < MIN_FIT_SAMPLES:
            raise ObservationError(
                f"too few samples over the top of the flight after rejecting outliers "
                f"({np.count_nonzero(inliers)}, at least {MIN_FIT_SAMPLES} needed)")
        if gravity is None:
            coef = np.polyfit(x[inliers], h[inliers], 2)  # c, b, a
            model = np.polyval(coef, x)
        else:
            y = h + 0.5 * gravity * x**2  # h + g x^2 / 2 = a + b x
            coef = np.polyfit(x[inliers], y[inliers], 1)
            model = np.polyval(coef, x) - 0.5 * gravity * x**2
        residual = h - model
        scale = max(_robust_sigma(residual[inliers]), sigma_floor)
        new = np.abs(residual) <= reject_sigma * scale
        if np.array_equal(new, inliers):
            break
        inliers = new
    if gravity is None:
        c, b, a = (float(v) for v in coef)
        if c >= 0.0:
            raise ObservationError("the top of the track is not a falling arc (fitted "
                                   "curvature >= 0): no flight")
        g_fit, x_apex = -2.0 * c, -b / (2.0 * c)
        h_apex = a - b * b / (4.0 * c)
    else:
        b, a = (float(v) for v in coef)
        g_fit, x_apex = gravity, b / gravity
        h_apex = a + b * b / (2.0 * gravity)
    rms = float(np.sqrt(np.mean(residual[inliers] ** 2)))
    return _Fit(t_ref + x_apex, h_apex, g_fit, rms, inliers)


def detect_apex(time_s: ArrayLike, height_m: ArrayLike, *, plan_id: str = "",
                gravity_m_per_s2: float = STANDARD_GRAVITY_M_PER_S2,
                fit_gravity: bool = False, top_fraction: float = 0.5,
                min_rise_m: float = 0.002, min_motion_m: float = 0.001,
                reject_sigma: float = 3.5) -> ApexObservation:
    """The apex of the jump in a ball track (see the module for the method).

    ``top_fraction`` is the part of the rise, below the peak, that the fit uses
    (0.5: the top half in height, the middle 71 % of the flight in time).
    Raises ObservationError for tracks without a flight, with too few samples,
    or with times that do not increase.
    """
    if not 0.0 < top_fraction <= 1.0:
        raise ObservationError(f"top_fraction must be in (0, 1], got {top_fraction}")
    if not gravity_m_per_s2 > 0.0:
        raise ObservationError(f"gravity must be > 0, got {gravity_m_per_s2}")
    t, h, dropped = _checked(time_s, height_m)
    sigma = noise_sigma_m(h)
    smooth = median_filter(h, size=5, mode="mirror")  # isolated outliers cannot be peaks

    # Rest: before the first clear departure, walked back to where it began.
    start_level = float(np.median(smooth[: max(MIN_REST_SAMPLES, 5)]))
    departure = np.abs(smooth - start_level) > max(min_motion_m, 6.0 * sigma)
    if not np.any(departure):
        raise ObservationError(f"no flight: the track never leaves its rest height by more "
                               f"than {max(min_motion_m, 6.0 * sigma) * 1e3:.3g} mm")
    cross = int(np.argmax(departure))
    rest = _trimmed_mean(h[:cross], sigma, 3.5) if cross >= MIN_REST_SAMPLES else start_level
    onset = cross
    while onset > 0 and abs(smooth[onset - 1] - rest) > 1.5 * sigma:
        onset -= 1
    before = max(onset - 2, 0)  # two more samples of margin: the filter spreads the onset
    if before < MIN_REST_SAMPLES:
        raise ObservationError(
            f"only {before} samples before motion (at least {MIN_REST_SAMPLES} needed): the "
            "track must start at rest (record a pre-roll)")
    rest = _trimmed_mean(h[:before], sigma, 3.5)
    # At rest means no drift: the two halves of the rest samples agree within noise.
    half = before // 2
    drift = abs(float(np.median(h[half:before]) - np.median(h[:half])))
    allowed = 5.0 * sigma * float(np.sqrt(4.0 / before)) * 1.25 + 0.1 * min_motion_m
    if drift > allowed:
        raise ObservationError(
            f"the samples before motion drift by {drift * 1e3:.3g} mm (noise allows "
            f"{allowed * 1e3:.3g} mm): the track must start at rest (record a pre-roll)")

    peak = int(np.argmax(smooth))
    rise = float(smooth[peak] - rest)
    needed = max(min_rise_m, 10.0 * sigma)
    if rise < needed:
        raise ObservationError(f"no flight: the track rises {rise * 1e3:.3g} mm above rest, "
                               f"at least {needed * 1e3:.3g} mm needed")
    if peak >= t.size - 2:
        raise ObservationError("the track ends before the apex (its highest samples are "
                               "the last ones)")

    gravity = None if fit_gravity else gravity_m_per_s2
    half_width_s = float(np.sqrt(2.0 * top_fraction * rise / gravity_m_per_s2))
    centre_s = float(t[peak])
    fit: _Fit | None = None
    for _ in range(2):  # the window centred on the rough peak, then on the fitted apex
        window = np.abs(t - centre_s) <= half_width_s
        if np.count_nonzero(window) < MIN_FIT_SAMPLES:
            raise ObservationError(
                f"too few samples over the top of the flight: {np.count_nonzero(window)} "
                f"within {half_width_s * 1e3:.3g} ms of the apex (at least {MIN_FIT_SAMPLES})")
        fit = _fit(t[window], h[window], gravity=gravity, reject_sigma=reject_sigma,
                   sigma_floor=max(sigma, 1e-7))
        centre_s = fit.apex_time_s
    assert fit is not None
    if not t[0] < fit.apex_time_s < t[-1]:
        raise ObservationError(f"the fitted apex ({fit.apex_time_s:.6g} s) lies outside the "
                               "track: no flight over the top")
    rejected = int(fit.inliers.size - np.count_nonzero(fit.inliers))
    return ApexObservation(
        plan_id=plan_id, apex_height_m=fit.apex_height_m - rest, apex_time_s=fit.apex_time_s,
        fit_rms_residual_m=fit.rms_m, samples_used=int(np.count_nonzero(fit.inliers)),
        samples_rejected=rejected + dropped, rest_height_m=rest,
        motion_start_time_s=float(t[onset]), gravity_m_per_s2=fit.gravity_m_per_s2,
        fit_gravity=fit_gravity, noise_sigma_m=float(sigma))
