"""The analytic predictions of ``gimbal_sim.reproduce.predictions`` against simulated records."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from gimbal_sim.filters import FusionKalmanFilter
from gimbal_sim.reproduce import predictions
from gimbal_sim.reproduce.records import (
    ELEVATION,
    error_variance,
    filtered,
    kalman_for,
    sensor_record,
    still,
)
from gimbal_sim.reproduce.static_filtering import mismatched
from gimbal_sim.sensors import load_preset

DT = 1e-3


@pytest.mark.parametrize("preset", ["paper-sim", "paper-experiment"])
def test_dare_prediction_matches_a_long_static_record(preset):
    """Σ[ω, ω] of the Lyapunov equation vs 16 × 18 s of the real filter on the preset's noise.

    The per-gimbal variance scatters by about 6 %, the mean of 16 by 1.5 %: 5 % holds.
    """
    sensors = load_preset(preset)
    spec = kalman_for(sensors)
    predicted = predictions.kalman_rate_variance(spec, sensors, DT)
    motion = still(16, 20000, DT)
    record = sensor_record(sensors, motion, np.random.default_rng(7))
    kalman = FusionKalmanFilter(spec, sensors.gyro, sensors.accelerometer)
    (estimate,) = filtered({"kalman": kalman}, record, DT).values()
    simulated = error_variance(estimate.rate[:, :, ELEVATION], motion.rate, 2000)
    assert simulated == pytest.approx(predicted, rel=0.05)


def test_mismatched_prediction_is_worse_than_matched():
    """The DARE gain is optimal for its own noise: any other assumed σ_g gives more."""
    sensors = load_preset("paper-experiment")
    truth = kalman_for(sensors)
    matched = predictions.kalman_rate_variance(truth, sensors, DT)
    for scale in (0.3, 3.0):
        spec = mismatched(truth, sensors, DT, scale)
        assert predictions.kalman_rate_variance(spec, sensors, DT, truth=truth) > matched


def test_linear_filter_variances_match_filtered_white_noise():
    """σ²Σh² of a 20 Hz Butterworth and of an FIR vs scipy-filtered white noise (2 %)."""
    rng = np.random.default_rng(3)
    noise = 2.0 * rng.standard_normal(400_000)
    sos = signal.butter(2, 20.0, fs=1.0 / DT, output="sos")
    assert np.var(signal.sosfilt(sos, noise)[2000:]) == pytest.approx(
        predictions.sos_variance(sos, 4.0), rel=0.02
    )
    weights = np.full(16, 1.0 / 16)
    assert np.var(signal.lfilter(weights, 1.0, noise)) == pytest.approx(
        predictions.fir_variance(weights, 4.0), rel=0.02
    )
    # differenced white noise (quantization): variance 2q², lag-1 covariance −q²
    e = 0.5 * rng.standard_normal(400_001)
    blue = e[1:] - e[:-1]
    assert np.var(signal.lfilter(weights, 1.0, blue)) == pytest.approx(
        predictions.fir_variance(weights, 2 * 0.25, -0.25), rel=0.03
    )


def test_psd_claim_consistency_and_root_search():
    """0.0119 is −19.2 dB on average: "up to 15 dB" cannot hold; "up to 25" beside 0.0056 can."""
    assert predictions.ratio_db(0.0119) == pytest.approx(-19.24, abs=0.01)
    assert not predictions.psd_claim_consistent(0.0119, 15.0)
    assert predictions.psd_claim_consistent(0.0056, 25.0)
    assert predictions.solve_log(lambda x: x * x, 4.0, 0.1, 10.0) == pytest.approx(2.0, rel=1e-5)
    assert predictions.solve_log(lambda x: x * x, 400.0, 0.1, 10.0) is None


def test_resampled_sensors_keep_the_per_sample_variance():
    """at_sample_time: N²/T unchanged at T = 4 ms, output rate 250 Hz."""
    sensors = load_preset("paper-sim")
    slow = predictions.at_sample_time(sensors, 4e-3)
    assert slow.gyro.output_rate == pytest.approx(250.0)
    assert slow.gyro.angle_random_walk**2 / 4e-3 == pytest.approx(
        sensors.gyro.angle_random_walk**2 / DT, rel=1e-12
    )


def test_allan_claim_fails_without_q_or_with_a_third_term():
    """The §2.1 check reads the fitted coefficients: N alone, or N with a big B, fails it."""
    from gimbal_sim.allan.model import AllanCoefficients
    from gimbal_sim.reproduce.allan_study import claim_holds, dominant_terms

    n = 0.0127 * np.pi / 180  # rad/√s
    q = 2.842e-4 * np.pi / 180  # rad, the paper-experiment preset's
    assert claim_holds(dominant_terms(AllanCoefficients(Q=q, N=n)))
    assert not claim_holds(dominant_terms(AllanCoefficients(N=n)))
    assert not claim_holds(dominant_terms(AllanCoefficients(Q=q, N=n, B=50 * n)))


@pytest.mark.parametrize("period", [None, 1.0])
def test_convergence_time_of_a_first_order_transient(period):
    """Power σ²(1 + A e^{−t/τ}) (τ = 0.4 s, A = 100) meets 1.5× at τ·ln(2A) = 2.12 s (10 %).

    With a period the steady state is taken phase by phase; a phase-dependent
    steady power (a 1 Hz cosine of the envelope) must not move the answer.
    """
    from gimbal_sim.reproduce.dynamic_filtering import convergence_time

    dt, tau, amplitude = 1e-3, 0.4, 100.0
    t = np.arange(8000) * dt
    shape = 1.0 if period is None else 1.0 + 0.8 * np.cos(2 * np.pi * t)
    envelope = np.sqrt(shape * (1.0 + amplitude * np.exp(-t / tau)))
    error = envelope * np.random.default_rng(4).standard_normal((32, t.size))
    expected = tau * np.log(2.0 * amplitude)
    assert convergence_time(error, dt, period) == pytest.approx(expected, rel=0.10)


def test_detrending_a_ramp_plus_noise():
    """A drift ramp b·t plus white noise σ: the slope comes back and the residual is σ²."""
    from gimbal_sim.reproduce.disturbance import detrend

    t = np.arange(9500) * 1e-3
    slope = np.array([0.459, -0.2, 0.0])[:, None]
    noise = 0.01 * np.random.default_rng(5).standard_normal((3, t.size))
    residual, found = detrend(3.0 + slope * t + noise, t)
    assert found == pytest.approx(slope[:, 0], abs=1e-4)
    assert np.var(residual, axis=1) == pytest.approx(np.full(3, 1e-4), rel=0.05)
    # the undetrended ramp alone has the variance (b·T)²/12 the summary quotes
    assert np.var(slope[0] * t) == pytest.approx((0.459 * t[-1]) ** 2 / 12, rel=1e-3)
