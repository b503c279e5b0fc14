"""Line-of-sight jitter metrics on signals with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from gimbal_sim.analysis.metrics import (
    cumulative_rms,
    error_psd,
    jitter_and_smear,
    loop_metrics,
    percentiles,
)
from gimbal_sim.scenario.loader import load_scenario

DT = 1e-3


def test_a_10_hz_100_urad_sine_has_70_7_urad_rms_and_the_cumulative_end_point_agrees():
    t = np.arange(20_000) * DT
    error = 100e-6 * np.sin(2 * np.pi * 10.0 * t)[None, :]
    f, psd = error_psd(error, DT)
    total = cumulative_rms(f, psd)[0, 0]
    assert total == pytest.approx(100e-6 / np.sqrt(2), rel=1e-3)
    # above 10 Hz nothing is left: the cumulative RMS drops at the sine's line
    assert cumulative_rms(f, psd)[0, f > 10.5].max() < 1e-3 * total


def test_cumulative_rms_end_point_equals_the_time_domain_rms_for_coloured_noise():
    rng = np.random.default_rng(3)
    error = np.cumsum(rng.normal(size=(3, 8192)), axis=1) * 1e-7  # a random walk: red
    f, psd = error_psd(error, DT)
    rms = np.std(error, axis=1)
    np.testing.assert_allclose(cumulative_rms(f, psd)[:, 0], rms, rtol=0.01)


def test_jitter_and_smear_of_a_ramp_and_of_a_fast_sine():
    n, rate = 20, 1e-3  # 20-sample windows, a 1 mrad/s ramp
    t = np.arange(400) * DT
    jitter, smear = jitter_and_smear((rate * t)[None, :], DT, n * DT)
    # a ramp over n samples: std of a discrete uniform ramp, travel v·(n − 1)·dt
    np.testing.assert_allclose(jitter, rate * DT * np.sqrt((n**2 - 1) / 12), rtol=1e-9)
    np.testing.assert_allclose(smear, rate * (n - 1) * DT, rtol=1e-9)
    # whole periods of a sine in each window (100 Hz, 20 ms): jitter A/√2 about the mean
    sine = 50e-6 * np.cos(2 * np.pi * 100.0 * t)[None, :]
    jitter, _ = jitter_and_smear(sine, DT, n * DT)
    np.testing.assert_allclose(jitter, 50e-6 / np.sqrt(2), rtol=1e-9)
    with pytest.raises(ValueError, match="exposure"):
        jitter_and_smear(sine, DT, 1e-3)


def test_percentile_intervals_cover_the_true_quantile_as_stated():
    """Coverage over 2000 samples of 60 uniforms: the interval is exact-or-conservative."""
    rng = np.random.default_rng(7)
    hits = {"P50": 0, "P95": 0}
    trials = 2000
    for _ in range(trials):
        found = percentiles(rng.uniform(size=60), (50, 95))
        for key, truth in (("P50", 0.5), ("P95", 0.95)):
            low, high = found[key]["low"], found[key]["high"]
            hits[key] += (low is None or low <= truth) and (high is None or truth <= high)
    for key in hits:
        assert 0.94 <= hits[key] / trials <= 0.995, key
    assert percentiles(np.arange(10.0), (99,))["P99"]["high"] is None  # beyond 10 samples


def test_run_metrics_carry_the_los_error_in_urad():
    record = load_scenario("sway").build().run(0.6, 2, np.random.default_rng(0))
    metrics = loop_metrics(record, settle=0.1)
    for key in ("los_error_rms_urad", "los_error_peak_urad", "jitter_rms_urad"):
        assert set(metrics[key]) == {"azimuth", "elevation"}
    rms = metrics["los_error_rms_urad"]["elevation"]
    assert rms == pytest.approx(1e6 * np.sqrt(metrics["angle_error_variance_rad2"]["elevation"]))
    assert metrics["los_error_peak_urad"]["elevation"] >= rms
    assert set(metrics["los_error_percentiles_urad"]["elevation"]) == {"P50", "P95", "P99"}
