"""The Allan log reader and report builders used from Python, without the command line.

A log the test writes (CSV, NPY, NPZ) is read back and compared with the values
written, converted by the unit's own factor; the reports' numbers are checked
against allantools (the curve) and the coefficients the records were made with.
"""

from __future__ import annotations

import json
import math
import re

import allantools
import numpy as np
import pytest

from gimbal_sim.allan import (
    LOG_UNITS,
    RATE_KEY,
    ArgumentNames,
    allan_report,
    analyse,
    calibrate,
    calibration_report,
    calibration_summary,
    coefficient_table,
    preset_table,
    read_log,
    report_json,
    simulate_preset,
)
from gimbal_sim.sensors import GyroSpec, simulate_static
from gimbal_sim.validation import SpecError

FS = 100.0
ARW = 2e-3  # rad/√s
G = 9.80665  # m/s² per g (standard gravity, by definition)


@pytest.fixture(scope="module")
def rate_deg() -> np.ndarray:
    """A static white-noise gyro record (°/s), three axes."""
    spec = GyroSpec(angle_random_walk=ARW)
    return np.degrees(simulate_static(spec, FS, 1000.0, np.random.default_rng(7)))


def test_a_csv_column_is_read_in_si_with_the_given_unit_and_rate(tmp_path, rate_deg):
    path = tmp_path / "log.csv"
    t = np.arange(rate_deg.shape[0]) / FS
    np.savetxt(path, np.c_[t, rate_deg[:, 1]], delimiter=",", header="t,gy", comments="")
    log = read_log(path, column="gy", unit="deg/s", rate=FS)
    np.testing.assert_allclose(log.samples, np.radians(rate_deg[:, 1]), rtol=1e-12)
    assert (log.rate, log.unit, log.unit_from, log.rate_from) == (FS, "deg_per_s", "unit", "rate")
    by_index = read_log(path, column=1, unit="deg_per_s", rate=FS)
    assert by_index.column == "gy" and np.array_equal(by_index.samples, log.samples)
    assert log.source() == {
        "input": str(path),
        "column": "gy",
        "units": "deg_per_s",
        "units_from": "unit",
        "sample_rate_hz": FS,
        "sample_rate_from": "rate",
    }


def test_an_npz_states_its_unit_and_rate(tmp_path, rate_deg):
    path = tmp_path / "log.npz"
    np.savez(path, gyro_deg_per_s=rate_deg, fs_hz=np.float64(FS))
    log = read_log(path, column="gyro_deg_per_s:2")
    np.testing.assert_allclose(log.samples, np.radians(rate_deg[:, 2]), rtol=1e-12)
    assert (log.column, log.unit, log.unit_from) == (
        "gyro_deg_per_s:2",
        "deg_per_s",
        "column name",
    )
    assert (log.rate, log.rate_from) == (FS, RATE_KEY)


def test_an_npy_accelerometer_log_in_g(tmp_path):
    values = np.random.default_rng(1).standard_normal((500, 2)) * 1e-3
    np.save(tmp_path / "acc.npy", values)
    log = read_log(tmp_path / "acc.npy", column=0, unit="g", rate=50.0, sensor="accelerometer")
    np.testing.assert_allclose(log.samples, values[:, 0] * G, rtol=1e-12)
    assert log.unit in LOG_UNITS["accelerometer"] and log.column == "0"


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"column": "gyro_deg_per_s:0", "unit": "rad/s"}, "unit rad/s contradicts"),
        ({"column": "gyro_deg_per_s:0", "rate": 200.0}, "rate 200 Hz contradicts"),
        ({"column": "nope"}, "column 'nope' does not exist"),
        ({"column": "gyro_deg_per_s:0", "rate": -1.0}, "rate = -1.0"),
        ({"column": "gyro_deg_per_s:0", "sensor": "magnetometer"}, "sensor = 'magnetometer'"),
    ],
)
def test_a_python_call_gets_errors_naming_its_parameters(tmp_path, rate_deg, kwargs, named):
    path = tmp_path / "log.npz"
    np.savez(path, gyro_deg_per_s=rate_deg[:200], fs_hz=np.float64(FS))
    with pytest.raises(SpecError, match=re.escape(named)):
        read_log(path, **kwargs)


def test_errors_name_the_arguments_as_the_caller_spells_them(tmp_path, rate_deg):
    np.savez(tmp_path / "plain.npz", gx=rate_deg[:200, 0])
    with pytest.raises(SpecError, match=r"^unit is required: .*'gx'"):
        read_log(tmp_path / "plain.npz", rate=FS)
    flags = ArgumentNames(unit="--units", rate="--fs", path="--input")
    with pytest.raises(SpecError, match=r"^--fs \(the log's sample rate, Hz\) is required with "):
        read_log(tmp_path / "plain.npz", unit="dps", names=flags)
    with pytest.raises(SpecError, match=r"^path '.*missing.csv' does not exist"):
        read_log(tmp_path / "missing.csv", column="gx")


def test_a_preset_report_against_allantools_and_the_injected_noise():
    """paper-sim's gyro: white noise of variance 1 (deg/s)² per sample at 1 kHz, i.e.
    N = 1/√1000 °/√s = 60/√1000 °/√h, plus a constant bias the Allan variance ignores."""
    record = simulate_preset("paper-sim", duration=60.0, rng=np.random.default_rng(0))
    assert record.samples.shape == (60_000, 3) and record.rate == 1000.0
    analyses = dict(zip("xyz", analyse(record.samples, record.rate), strict=True))
    report = json.loads(
        report_json(allan_report("gyro", record.source, analyses, record.injected))
    )
    arw = 60 / math.sqrt(1000)
    assert report["injected"]["arw_deg_per_sqrt_h"] == pytest.approx(arw, rel=1e-12)
    taus = np.array(report["curve"]["taus_s"])
    for j, axis in enumerate("xyz"):
        expected = allantools.oadev(
            record.samples[:, j], rate=record.rate, data_type="freq", taus=taus
        )
        np.testing.assert_allclose(expected[0], taus, rtol=1e-12)
        np.testing.assert_allclose(report["curve"][axis]["adev"], expected[1], rtol=1e-9)
        ratio = report["recovered_over_injected"][axis]["arw_deg_per_sqrt_h"]
        assert ratio == pytest.approx(1.0, abs=0.05)
        low = report["recovered_low"][axis]["arw_deg_per_sqrt_h"]
        high = report["recovered_high"][axis]["arw_deg_per_sqrt_h"]
        assert report["injected_inside"][axis]["arw_deg_per_sqrt_h"] == (low <= arw <= high)
    # the printed table holds the report's numbers, four digits
    table = coefficient_table("gyro", record.source, analyses, record.injected)
    for axis in "xyz":
        row = next(r for r in table.splitlines() if r.startswith(f"{axis} ") and "arw" in r)
        recovered = report["recovered"][axis]["arw_deg_per_sqrt_h"]
        assert float(row.split()[3]) == pytest.approx(recovered, rel=5e-4)


def test_report_json_is_strict_json_with_null_for_nan_and_inf():
    text = report_json({"a": math.nan, "b": [math.inf, 1.5, (-math.inf,)], "c": {"d": 2}})
    assert json.loads(text) == {"a": None, "b": [None, 1.5, [None]], "c": {"d": 2}}
    assert text.endswith("\n")


def test_a_calibration_report_from_a_log_read_in_python(tmp_path, rate_deg):
    np.savez(tmp_path / "log.npz", gyro_deg_per_s=rate_deg, fs_hz=np.float64(FS))
    log = read_log(tmp_path / "log.npz", column="gyro_deg_per_s:0")
    calibration = calibrate(log.samples, log.rate, sensor=log.sensor, terms="five")
    report = json.loads(report_json(calibration_report(calibration, log.source())))
    assert report["source"] == log.source()
    arw = ARW * 180 / math.pi * 60  # rad/√s → °/√h
    assert report["recovered"]["gyro_deg_per_s:0"]["arw_deg_per_sqrt_h"] == pytest.approx(
        arw, rel=0.05
    )
    assert report["preset_terms"] == calibration.preset_terms()
    assert report["outliers"]["action"] == "keep"
    assert report["checked_tau_max_s"] <= rate_deg.shape[0] / FS / 10
    assert "selected" not in report  # five terms only
    assert "arw_deg_per_sqrt_h" in preset_table(calibration, log.source())
    assert calibration_summary(calibration).splitlines()[-1] == (
        f"outliers: {calibration.outliers.indices.size} (keep)"
    )
