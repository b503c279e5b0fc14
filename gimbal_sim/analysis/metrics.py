"""Figures of merit of a closed-loop run: how still the line of sight stayed.

For each gimbal axis a (azimuth: IMU z, the cross-elevation axis; elevation:
IMU y) and after a settling time, with ω the payload's true inertial rate and
r the rate command:

=========================  ====================================================
``los_rate_rms``           √mean((ω_a − r_a)²), the residual rate
``angle_error_variance``   variance of e_a(t) = ∫(ω_a − r_a) dt, the pointing
                           error about the axis (trapezoidal integral)
``carrier_rate_rms``       √mean((ω_c · â)²): the carrier's inertial rate
                           projected on the payload axis â, i.e. the rate the
                           line of sight would have if it were rigidly fixed
                           to the carrier
``rejected_measurements``  how many ticks' measurements the filter refused
                           (non-finite) and only predicted over, over the
                           whole run and batch, and their fraction
``isolation_db``           20·log10(los_rate_rms / carrier_rate_rms); more
                           negative is better. Absent (null) for an axis the
                           carrier hardly turns about: carrier_rate_rms below
                           5 % of the RMS of the carrier's whole angular
                           rate |ω_c|, or below 1e-6 rad/s, where the ratio
                           would measure noise and cross-coupling, not
                           isolation (``undefined`` says which and why)
``pointing_drift``         the least-squares slope of e_a(t): the rate at
                           which the line of sight walks away
``rate_estimate_offset``   mean(ω̂_a − ω_a), the filter's rate estimate less
                           the true rate: a gyro offset the filter does not
                           remove (bias, g-sensitivity under gravity), which
                           the rate loop holds at the command as if it were
                           motion, so that the line of sight turns at −offset
=========================  ====================================================

Two entries explain numbers rather than give them: ``undefined``, per
metric and axis, the reason a value is null, and ``notes``, per axis, a
sentence where the pointing error is mostly a ramp (:data:`DRIFT_DOMINATES`)
made by a rate-estimate offset that is no noise (:data:`OFFSET_SIGNIFICANCE`)
and turns the line of sight at about −offset.

Line-of-sight error in µrad (e_a above, about its mean over the window
analysed: the integral starts at an arbitrary 0, so its mean is a boresight
offset, not jitter):

=============================  ================================================
``los_error_rms_urad``         √mean((e − ē)²)
``los_error_peak_urad``        max |e − ē|
``los_error_percentiles_urad`` P50, P95, P99 of the per-gimbal RMS across the
                               batch (Monte Carlo gimbals), each with a
                               distribution-free 95 % confidence interval
                               (:func:`percentiles`)
``jitter_rms_urad``            over consecutive exposures of ``exposure`` s:
                               √mean of each window's variance about its own
                               mean (:func:`jitter_and_smear`)
``smear_rms_urad``             √mean of the squared motion across each window
                               (the least-squares line's travel)
=============================  ================================================

:func:`error_psd` and :func:`cumulative_rms` give the spectrum behind the RMS.

Values are averaged over the batch; SI and degree forms both appear in the
JSON, each key naming its unit.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import signal, stats

from gimbal_sim.loop import Record
from gimbal_sim.plant.kinematics import carrier_angular_velocity
from gimbal_sim.signals import AXES, GYRO_COMPONENT

ISOLATION_MIN_SHARE = 0.05
"""Share of the carrier's angular rate an axis must see for its isolation to be reported."""

ISOLATION_MIN_RATE = 1e-6
"""rad/s (0.2 °/h): below this RMS the carrier counts as still about an axis."""

DRIFT_DOMINATES = 0.5
"""Share of the pointing-error variance a ramp must take, d²·T²/12 ≥ this·var(e), to be
noted: a drift at d rad/s over T s alone has the variance d²T²/12."""

OFFSET_BLOCKS = 10
"""Blocks the measured span is cut into to judge whether the rate-estimate offset is real."""

OFFSET_SIGNIFICANCE = 5.0
"""|mean| / standard error of the OFFSET_BLOCKS block means the offset must reach to be
named as a drift's cause. A random walk (the integral of the rate noise the loop lets
through) also looks like a ramp over a short run, but its offset is noise: on the shipped
scenarios a gyro's constant offset reaches 23–56, elevation's Kalman-filtered noise < 2."""

ARCSEC = 3600.0
"""Arc seconds per degree."""

EXPOSURE = 0.01
"""s: the exposure of the jitter and smear in :func:`loop_metrics` (a 10 ms camera frame)."""

PERCENTILES = (50.0, 95.0, 99.0)

URAD = 1e6
"""µrad per rad."""


def error_psd(
    error: np.ndarray, dt: float, segment: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD S(f) (unit²/Hz) of ``error`` (B, T), mean removed.

    By default one rectangular-window periodogram of the whole record, whose sum
    Σ S(f)·Δf is the variance exactly (Parseval); ``segment`` samples give a Welch
    average with a Hann window (smoother; its sum is near the variance for a spectrum
    flat over each segment's resolution, and well below it for red noise, whose
    power sits in the lowest bins the window attenuates).
    Returns f (F,) Hz and S (B, F).
    """
    n = np.shape(error)[-1]
    if segment is None:
        return signal.periodogram(error, fs=1.0 / dt, window="boxcar", detrend="constant")
    return signal.welch(error, fs=1.0 / dt, nperseg=min(segment, n), detrend="constant")


def cumulative_rms(frequency: np.ndarray, psd: np.ndarray) -> np.ndarray:
    """√(Σ_{f' ≥ f} S(f') Δf): the RMS from f up, integrated from high to low frequency
    (B, F), so the value at the lowest frequency is the whole RMS and each point says
    how much of it lies above."""
    step = np.diff(frequency).mean()
    return np.sqrt(np.cumsum(psd[..., ::-1], axis=-1)[..., ::-1] * step)


def jitter_and_smear(
    error: np.ndarray, dt: float, exposure: float
) -> tuple[np.ndarray, np.ndarray]:
    """Jitter and smear of ``error`` (B, T) over consecutive windows of ``exposure`` s.

    With n = round(exposure/dt) samples per window (a tail shorter than n is left
    out), per window w: jitter_w = √mean((e − ē_w)²), the RMS about the window's own
    mean; smear_w = |β_w|·(n − 1)·dt, the travel of the least-squares line e ≈ α + β t
    across the window (a pure ramp of rate v smears v·(n − 1)·dt). Returns (B, W) each.
    """
    n = round(exposure / dt)
    if n < 2 or n > np.shape(error)[-1]:
        raise ValueError(
            f"exposure = {exposure} s is {n} sample(s) of {dt} s; allowed: 2 samples to the "
            f"record ({np.shape(error)[-1]} samples)"
        )
    count = np.shape(error)[-1] // n
    windows = np.asarray(error)[..., : count * n].reshape(*np.shape(error)[:-1], count, n)
    centred = windows - windows.mean(axis=-1, keepdims=True)
    jitter = np.sqrt(np.mean(centred**2, axis=-1))
    t = (np.arange(n) - (n - 1) / 2) * dt
    slope = centred @ t / (t @ t)
    return jitter, np.abs(slope) * (n - 1) * dt


def percentiles(
    values: np.ndarray, levels: Sequence[float] = PERCENTILES, confidence: float = 0.95
) -> dict[str, dict[str, float | None]]:
    """Percentiles of ``values`` (n,) with distribution-free confidence intervals.

    The interval of the p-quantile is [x_(l), x_(u)] of the sorted sample, the ranks
    from the binomial distribution of how many values fall below the quantile:
    l = B⁻¹(α/2; n, p), u = B⁻¹(1 − α/2; n, p) + 1 (1-based), α = 1 − ``confidence``;
    a bound beyond the sample (few gimbals, a high percentile) is None. Exact for any
    continuous distribution, no resampling (so no random draws).
    """
    x = np.sort(np.asarray(values, dtype=float))
    n = x.size
    alpha = 1.0 - confidence
    out: dict[str, dict[str, float | None]] = {}
    for level in levels:
        p = level / 100.0
        low = int(stats.binom.ppf(alpha / 2, n, p))
        high = int(stats.binom.ppf(1 - alpha / 2, n, p)) + 1
        out[f"P{level:g}"] = {
            "value": float(np.percentile(x, level)),
            "low": float(x[low - 1]) if low >= 1 else None,
            "high": float(x[high - 1]) if high <= n else None,
        }
    return out


def axis_signals(record: Record, settle: float) -> dict[str, np.ndarray]:
    """Rate error, its integral and the carrier rate per axis after ``settle`` s, (B, T, 2)."""
    a = record.arrays
    keep = a["time"][0] >= settle
    if keep.sum() < 2:
        raise ValueError(f"settle = {settle} s leaves fewer than two samples of the run")
    time = a["time"][:, keep]
    error = a["true_rate"][:, keep][..., GYRO_COMPONENT] - a["command"][:, keep]
    steps = np.diff(time, axis=1)[..., None]
    angle = np.concatenate(
        [
            np.zeros_like(error[:, :1]),
            np.cumsum(0.5 * (error[:, 1:] + error[:, :-1]) * steps, axis=1),
        ],
        axis=1,
    )
    omega = carrier_angular_velocity(
        a["carrier_position"][:, keep], a["carrier_velocity"][:, keep]
    )
    axes = a["payload_rotation"][:, keep][..., :, GYRO_COMPONENT]  # (B, T, 3, 2)
    carrier = np.einsum("bti,btia->bta", omega, axes)
    return {
        "time": time,
        "rate_error": error,
        "angle_error": angle,
        "carrier_rate": carrier,
        "carrier_speed": np.linalg.norm(omega, axis=-1),
    }


def loop_metrics(
    record: Record, settle: float = 0.5, exposure: float = EXPOSURE
) -> dict[str, dict[str, Any]]:
    """The metrics in the module docstring, per axis, averaged over the batch (the
    percentiles across it); jitter and smear over ``exposure`` s."""
    s = axis_signals(record, settle)
    rate_rms = np.sqrt(np.mean(s["rate_error"] ** 2, axis=1))  # (B, 2)
    angle_var = np.var(s["angle_error"], axis=1)
    carrier_rms = np.sqrt(np.mean(s["carrier_rate"] ** 2, axis=1))
    speed_rms = np.sqrt(np.mean(s["carrier_speed"] ** 2, axis=1))  # (B,)
    with np.errstate(divide="ignore", invalid="ignore"):
        isolation = 20 * np.log10(rate_rms / carrier_rms)
    still, undefined = _undisturbed_axes(carrier_rms, speed_rms)
    t = s["time"] - s["time"].mean(axis=1, keepdims=True)  # (B, T)
    drift = np.einsum("bt,bta->ba", t, s["angle_error"]) / np.sum(t**2, axis=1)[:, None]
    offset, significance = _rate_estimate_offset(record, settle)
    span = s["time"][:, -1] - s["time"][:, 0]  # (B,)
    ramp_share = (drift * span[:, None]) ** 2 / 12 / np.maximum(angle_var, np.finfo(float).tiny)
    notes = _drift_notes(drift, offset, significance, ramp_share, span)
    los = s["angle_error"] - s["angle_error"].mean(axis=1, keepdims=True)  # (B, T, 2)
    los_rms = np.sqrt(np.mean(los**2, axis=1))
    jitter_rms, smear_rms = _jitter_and_smear_rms(los, s["time"][0], exposure)
    deg = np.rad2deg(1.0)
    return {
        "los_error_rms_urad": _per_axis(los_rms, URAD),
        "los_error_peak_urad": _per_axis(np.abs(los).max(axis=1), URAD),
        "los_error_percentiles_urad": {
            axis: percentiles(los_rms[:, i] * URAD) for i, axis in enumerate(AXES)
        },
        "jitter_rms_urad": jitter_rms,
        "smear_rms_urad": smear_rms,
        "exposure_s": exposure,
        "los_rate_rms_rad_per_s": _per_axis(rate_rms),
        "los_rate_rms_deg_per_s": _per_axis(rate_rms, deg),
        "angle_error_variance_rad2": _per_axis(angle_var),
        "angle_error_variance_deg2": _per_axis(angle_var, deg**2),
        "carrier_rate_rms_deg_per_s": _per_axis(carrier_rms, deg),
        "isolation_db": _per_axis(isolation, drop=still),
        "pointing_drift_deg_per_s": _per_axis(drift, deg),
        "rate_estimate_offset_deg_per_s": _per_axis(offset, deg),
        "rejected_measurements": {
            "count": int(record.arrays["rejected"].sum()),
            "fraction": float(record.arrays["rejected"].mean()),
        },
        "undefined": {"isolation_db": undefined} if undefined else {},
        "notes": notes,
    }


def _per_axis(
    values: np.ndarray, scale: float = 1.0, drop: np.ndarray | None = None
) -> dict[str, float | None]:
    """{axis: batch mean of ``values`` (B, 2) · ``scale``}, None where ``drop`` is set."""
    return {
        axis: None if drop is not None and drop[i] else float(np.mean(values[:, i]) * scale)
        for i, axis in enumerate(AXES)
    }


def _undisturbed_axes(
    carrier_rms: np.ndarray, speed_rms: np.ndarray
) -> tuple[np.ndarray, dict[str, str]]:
    """The axes (2,) about which some gimbal's carrier barely turns (below
    ISOLATION_MIN_RATE, or below ISOLATION_MIN_SHARE of its angular speed), where an
    isolation ratio is undefined, and for each the sentence saying why."""
    undisturbed = (carrier_rms < ISOLATION_MIN_SHARE * speed_rms[:, None]) | (
        carrier_rms < ISOLATION_MIN_RATE
    )
    still = undisturbed.any(axis=0)
    deg = np.rad2deg(1.0)
    share = carrier_rms / np.maximum(speed_rms[:, None], np.finfo(float).tiny)

    def why_undefined(i: int) -> str:
        if (carrier_rms[:, i] < ISOLATION_MIN_RATE).any():
            return (
                f"the carrier is still about {AXES[i]} (RMS rate below {ISOLATION_MIN_RATE:g} "
                "rad/s): there is no base motion to isolate"
            )
        return (
            f"the carrier turns about {AXES[i]} at {100 * share[:, i].mean():.2g} % of its "
            f"angular rate ({deg * carrier_rms[:, i].mean():.3g} of "
            f"{deg * speed_rms.mean():.3g} °/s RMS), below {100 * ISOLATION_MIN_SHARE:g} %: "
            "the ratio would measure sensor noise and cross-coupling, not isolation"
        )

    return still, {axis: why_undefined(i) for i, axis in enumerate(AXES) if still[i]}


def _rate_estimate_offset(record: Record, settle: float) -> tuple[np.ndarray, np.ndarray]:
    """The rate estimate's mean offset from the true rate after ``settle`` s (B, 2), rad/s,
    and per axis (2,) the batch mean's significance: |mean| over the standard error of
    OFFSET_BLOCKS block means."""
    keep = record.arrays["time"][0] >= settle
    difference = (
        record.arrays["estimated_rate"][:, keep]
        - record.arrays["true_rate"][:, keep][..., GYRO_COMPONENT]
    )  # (B, T, 2)
    offset_series = difference.mean(axis=0)  # (T, 2), the batch's mean
    blocks = np.array_split(offset_series, OFFSET_BLOCKS)
    block_means = np.array([b.mean(axis=0) for b in blocks])  # (K, 2)
    significance = np.abs(offset_series.mean(axis=0)) / np.maximum(
        block_means.std(axis=0, ddof=1) / np.sqrt(OFFSET_BLOCKS), np.finfo(float).tiny
    )
    return difference.mean(axis=1), significance


def _drift_notes(
    drift: np.ndarray,
    offset: np.ndarray,
    significance: np.ndarray,
    ramp_share: np.ndarray,
    span: np.ndarray,
) -> dict[str, str]:
    """For each axis whose pointing error is mostly a drift (ramp share ≥ DRIFT_DOMINATES)
    caused by a significant rate-estimate offset (the drift ≈ −offset), the sentence that
    says so and what removes it."""
    deg = np.rad2deg(1.0)
    notes: dict[str, str] = {}
    for i, axis in enumerate(AXES):
        d, b = deg * drift[:, i].mean(), deg * offset[:, i].mean()
        caused = significance[i] >= OFFSET_SIGNIFICANCE and abs(d + b) < 0.5 * abs(d)
        if ramp_share[:, i].mean() < DRIFT_DOMINATES or not caused:
            continue
        text = (
            f"the line of sight drifts at {d:+.3g} °/s ({ARCSEC * d:+.0f}″/s, "
            f"{ARCSEC * d * span.mean():+.0f}″ over the {span.mean():.3g} s measured), "
            f"{min(100.0, 100 * ramp_share[:, i].mean()):.0f} % of the pointing-error variance"
            f": the rate estimate reads {b:+.3g} °/s off the true rate (a gyro offset the "
            "filter does not remove: bias, or g-sensitivity under gravity), and the rate "
            "loop holds that estimate at the command"
        )
        if axis == "azimuth":
            text += (
                "; gravity gives azimuth no reference, so no filter observes it: a zero-"
                "rate calibration at start ([controller.calibration]) removes it when "
                "the carrier is still while it averages"
            )
        notes[axis] = text
    return notes


def _jitter_and_smear_rms(
    los: np.ndarray, time: np.ndarray, exposure: float
) -> tuple[dict[str, float | None], dict[str, float | None]]:
    """Per axis, the RMS over gimbals and windows of :func:`jitter_and_smear` of the
    centred LOS error ``los`` (B, T, 2) sampled at ``time`` (T,), µrad; None when the
    record is shorter than one exposure."""
    dt = float(np.mean(np.diff(time)))
    if exposure / dt > los.shape[1]:  # the analysed window is shorter than one exposure
        return dict.fromkeys(AXES), dict.fromkeys(AXES)
    jitter, smear = jitter_and_smear(np.moveaxis(los, 1, -1), dt, exposure)  # (B, 2, W)
    return (
        _per_axis(np.sqrt(np.mean(jitter**2, axis=-1)), URAD),
        _per_axis(np.sqrt(np.mean(smear**2, axis=-1)), URAD),
    )
