"""Analytic predictions beside the simulated filter variances: every gap explained by a number.

Kalman (steady state)
---------------------
A filter running the DARE gain K∞ of its own model (A, C, Q, R) on data whose
true process and measurement noise are Q_t, R_t has the posterior error
e_k = x_k − x̂_k with

.. math::

    e_k = (I - K_\\infty C) A\\, e_{k-1} + (I - K_\\infty C)\\, w_k - K_\\infty v_k,

so its steady-state covariance Σ solves the discrete Lyapunov equation

.. math::

    \\Sigma = F \\Sigma F^\\top + (I - K_\\infty C) Q_t (I - K_\\infty C)^\\top
              + K_\\infty R_t K_\\infty^\\top,\\qquad F = (I - K_\\infty C) A.

When the filter's model is the truth (Q_t = Q, R_t = R) Σ is the DARE's
posterior; at rest the truth has no jerk and constant drifts (Q_t = 0), and a
deliberately mismatched filter (its assumed gyro noise scaled) has R ≠ R_t.
The rate error variance is Σ[ω, ω] of the elevation block.

A gyro with angle quantization Q reads, on top of its white noise, the
differenced white angle noise (e_k − e_{k−1})/T: per-sample variance
r₀ = 2Q²/T² (which R holds, as the filter takes it) and lag-1 covariance
r₁ = −Q²/T², which R lacks. The filter's gyro response h_k = e_ωᵀF^kK_g
(K_g the gain's gyro column) turns r₁ into the extra 2 r₁ Σ h_k h_{k+1} =
2 r₁ e_ωᵀ X Fᵀ e_ω, X = Σ F^k K_g K_gᵀ F^{kᵀ} the Lyapunov solution.

Linear filters on white noise
-----------------------------
A fixed linear filter h of the gyro alone turns noise of variance σ² and
lag-1 covariance r₁ into output noise of variance σ²·Σ h_i² + 2 r₁ Σ h_i h_{i+1}
(the low-pass's impulse response; the FLP's weights at the end of the run,
its weight jitter left out).

PSD claims
----------
For white input the output variance ratio is the mean of |H(f)|² over
[0, fs/2]; the largest reduction max(−10 log₁₀|H|²) is never smaller than
−10 log₁₀(ratio). A claimed "up to X dB" with X below that is inconsistent
with the claimed variance ratio.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import scipy.linalg
import scipy.optimize
from scipy import signal

from gimbal_sim.filters.kalman import FusionKalmanSpec
from gimbal_sim.filters.kalman.model import FusionModel, fusion_model
from gimbal_sim.filters.kalman.schedule import steady_state_gain
from gimbal_sim.sensors import SensorSuiteSpec
from gimbal_sim.signals import NOMINAL_GEOMETRY

ELEVATION = 1


def steady_state_error(
    model: FusionModel, true_r: np.ndarray, true_q: np.ndarray | None = None
) -> np.ndarray:
    """Σ (n×n): steady-state posterior error covariance of ``model``'s K∞ on the true noise.

    ``true_r`` (m×m) and ``true_q`` (n×n, default 0: a still platform with
    constant drifts) are the data's noise covariances, in the model's order.
    """
    steady = steady_state_gain(model.A, model.C, model.Q, model.R)
    if steady is None:
        raise ValueError("the filter's model has no stabilizing DARE solution")
    gain, _ = steady
    i_kc = np.eye(model.A.shape[0]) - gain @ model.C
    q = np.zeros_like(model.Q) if true_q is None else true_q
    drive = i_kc @ q @ i_kc.T + gain @ true_r @ gain.T
    return scipy.linalg.solve_discrete_lyapunov(i_kc @ model.A, drive)


def at_sample_time(sensors: SensorSuiteSpec, dt: float) -> SensorSuiteSpec:
    """``sensors`` sampled every ``dt`` (s) with the same per-sample white-noise variance.

    The paper injects a noise of a given variance per sample: the random-walk
    density N (σ² = N²/T) is rescaled to N·√(T_new/T_old) and the quantization
    Q (σ² = 2Q²/T²) to Q·T_new/T_old; output rates are set to 1/dt.
    """
    fs = 1.0 / dt

    def rescaled(spec, white: str):
        ratio = spec.output_rate / fs if spec.output_rate > 0 else 1.0
        return replace(
            spec,
            **{white: getattr(spec, white) * math.sqrt(ratio)},
            quantization=spec.quantization * ratio,
            output_rate=fs,
        )

    return replace(
        sensors,
        gyro=rescaled(sensors.gyro, "angle_random_walk"),
        accelerometer=rescaled(sensors.accelerometer, "velocity_random_walk"),
    )


def kalman_rate_variance(
    spec: FusionKalmanSpec,
    sensors: SensorSuiteSpec,
    dt: float,
    truth: FusionKalmanSpec | None = None,
) -> float:
    """Predicted static elevation-rate error variance (rad/s)² of the Kalman ``spec``.

    The data's noise is that of ``truth`` (default ``spec``: a matched filter)
    for ``sensors`` at ``dt``; the platform is still (Q_t = 0).
    """
    model = fusion_model(spec, dt, NOMINAL_GEOMETRY, sensors.gyro, sensors.accelerometer)
    true = (
        model
        if truth is None
        else fusion_model(truth, dt, NOMINAL_GEOMETRY, sensors.gyro, sensors.accelerometer)
    )
    sigma = steady_state_error(model, true.R)
    row = model.states.index((ELEVATION, "rate"))
    lag1 = gyro_lag1(sensors, dt)
    if lag1 == 0.0:
        return float(sigma[row, row])
    gain, _ = steady_state_gain(model.A, model.C, model.Q, model.R)
    k_g = gain[:, model.measurements.index((ELEVATION, "rate"))][:, None]
    f = (np.eye(model.A.shape[0]) - gain @ model.C) @ model.A
    x = scipy.linalg.solve_discrete_lyapunov(f, k_g @ k_g.T)
    return float(sigma[row, row] + 2.0 * lag1 * (x @ f.T)[row, row])


def gyro_lag1(sensors: SensorSuiteSpec, dt: float) -> float:
    """r₁ = −Q²f² (rad/s)²: lag-1 covariance of the elevation gyro's quantization noise."""
    q = float(np.broadcast_to(np.asarray(sensors.gyro.quantization, float), (3,))[1])
    rate = sensors.gyro.output_rate if sensors.gyro.output_rate > 0 else 1.0 / dt
    return -((q * rate) ** 2)


def fir_variance(weights: np.ndarray, variance: float, lag1: float = 0.0) -> float:
    """σ²Σwᵢ² + 2r₁Σwᵢwᵢ₊₁: noise of ``variance`` and lag-1 covariance ``lag1`` through w."""
    w = np.asarray(weights, dtype=float)
    return float(variance * np.sum(w * w) + 2.0 * lag1 * np.sum(w[1:] * w[:-1]))


def sos_variance(
    sos: np.ndarray, variance: float, lag1: float = 0.0, length: int = 20000
) -> float:
    """:func:`fir_variance` of the second-order sections ``sos`` (``length`` ticks of h)."""
    impulse = np.zeros(length)
    impulse[0] = 1.0
    return fir_variance(signal.sosfilt(sos, impulse), variance, lag1)


def error_spectra(
    row: np.ndarray,
    frequency: np.ndarray,
    dt: float,
    gyro: tuple[float, float],
    angle_variance: float = 0.0,
    accel_variance: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Predicted error PSDs (per-sample units) of the raw gyro and of a filter's output.

    ``gyro`` = (r₀, r₁): the gyro noise's variance and lag-1 covariance, so its
    PSD is r₀ + 2r₁cos(2πfT); θ_acc and α_acc carry white noise of the given
    variances. The filter's H row (3, F) (:func:`gimbal_sim.analysis.linear.filter_row`)
    gives S_out = S_g|H_ω|² + σ_θ²|H_θ|² + σ_α²|H_α|².
    """
    r0, r1 = gyro
    raw = r0 + 2.0 * r1 * np.cos(2.0 * np.pi * np.asarray(frequency) * dt)
    out = raw * np.abs(row[1]) ** 2 + angle_variance * np.abs(row[0]) ** 2
    return raw, out + accel_variance * np.abs(row[2]) ** 2


def ratio_db(ratio: float) -> float:
    """A variance ratio in dB (10 log₁₀)."""
    return float(10.0 * math.log10(ratio))


def psd_claim_consistent(ratio: float, largest_reduction_db: float) -> bool:
    """Whether "up to X dB" can hold beside a white-noise variance ``ratio`` (module doc)."""
    return largest_reduction_db >= -ratio_db(ratio)


def solve_log(function, target: float, low: float, high: float) -> float | None:
    """x in [low, high] (log-spaced search) with function(x) = target, or None if none.

    ``function`` is scanned on 25 log-spaced points; the first bracket is
    refined by Brent's method on log x.
    """
    xs = np.geomspace(low, high, 25)
    values = np.array([function(x) for x in xs]) - target
    change = np.flatnonzero(np.sign(values[:-1]) != np.sign(values[1:]))
    if change.size == 0:
        return None
    i = int(change[0])
    root = scipy.optimize.brentq(
        lambda u: function(math.exp(u)) - target, math.log(xs[i]), math.log(xs[i + 1]), xtol=1e-6
    )
    return float(math.exp(root))


__all__ = [
    "at_sample_time",
    "error_spectra",
    "fir_variance",
    "gyro_lag1",
    "kalman_rate_variance",
    "psd_claim_consistent",
    "ratio_db",
    "solve_log",
    "sos_variance",
    "steady_state_error",
]
