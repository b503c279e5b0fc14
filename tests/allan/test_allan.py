"""Allan analysis: against allantools, against analytic curves, and the simulate-fit round trip."""

from __future__ import annotations

import argparse
import json
import math

import allantools
import numpy as np
import pytest
from allantools import ci as allantools_ci
from scipy.stats import binom, chi2

from gimbal_sim.allan import (
    AllanCoefficients,
    allan_covariance,
    allan_deviation,
    analyse,
    coefficient_intervals,
    confidence_interval,
    equivalent_dof,
    fit_allan,
    slope_readings,
)
from gimbal_sim.commands import allan as allan_command
from gimbal_sim.sensors import GyroSpec, SensorSuiteSpec, load_preset, simulate_static
from gimbal_sim.sensors.noise import FLICKER_FLOOR
from gimbal_sim.validation import SpecError

DEG = math.pi / 180


def reference_oadev(y, fs, taus):
    taus_out, adev, _, _ = allantools.oadev(y, rate=fs, data_type="freq", taus=taus)
    return taus_out, adev


def five_term_spec(
    fs: float, duration: float, band: tuple[float, float] | None = None
) -> GyroSpec:
    """A gyro in which each term dominates somewhere: crossings at 0.5, 10, 100 and 400 s.

    With c = crossing times, Q = N√(c_QN/3), B = N/√(0.441·c_NB),
    K = B√(3·0.441/c_BK), R = K√(2/(3·c_KR)); the flicker band (default) reaches
    a decade beyond the B region.
    """
    n = 1e-3
    q = n * math.sqrt(0.5 / 3)
    b = n / math.sqrt(FLICKER_FLOOR * 10.0)
    k = b * math.sqrt(3 * FLICKER_FLOOR / 100.0)
    r = k * math.sqrt(2 / (3 * 400.0))
    return GyroSpec(
        quantization=q,
        angle_random_walk=n,
        bias_instability=b,
        bias_instability_band=band or (1.0, min(1000.0, duration)),
        rate_random_walk=k,
        rate_ramp=r,
    )


# ---------------------------------------------------------------- allantools agreement


@pytest.mark.parametrize("spacing", ["octave", "decade", "all"])
def test_adev_matches_allantools_on_simulated_gyro(spacing):
    fs = 100.0
    n = 200_000 if spacing != "all" else 3_000
    spec = five_term_spec(fs, n / fs)
    y = simulate_static(spec, fs, n / fs, np.random.default_rng(3))[:, 1] + 0.01
    taus, adev = allan_deviation(y, fs, spacing)
    ref_taus, ref = reference_oadev(y, fs, spacing)
    np.testing.assert_allclose(taus, ref_taus, rtol=1e-12)
    np.testing.assert_allclose(adev, ref, rtol=1e-9)


def test_adev_matches_allantools_for_explicit_taus_and_columns():
    rng = np.random.default_rng(1)
    y = np.cumsum(rng.standard_normal((5000, 2)), axis=0) * 1e-3 + rng.standard_normal((5000, 2))
    taus = np.array([0.01, 0.05, 0.3, 2.0, 24.99])
    used, adev = allan_deviation(y, 100.0, taus)
    for c in range(2):
        ref_taus, ref = reference_oadev(y[:, c], 100.0, taus)
        np.testing.assert_allclose(used, ref_taus, rtol=1e-12)
        np.testing.assert_allclose(adev[:, c], ref, rtol=1e-9)


@pytest.mark.parametrize("n", [3, 4, 5, 8, 17])
def test_adev_matches_allantools_on_very_short_records(n):
    y = np.random.default_rng(n).standard_normal(n)
    taus, adev = allan_deviation(y, 2.0, "all")
    ref_taus, ref = reference_oadev(y, 2.0, "all")
    np.testing.assert_allclose(taus, ref_taus)
    np.testing.assert_allclose(adev, ref, rtol=1e-9)


def test_constant_signal_has_zero_deviation_like_allantools():
    y = np.full(4096, 7.25)
    _, adev = allan_deviation(y, 10.0, "octave")
    _, ref = reference_oadev(y, 10.0, "octave")
    # both are 0 up to rounding: agreement to 1e-9 of the signal level
    assert np.all(np.abs(adev - ref) <= 1e-9 * 7.25)
    assert np.all(adev <= 1e-9 * 7.25)


def test_adev_refuses_bad_input():
    with pytest.raises(SpecError, match=r"too short"):
        allan_deviation(np.ones(2), 1.0)
    with pytest.raises(SpecError, match=r"index"):
        allan_deviation(np.array([1.0, np.nan, 2.0, 3.0]), 1.0)
    with pytest.raises(SpecError, match=r"tau = 50"):
        allan_deviation(np.zeros(100), 1.0, [1.0, 50.0])
    with pytest.raises(SpecError, match=r"distinct"):
        allan_deviation(np.zeros(100), 1.0, [1.0, 1.2])
    with pytest.raises(SpecError, match=r"taus"):
        allan_deviation(np.zeros(100), 1.0, "weekly")


# ---------------------------------------------------------------- confidence


@pytest.mark.parametrize("alpha", [2, 0, -1, -2])
def test_edf_matches_allantools_simple_formulas(alpha):
    n = 10_000
    for m in (1, 2, 7, 100, 2000, 4999):
        ours = float(equivalent_dof(n, np.array([m]), alpha)[0])
        ref = allantools_ci.edf_simple(n + 1, m, alpha)
        assert ours == pytest.approx(ref, rel=1e-12)


def test_confidence_interval_matches_allantools():
    for edf in (1.5, 10.0, 1234.0):
        low, high = confidence_interval(np.array([2.0]), np.array([edf]))
        ref_low, ref_high = allantools_ci.confidence_interval(2.0, edf)
        assert low[0] == pytest.approx(ref_low, rel=1e-12)
        assert high[0] == pytest.approx(ref_high, rel=1e-12)


# ---------------------------------------------------------------- covariance of the points


@pytest.mark.parametrize(
    ("alpha", "term", "ms"),
    [
        (2, "Q", (1, 2, 7, 64, 1000, 2048)),
        (0, "N", (64, 256, 1024, 2048, 4000)),
        (-1, "B", (64, 256, 1024, 2048, 4000)),
        (-2, "K", (16, 64, 256, 1024, 2048, 4000)),
    ],
)
def test_covariance_diagonal_matches_greenhall_edf(alpha, term, ms):
    # Greenhall's EDF algorithm (allantools) for pure power-law noise; below
    # m ≈ 30 its white-FM value departs from the exact one (see the Monte Carlo test)
    n = 10_000
    coefficients = AllanCoefficients(**{term: 1e-3})
    taus = np.array(ms, dtype=float)
    variance = np.diag(allan_covariance(taus, 1.0, n, coefficients))
    edf = 2 * coefficients.adev(taus) ** 4 / variance
    ref = [allantools_ci.edf_greenhall(alpha, 2, m, n + 1, overlapping=True) for m in ms]
    np.testing.assert_allclose(edf, ref, rtol=0.01)


@pytest.mark.parametrize("seed", [0, 1])
def test_covariance_matches_monte_carlo_of_a_four_term_mix(seed):
    # white phase (Q), white rate (N), random-walk rate (K) and a ramp (R),
    # built here from plain normal draws; 3000 records of 2048 samples
    n, records = 2048, 3000
    truth = AllanCoefficients(Q=0.5, N=1.0, K=0.02, R=0.002)
    rng = np.random.default_rng(seed)
    phase_noise = truth.Q * rng.standard_normal((n + 1, records))
    y = truth.N * rng.standard_normal((n, records)) + np.diff(phase_noise, axis=0)
    y += np.cumsum(truth.K * rng.standard_normal((n, records)), axis=0)
    y += truth.R * np.arange(n)[:, None]
    taus = np.array([1, 2, 4, 16, 64, 256, 512], dtype=float)
    _, adev = allan_deviation(y, 1.0, taus)
    empirical = np.cov(adev**2)
    predicted = allan_covariance(taus, 1.0, n, truth)
    # sampling error of a variance from 3000 records is ~3 %, of a correlation ~0.02
    np.testing.assert_allclose(np.diag(empirical), np.diag(predicted), rtol=0.15)
    scale = np.sqrt(np.diag(empirical))
    correlation = empirical / np.outer(scale, scale)
    scale = np.sqrt(np.diag(predicted))
    np.testing.assert_allclose(correlation, predicted / np.outer(scale, scale), atol=0.08)
    # the octave neighbours of the ramp-dominated end are far from independent
    assert predicted[5, 6] / (scale[5] * scale[6]) > 0.8


# ---------------------------------------------------------------- fit and readings


def test_fit_recovers_an_exact_five_term_curve():
    truth = AllanCoefficients(Q=2e-4, N=1e-3, B=3e-4, K=2e-5, R=1e-6)
    taus = np.geomspace(0.01, 1e4, 40)
    adev = np.sqrt(
        3 * truth.Q**2 / taus**2
        + truth.N**2 / taus
        + 2 * math.log(2) / math.pi * truth.B**2
        + truth.K**2 * taus / 3
        + truth.R**2 * taus**2 / 2
    )
    for kwargs in ({}, {"fs": 100.0, "n_samples": 10_000_000}):
        fit = fit_allan(taus, adev, **kwargs)
        np.testing.assert_allclose(fit.as_tuple(), truth.as_tuple(), rtol=1e-6)


def test_fit_of_chosen_terms_holds_the_others_at_zero():
    taus = np.geomspace(0.1, 1000, 30)
    adev = np.sqrt(1e-6 / taus + 4e-10 * taus / 3)  # N = 1e-3, K = 2e-5
    fit = fit_allan(taus, adev, terms="NK")
    assert (fit.Q, fit.B, fit.R) == (0.0, 0.0, 0.0)
    assert fit.N == pytest.approx(1e-3, rel=1e-9)
    assert fit.K == pytest.approx(2e-5, rel=1e-9)
    with pytest.raises(SpecError, match=r"terms"):
        fit_allan(taus, adev, terms="NX")
    with pytest.raises(SpecError, match=r"cannot fit"):
        fit_allan(taus, adev, tau_range=(0.5, 0.6))


def test_slope_readings_on_textbook_lines():
    taus = np.geomspace(0.01, 100, 30)
    white = slope_readings(taus, 2e-3 / np.sqrt(taus))
    assert white.N == pytest.approx(2e-3, rel=1e-9)  # the −½ line read at τ = 1 s
    assert math.isnan(white.K) and math.isnan(white.Q) and math.isnan(white.B)
    walk = slope_readings(taus, 5e-5 * np.sqrt(taus / 3))
    assert walk.K == pytest.approx(5e-5, rel=1e-9)  # the +½ line read at τ = 3 s
    assert math.isnan(walk.N)


# ---------------------------------------------------------------- the round trip

ROUND_TRIP_FS = 10.0
ROUND_TRIP_DURATION = 128_000.0
TOLERANCE = {"Q": 0.15, "N": 0.05, "B": 0.20, "K": 0.30, "R": 0.30}


def test_round_trip_preset_has_each_term_dominant_somewhere():
    spec = five_term_spec(ROUND_TRIP_FS, ROUND_TRIP_DURATION)
    n = int(ROUND_TRIP_FS * ROUND_TRIP_DURATION)
    taus = 2.0 ** np.arange(int(math.log2((n - 1) // 2)) + 1) / ROUND_TRIP_FS
    parts = AllanCoefficients(*spec.allan_coefficients).term_variances(taus)
    assert set(np.argmax(parts, axis=1)) == {0, 1, 2, 3, 4}


@pytest.mark.parametrize("seed", range(5))
def test_round_trip_recovers_the_injected_coefficients(seed):
    spec = five_term_spec(ROUND_TRIP_FS, ROUND_TRIP_DURATION)
    record = simulate_static(spec, ROUND_TRIP_FS, ROUND_TRIP_DURATION, np.random.default_rng(seed))
    fit = analyse(record[:, 0], ROUND_TRIP_FS)[0].fit
    pairs = zip("QNBKR", fit.as_tuple(), spec.allan_coefficients, strict=True)
    for symbol, got, injected in pairs:
        assert got == pytest.approx(injected, rel=TOLERANCE[symbol]), symbol


# ---------------------------------------------------------------- coefficient intervals

COVERAGE_FS = 10.0
COVERAGE_DURATION = 16_384.0
COVERAGE_SEEDS = range(20)


def coverage_records():
    """(spec, analysis at 0.95, intervals at 0.683) for 3 axes × 20 seeds of the five-term preset.

    4.6 h at 10 Hz: short enough that K and R rest on few degrees of freedom.
    The flicker band spans the whole record so that the simulated floor is flat
    wherever it is fitted (the intervals hold the statistical error only; the
    generator's floor still sits ~2 % low below 100 s, B −0.9 %, well inside
    B's interval at this length).
    """
    spec = five_term_spec(
        COVERAGE_FS, COVERAGE_DURATION, band=(2 / COVERAGE_FS, COVERAGE_DURATION)
    )
    for seed in COVERAGE_SEEDS:
        record = simulate_static(spec, COVERAGE_FS, COVERAGE_DURATION, np.random.default_rng(seed))
        for a in analyse(record, COVERAGE_FS, confidence=0.95):
            one_sigma = coefficient_intervals(
                a.taus, a.adev, a.fit, fs=a.fs, n_samples=a.n_samples, confidence=0.683
            )
            yield spec, a, one_sigma


def test_coefficient_intervals_cover_the_injected_values():
    covered = {0.683: np.zeros(5), 0.95: np.zeros(5)}
    count = 0
    for spec, analysis, one_sigma in coverage_records():
        count += 1
        covered[0.95] += analysis.intervals.contains(spec.allan_coefficients)
        covered[0.683] += one_sigma.contains(spec.allan_coefficients)
    for level, hits in covered.items():
        # records are independent, so a correct method covers Binomial(count, level)
        # times; fail only below its 0.1 % quantile (10 checks: < 1 % false alarms).
        # seven sets of 20 seeds (0–79, 100–119, 200–219, 300–319) gave ≥ 32 (68 %)
        # and ≥ 54 (95 %) of 60, least 29 and 51; with the points taken as
        # independent (Σ diagonal) the ramp got 21–25 and 44–46 (seeds 0–39)
        least = binom.ppf(1e-3, count, level)
        assert np.all(hits >= least), (level, hits.tolist(), least)


def test_white_noise_n_interval_shrinks_as_one_over_sqrt_length():
    fs, n_value = 100.0, 1e-3
    spec = GyroSpec(angle_random_walk=n_value)
    widths, dofs = [], []
    for duration in (1000.0, 16_000.0):
        record = simulate_static(spec, fs, duration, np.random.default_rng(2))[:, 0]
        a = analyse(record, fs, terms="N")[0]
        widths.append((a.intervals.high.N - a.intervals.low.N) / a.fit.N)
        dofs.append(a.intervals.dof[1])
        n = record.size
        # at most the Cramér–Rao n for a white-noise variance; at least the m = 1
        # point's alone (NIST simple EDF through allantools)
        assert allantools_ci.edf_simple(n + 1, 1, 0) <= dofs[-1] <= n
        assert a.intervals.kinds[1] == "two-sided"
    assert widths[0] / widths[1] == pytest.approx(4.0, rel=0.05)


def test_mpu6050_two_hour_record_cannot_pin_the_rate_random_walk():
    # gimbal-sim allan --preset mpu6050 --duration 7200 --seed 0, axis x: K at +66 %
    spec = load_preset("mpu6050").gyro
    fs, duration = 1000.0, 7200.0
    record = simulate_static(spec, fs, duration, np.random.default_rng(0))[:, 0]
    a = analyse(record, fs, tau_range=(10 / spec.bandwidth, math.inf), confidence=0.95)[0]
    low, high = a.intervals.low, a.intervals.high
    # the points at τ ≥ 500 s, where K rises out of the floor, hold about 17 NIST
    # EDFs together; even were they independent, a 95 % χ² interval of K from
    # them would span this ratio (on other seeds K is often not significant at
    # all: an upper limit, low = 0)
    n = record.size
    edf = sum(allantools_ci.edf_simple(n + 1, int(t * fs), -2) for t in a.taus if t >= 500)
    chi2_ratio = math.sqrt(chi2.ppf(0.975, edf) / chi2.ppf(0.025, edf))
    assert chi2_ratio > 1.9
    assert high.K >= chi2_ratio * low.K
    assert high.N < 1.03 * low.N  # white noise: 7.2 million samples pin it


def test_intervals_refuse_a_bad_confidence():
    taus = np.geomspace(0.1, 100, 10)
    adev = 1e-3 / np.sqrt(taus)
    fit = fit_allan(taus, adev, fs=10.0, n_samples=10_000)
    for bad in (0.0, 1.0, 1.5, math.nan):
        with pytest.raises(SpecError, match=r"confidence"):
            coefficient_intervals(taus, adev, fit, fs=10.0, n_samples=10_000, confidence=bad)
    with pytest.raises(SpecError, match=r"confidence = 2"):
        analyse(np.zeros(10), 1.0, confidence=2)


# ---------------------------------------------------------------- command line


def run_cli(*argv: str) -> int:
    parser = argparse.ArgumentParser()
    allan_command.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["allan", *argv])
    return args.handler(args)


def test_cli_preset_writes_injected_and_recovered(tmp_path, capsys):
    assert run_cli("--preset", "paper-sim", "--duration", "60", "--out", str(tmp_path)) == 0
    report = json.loads((tmp_path / "allan.json").read_text())
    assert (tmp_path / "allan.png").stat().st_size > 10_000
    injected = report["injected"]["arw_deg_per_sqrt_h"]
    # variance 1 (deg/s)² per sample at 1 kHz is N = 1/√1000 deg/√s = 60/√1000 deg/√h
    assert injected == pytest.approx(60 / math.sqrt(1000), rel=1e-12)
    for axis in "xyz":
        assert report["recovered_over_injected"][axis]["arw_deg_per_sqrt_h"] == pytest.approx(
            1.0, abs=0.05
        )
    assert report["confidence_level"] == 0.95
    table = capsys.readouterr().out
    assert "95 % confidence intervals" in table
    for axis in "xyz":
        low, high = report["recovered_low"][axis], report["recovered_high"][axis]
        inside = report["injected_inside"][axis]
        for key, value in report["recovered"][axis].items():
            assert low[key] <= value <= (math.inf if high[key] is None else high[key]), key
        for key, value in report["injected"].items():
            kind = report["interval_kind"][axis][key]
            assert kind in ("two-sided", "upper limit", "not fitted")
            assert (report["interval_dof"][axis][key] is not None) == (kind == "two-sided")
            top = math.inf if high[key] is None else high[key]
            assert inside[key] == (low[key] <= value <= top)
            row = next(r for r in table.splitlines() if r.startswith(f"{axis} ") and key in r)
            assert row.split()[-1] == ("yes" if inside[key] else "NO")
    # white noise only: N is the one two-sided term, and a minute of it pins N to ±1 %
    for axis in "xyz":
        assert report["interval_kind"][axis]["arw_deg_per_sqrt_h"] == "two-sided"
        high = report["recovered_high"][axis]["arw_deg_per_sqrt_h"]
        assert high / report["recovered_low"][axis]["arw_deg_per_sqrt_h"] < 1.03


def test_cli_calibrates_a_preset_from_a_log(tmp_path):
    fs = 100.0
    spec = GyroSpec(angle_random_walk=0.3 * DEG / 60)
    rate = simulate_static(spec, fs, 2000.0, np.random.default_rng(5))[:, 2] / DEG
    log = tmp_path / "static.npz"
    np.savez(log, gz=rate)
    run_cli(
        "--input",
        str(log),
        "--fs",
        "100",
        "--column",
        "gz",
        "--units",
        "deg/s",
        "--terms",
        "QNBK",
        "--out",
        str(tmp_path / "out"),
    )
    calibrated = SensorSuiteSpec.from_toml(tmp_path / "out" / "sensor.toml")
    assert calibrated.gyro.angle_random_walk == pytest.approx(0.3 * DEG / 60, rel=0.05)
    assert calibrated.gyro.output_rate == fs


def test_cli_reports_nan_rows_and_missing_columns(tmp_path):
    log = tmp_path / "log.csv"
    rows = ["t,gx"] + [f"{i / 100},{0.01 * ((i * 7) % 5)}" for i in range(300)]
    rows[11] = "0.10,nan"
    rows[58] = "0.57,"
    log.write_text("\n".join(rows) + "\n")
    with pytest.raises(SpecError, match=r"2 non-finite row\(s\) of 300 .*10, 57"):
        run_cli("--input", str(log), "--fs", "100", "--column", "gx", "--out", str(tmp_path / "o"))
    with pytest.raises(SpecError, match=r"'gy' does not exist.*t, gx"):
        run_cli("--input", str(log), "--fs", "100", "--column", "gy", "--out", str(tmp_path / "o"))
    with pytest.raises(SpecError, match=r"unknown sensor preset 'nope'; available: .*mpu6050"):
        run_cli("--preset", "nope", "--out", str(tmp_path / "o"))
    with pytest.raises(SpecError, match=r"--confidence 1.0 is outside"):
        run_cli("--preset", "paper-sim", "--confidence", "1", "--out", str(tmp_path / "o"))
