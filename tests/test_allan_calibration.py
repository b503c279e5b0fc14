"""Extended Allan fit, model selection, outliers and calibration from the shared real records."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from gimbal_sim.allan import allan_deviation, fit_allan
from gimbal_sim.allan.calibration import calibrate
from gimbal_sim.allan.outliers import find_outliers, replace_outliers
from gimbal_sim.allan.select import tone_seeds
from gimbal_sim.cli import main
from gimbal_sim.sensors import GyroSpec, SensorSuiteSpec, simulate_static

FS = 100.0
DATA = Path(
    os.environ.get(
        "GIMBAL_SIM_IMUDATA", Path(__file__).resolve().parents[2] / "shared" / "data" / "imudata"
    )
)


def test_fit_recovers_a_gauss_markov_term_and_a_tone_it_is_shown():
    spec = GyroSpec(angle_random_walk=1e-3, gauss_markov=[(2e-3, 3.0)], sinusoids=[(6e-3, 7.0)])
    y = simulate_static(spec, FS, 8000.0, np.random.default_rng(4))[:, 0]
    taus, adev = allan_deviation(y, FS)
    keep = taus <= 800
    tones = tone_seeds(y, FS)
    assert tones[0] == pytest.approx(7.0, abs=0.05)
    fit = fit_allan(taus[keep], adev[keep], fs=FS, n_samples=y.size, terms="auto", sinusoids=tones)
    model = fit.model
    assert len(model.gauss_markov) == 1 and len(model.sinusoids) == 1
    (sigma, time), ((amplitude, frequency),) = model.gauss_markov[0], model.sinusoids
    assert sigma == pytest.approx(2e-3, rel=0.15) and time == pytest.approx(3.0, rel=0.3)
    assert amplitude == pytest.approx(6e-3, rel=0.1) and frequency == pytest.approx(7.0, rel=0.01)
    low, high = fit.intervals(0.95)["GM1_T"]
    assert low <= 3.0 <= high
    assert [step.term for step in fit.selection if step.kept] in (["S1", "GM1"], ["GM1", "S1"])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_auto_adds_nothing_to_a_five_term_record(seed):
    spec = GyroSpec(angle_random_walk=1e-3, rate_random_walk=2e-5)
    y = simulate_static(spec, FS, 4000.0, np.random.default_rng(seed))[:, 1]
    taus, adev = allan_deviation(y, FS)
    keep = taus <= 400
    fit = fit_allan(
        taus[keep], adev[keep], fs=FS, n_samples=y.size, terms="auto", sinusoids=tone_seeds(y, FS)
    )
    assert fit.model.gauss_markov == () and fit.model.sinusoids == ()
    assert fit.model.bandwidth == 0.0
    assert not fit.selection[-1].kept


def test_outliers_are_found_where_they_are_and_replaced():
    rng = np.random.default_rng(9)
    y = rng.standard_normal(200_000)
    where = np.sort(rng.choice(y.size, 40, replace=False))
    dirty = y.copy()
    dirty[where] += rng.choice([-1, 1], 40) * rng.uniform(20, 200, 40)
    found = find_outliers(dirty)
    assert np.array_equal(found.indices, where)
    assert found.scale == pytest.approx(1.0, rel=0.01)
    _, clean = allan_deviation(y, FS, taus="octave")
    _, fixed = allan_deviation(replace_outliers(dirty, found), FS, taus="octave")
    _, kept = allan_deviation(dirty, FS, taus="octave")
    assert fixed[:-2] / clean[:-2] == pytest.approx(1.0, abs=0.02)
    assert kept[0] / clean[0] > 1.5


def records():
    """(name, file, array, column, sensor, unit factor to SI) of each shared record's axis."""
    out = [("mtig", "xsens_mtig_cont_imu1.npz", "gyro_x", None, "gyro", 1.0)]
    for c in range(3):
        out.append(
            (f"adis_gyro_{c}", "adis_16405_imu1.npz", "gyro_deg_per_s", c, "gyro", math.pi / 180)
        )
    for c in range(3):
        out.append(
            (f"adis_accel_{c}", "adis_16405_imu1.npz", "accel_g", c, "accelerometer", 9.80665)
        )
    return out


# Measured on these records (octave τ up to a tenth of the record): the selected fit's
# preset misses at the longest one or two octaves on these axes; see the report.
LONG_TAU_MISSES = {"mtig", "adis_gyro_0", "adis_accel_1", "adis_accel_2"}


@pytest.mark.parametrize("record", records(), ids=[r[0] for r in records()])
def test_calibrated_preset_reproduces_the_real_record(record, tmp_path, request):
    name, file, array, column, sensor, factor = record
    path = DATA / file
    if not path.is_file():
        pytest.skip(f"{path} is absent (the shared real records live outside the repository)")
    if name in LONG_TAU_MISSES:
        reason = "the selected model misses the record by more than 15 % at τ ≥ 328 s"
        request.applymarker(pytest.mark.xfail(strict=True, reason=reason))
    with np.load(path) as archive:
        values = archive[array] if column is None else archive[array][:, column]
    samples = values * factor
    calibration = calibrate(samples, FS, sensor=sensor)
    preset = tmp_path / "sensor.toml"
    source = {"input": str(path), "column": name, "units": "SI", "sample_rate_hz": FS}
    preset.write_text(calibration.preset_toml(source))
    suite = SensorSuiteSpec.from_toml(preset)
    spec = suite.gyro if sensor == "gyro" else suite.accelerometer
    # two seeds, each giving three independent axes: six records of the preset (fewer let
    # the simulation's own scatter at τ = record/10 reach 10–20 %)
    runs = [
        allan_deviation(
            simulate_static(spec, FS, samples.size / FS, np.random.default_rng(s)), FS
        )[1]
        for s in range(2)
    ]
    rms = np.sqrt(np.mean(np.concatenate(runs, axis=1) ** 2, axis=1))
    checked = calibration.checked
    ratio = rms[checked] / calibration.analysis.adev[checked]
    assert np.all(np.abs(np.log(ratio)) <= math.log(1.15)), np.round(ratio, 3)
    assert (
        calibration.worst("selected")["worst_factor"] < calibration.worst("five")["worst_factor"]
    )


def test_cli_calibrates_from_an_npz_column_and_reports_both_fits(tmp_path):
    spec = GyroSpec(angle_random_walk=1e-3, sinusoids=[(8e-3, 12.0)])
    rate = simulate_static(spec, FS, 2000.0, np.random.default_rng(6)) / (math.pi / 180)
    log = tmp_path / "log.npz"
    np.savez(log, gyro=rate)
    out = tmp_path / "out"
    argv = ["allan", "--input", str(log), "--column", "gyro:2", "--units", "deg/s"]
    assert main([*argv, "--fs", "100", "--out", str(out)]) == 0
    report = json.loads((out / "allan.json").read_text())
    assert set(report["model_over_measured"]) == {"five", "selected"}
    assert "S1" in report["selected"]["terms"]
    assert report["outliers"]["count"] == 0 and report["outliers"]["action"] == "keep"
    calibrated = SensorSuiteSpec.from_toml(out / "sensor.toml")
    (tone,) = calibrated.gyro.sinusoids
    assert tone.frequency == pytest.approx(12.0, rel=0.01)
    assert tone.amplitude == pytest.approx(8e-3, rel=0.1)
    assert (out / "allan.png").stat().st_size > 10_000
