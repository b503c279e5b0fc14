"""Gauss–Markov and sinusoid terms: validation, exact generation, closed-form Allan variance."""

from __future__ import annotations

import math

import allantools
import numpy as np
import pytest

from gimbal_sim.sensors import (
    AccelerometerSpec,
    GyroModel,
    GyroSpec,
    SensorSuiteSpec,
    simulate_static,
)
from gimbal_sim.sensors.noise import gauss_markov_allan_variance, sinusoid_allan_variance
from gimbal_sim.validation import SpecError

DEG = math.pi / 180


def oadev(y, fs, taus):
    """allantools' overlapping ADEV of each column, combined as an RMS over the columns."""
    curves = [allantools.oadev(y[:, c], rate=fs, data_type="freq", taus=taus) for c in range(3)]
    return curves[0][0], np.sqrt(np.mean([c[1] ** 2 for c in curves], axis=0))


def test_gauss_markov_allan_variance_is_the_closed_form():
    # 3 axes × 20,000 s at 100 Hz, T = 2 s: τ up to 160 s keeps the scatter of the estimate
    # below 3 % (about 2,500 independent correlation times per axis at the last τ)
    fs, sigma, time = 100.0, 1e-3, 2.0
    spec = GyroSpec(gauss_markov=[(sigma, time)])
    y = simulate_static(spec, fs, 20000.0, np.random.default_rng(1))
    taus, adev = oadev(y, fs, 2.0 ** np.arange(-2, 8))
    closed = np.sqrt(gauss_markov_allan_variance(taus, sigma, time))
    assert adev / closed == pytest.approx(1.0, abs=0.03)
    # the sampled form holds from the first sample on, where the continuous one does not
    taus, adev = oadev(y, fs, np.array([0.01, 0.02, 0.04]))
    sampled = np.sqrt(gauss_markov_allan_variance(taus, sigma, time, fs))
    assert adev / sampled == pytest.approx(1.0, abs=0.01)
    assert adev[0] / np.sqrt(gauss_markov_allan_variance(0.01, sigma, time)) > 1.1


@pytest.mark.parametrize("frequency", [0.7, 19.0])
def test_sinusoid_allan_variance_is_the_closed_form(frequency):
    fs, amplitude = 100.0, 2e-3
    spec = GyroSpec(sinusoids=[(amplitude, frequency)])
    y = simulate_static(spec, fs, 2000.0, np.random.default_rng(2))
    taus, adev = oadev(y, fs, 2.0 ** np.arange(-6, 6) + 0.0)
    sampled = np.sqrt(sinusoid_allan_variance(taus, amplitude, frequency, fs))
    # away from the zeros of sin(πf₀τ) (where a relative error means nothing)
    away = np.abs(np.sin(math.pi * frequency * taus)) > 0.2
    assert adev[away] / sampled[away] == pytest.approx(1.0, abs=0.03)
    if frequency < 1.0:  # f₀ ≪ fs: the continuous formula Ω₀² sin⁴(πf₀τ)/(πf₀τ)² holds too
        closed = np.sqrt(sinusoid_allan_variance(taus, amplitude, frequency))
        assert adev[away] / closed[away] == pytest.approx(1.0, abs=0.03)


def test_gauss_markov_is_the_exact_ar1_at_any_step():
    # T = 0.05 s at 100 Hz: Euler would give φ = 1 − 0.2 = 0.8, the exact one e^−0.2 = 0.819
    fs, time = 100.0, 0.05
    y = simulate_static(GyroSpec(gauss_markov=[(1.0, time)]), fs, 4000.0, np.random.default_rng(3))
    lag1 = np.mean([np.corrcoef(y[:-1, c], y[1:, c])[0, 1] for c in range(3)])
    assert lag1 == pytest.approx(math.exp(-1 / (time * fs)), abs=0.004)
    assert np.var(y) == pytest.approx(1.0, rel=0.02)


def test_new_terms_are_seeded_batch_first_and_leave_other_draws_alone():
    base = GyroSpec(angle_random_walk=1e-3, rate_random_walk=1e-5)
    extra = GyroSpec(
        angle_random_walk=1e-3,
        rate_random_walk=1e-5,
        gauss_markov=[(1e-3, 1.0)],
        sinusoids=[([1e-3, 0.0, 2e-3], 5.0)],
    )
    runs = []
    for spec in (base, extra, extra):
        model = GyroModel(spec)
        model.reset(4, 100.0, np.random.default_rng(11))
        runs.append(model.run(np.zeros((4, 3000, 3))))
    assert np.array_equal(runs[1], runs[2])  # same seed, same numbers
    assert not np.array_equal(runs[0], runs[1])
    single = GyroModel(extra)
    single.reset(1, 100.0, np.random.default_rng(11))
    assert single.run(np.zeros((1, 3000, 3))).shape == (1, 3000, 3)
    # a y amplitude of 0: the y axis of the sinusoid is absent
    tone = GyroModel(GyroSpec(sinusoids=[([1e-3, 0.0, 2e-3], 5.0)]))
    tone.reset(2, 100.0, np.random.default_rng(0))
    out = tone.run(np.zeros((2, 1000, 3)))
    assert np.all(out[:, :, 1] == 0)
    # 20 samples a period: the largest sample is within cos(π/20) of the amplitude
    peak = np.max(np.abs(out[:, :, 2]))
    assert 2e-3 * math.cos(math.pi / 20) <= peak <= 2e-3


def test_existing_terms_draw_what_they_always_drew():
    # values computed with the code before the Gauss–Markov and sinusoid terms existed
    g = GyroSpec(
        quantization=1e-5,
        angle_random_walk=1e-3,
        bias_instability=1e-4,
        bias_instability_band=(0.1, 20.0),
        rate_random_walk=1e-5,
        rate_ramp=1e-6,
        turn_on_bias=1e-3,
        bandwidth=30.0,
        output_rate=100.0,
        lsb=1e-5,
    )
    a = AccelerometerSpec(
        velocity_random_walk=1e-3,
        bias_instability=1e-4,
        bias_instability_band=(0.1, 20.0),
        acceleration_random_walk=1e-5,
    )
    y = simulate_static(g, 200.0, 40.0, np.random.default_rng(7))
    z = simulate_static(a, 100.0, 40.0, np.random.default_rng(8))
    # Regression values pinning the draw sequence, not the last bits: the flicker
    # components' weights come from an NNLS fit (BLAS) of Allan curves made with
    # NumPy's SIMD exp, whose last bits depend on the CPU and the BLAS build (the
    # sum of z differed in its 12th digit, 8e-12 relative, on an AMD EPYC). rtol =
    # 1e-9 leaves that 100× room, while a changed, missing or reordered draw moves
    # these values by far more (one LSB of y[-1, 0] is 1.3e-3 of it). The gyro's
    # (decimated 200 → 100 Hz) outputs are the odd ticks: a decimating sensor's
    # output sample is the last physics step of its period.
    np.testing.assert_allclose(float(y.sum()), -4.3427, rtol=1e-9)
    np.testing.assert_allclose(float(y[-1, 0]), -0.00761, rtol=1e-9)
    np.testing.assert_allclose(float(z.sum()), -0.5617293209784398, rtol=1e-9)
    np.testing.assert_allclose(float(z[-1, 2]), 0.0013693719513270925, rtol=1e-9)


def test_terms_read_from_toml_in_datasheet_units():
    suite = SensorSuiteSpec.from_mapping(
        {
            "gyro": {
                "gauss_markov": [{"sigma_deg_per_h": 36.0, "correlation_time_s": 2.0}],
                "sinusoids": [{"amplitude_dps": [0.1, 0.0, 0.2], "frequency_hz": 19.9}],
            },
            "accelerometer": {"sinusoids": [{"amplitude_mg": 0.5, "frequency_hz": 0.56}]},
        }
    )
    (gm,) = suite.gyro.gauss_markov
    assert gm.sigma == pytest.approx(36.0 * DEG / 3600) and gm.correlation_time == 2.0
    assert suite.gyro.sinusoids[0].amplitude == pytest.approx((0.1 * DEG, 0.0, 0.2 * DEG))
    assert suite.accelerometer.sinusoids[0].amplitude == pytest.approx(0.5e-3 * 9.80665)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        (
            {"gauss_markov": [{"sigma_deg_per_h": -1, "correlation_time_s": 2}]},
            r"gauss_markov\[0\]\.sigma_deg_per_h = -1 is negative; allowed: ≥ 0",
        ),
        (
            {"gauss_markov": [{"sigma_dps": 1, "correlation_time_s": 0}]},
            r"gauss_markov\[0\]\.correlation_time_s = 0.0 is not positive; allowed: > 0",
        ),
        (
            {"gauss_markov": [{"sigma_ug": 1, "correlation_time_s": 2}]},
            r"give exactly one of sigma_deg_per_h, sigma_dps, sigma_rad_per_s .*unknown: sigma_ug",
        ),
        (
            {"sinusoids": [{"amplitude_dps": [1, 2], "frequency_hz": 3}]},
            r"sinusoids\[0\]\.amplitude_dps = \[1, 2\] must be a number or a list of 3",
        ),
        ({"sinusoids": "loud"}, r"sinusoids = 'loud' must be a list of tables"),
    ],
)
def test_bad_terms_are_refused_naming_key_value_and_allowed(table, message):
    with pytest.raises(SpecError, match=message):
        SensorSuiteSpec.from_mapping({"gyro": table}, "part.toml")


def test_a_tone_above_nyquist_is_refused_before_any_work():
    model = GyroModel(GyroSpec(sinusoids=[(1e-3, 60.0)]))
    with pytest.raises(SpecError, match=r"sinusoids\[0\]\.frequency = 60.0 Hz must be below"):
        model.reset(1, 100.0, np.random.default_rng(0))
    with pytest.raises(SpecError, match=r"correlation_time = -2 is not positive"):
        GyroSpec(gauss_markov=[(1e-3, -2)])
