"""``gimbal-sim allan --input``: nothing assumed about a log, and it prints what it wrote.

A log's unit comes from ``--units`` or the column's name (``gyro_deg_per_s``),
its rate from ``--fs`` or an NPZ's ``fs_hz``; a log that states neither needs
the flag, and a flag that contradicts the file is refused, naming both. The
printed table is checked against the sensor.toml written beside it.
"""

from __future__ import annotations

import json
import math
import os
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from gimbal_sim.cli import main
from gimbal_sim.sensors import GyroSpec, simulate_static

FS = 100.0
ARW = 0.3  # °/√h
DATA = Path(
    os.environ.get(
        "GIMBAL_SIM_IMUDATA", Path(__file__).resolve().parents[3] / "shared" / "data" / "imudata"
    )
)


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> Path:
    """A static gyro log in °/s, named as the shared ADIS record names its arrays."""
    spec = GyroSpec(angle_random_walk=ARW * math.pi / 180 / 60)
    rate = simulate_static(spec, FS, 1000.0, np.random.default_rng(3)) * 180 / math.pi
    path = tmp_path_factory.mktemp("log") / "adis_like.npz"
    accel = np.random.default_rng(4).standard_normal(rate.shape)
    np.savez(path, gyro_deg_per_s=rate, accel_g=accel, fs_hz=np.float64(FS))
    return path


def allan(path: Path, out: Path, *flags: str) -> tuple[int, str, str]:
    return main(["allan", "--input", str(path), "--terms", "five", "--out", str(out), *flags])


def test_the_unit_and_rate_the_file_states_are_used(log, tmp_path, capsys):
    assert allan(log, tmp_path / "a", "--column", "gyro_deg_per_s:1") == 0
    capsys.readouterr()
    report = json.loads((tmp_path / "a" / "allan.json").read_text())
    source = report["source"]
    assert source["units"] == "deg_per_s" and source["units_from"] == "column name"
    assert source["sample_rate_hz"] == FS and source["sample_rate_from"] == "fs_hz"
    arw = tomllib.loads((tmp_path / "a" / "sensor.toml").read_text())["gyro"]
    assert arw["arw_deg_per_sqrt_h"] == pytest.approx(ARW, rel=0.05)  # the injected value
    # the same log with the flags spelled out, agreeing with the file: the same preset
    flags = ["--column", "gyro_deg_per_s:1", "--units", "dps", "--fs", "100"]
    assert allan(log, tmp_path / "b", *flags) == 0
    assert (tmp_path / "b" / "sensor.toml").read_text().splitlines()[2:] == (
        (tmp_path / "a" / "sensor.toml").read_text().splitlines()[2:]
    )


@pytest.mark.parametrize(
    ("flags", "named"),
    [
        (["--column", "gyro_deg_per_s:1", "--units", "rad/s"], ["--units rad/s", "deg_per_s"]),
        (["--column", "gyro_deg_per_s:1", "--fs", "200"], ["--fs 200 Hz", "fs_hz = 100 Hz"]),
        ([], ["--column", "gyro_deg_per_s, accel_g"]),
        (["--column", "gyro_deg_per_s"], ["--column gyro_deg_per_s:INDEX"]),
        (["--column", "accel_g:0"], ["--sensor accelerometer"]),
    ],
)
def test_a_flag_the_file_contradicts_or_needs_is_named(log, tmp_path, capsys, flags, named):
    assert allan(log, tmp_path / "o", *flags) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "None" not in err, err
    assert all(n in err for n in named), err
    assert not (tmp_path / "o").exists()


def test_a_log_that_states_no_unit_or_rate_needs_the_flags(tmp_path, capsys):
    rate = np.random.default_rng(0).standard_normal(4000)
    np.savez(tmp_path / "plain.npz", gx=rate)
    np.savetxt(tmp_path / "plain.csv", rate[:, None], header="gx", comments="")
    for path in (tmp_path / "plain.npz", tmp_path / "plain.csv"):
        column = ["--column", "gx"] if path.suffix == ".csv" else []
        assert allan(path, tmp_path / "o", *column, "--fs", "100") == 2
        err = capsys.readouterr().err
        assert "--units is required" in err and "'gx'" in err, err
        assert allan(path, tmp_path / "o", *column, "--units", "deg/s") == 2
        assert "--fs" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_the_shared_adis_record_states_its_unit_and_rate(tmp_path, capsys):
    """The real record's own keys (a cut of its rows, to stay cheap) need neither flag."""
    path = DATA / "adis_16405_imu1.npz"
    if not path.is_file():
        pytest.skip(f"{path} is absent (the shared real records live outside the repository)")
    with np.load(path) as archive:
        keys = {k: archive[k] for k in archive.files}
    cut = {k: v if v.ndim == 0 else v[:20_000] for k, v in keys.items()}
    np.savez(tmp_path / "cut.npz", **cut)
    assert allan(tmp_path / "cut.npz", tmp_path / "o", "--column", "gyro_deg_per_s:2") == 0
    source = json.loads((tmp_path / "o" / "allan.json").read_text())["source"]
    assert (source["units"], source["sample_rate_hz"]) == ("deg_per_s", float(keys["fs_hz"]))
    capsys.readouterr()


def test_the_printed_table_is_what_sensor_toml_holds(tmp_path, capsys):
    """With model selection (a Gauss–Markov term beside white noise) B, K and R are written
    as 0: the printed terms and values are the file's, not the five-term fit's."""
    spec = GyroSpec(angle_random_walk=1e-3, gauss_markov=[(2e-3, 3.0)])
    rate = simulate_static(spec, FS, 2000.0, np.random.default_rng(4))[:, 0]
    np.savez(tmp_path / "gm.npz", gyro_rad_per_s=rate, fs_hz=FS)
    out = tmp_path / "o"
    assert main(["allan", "--input", str(tmp_path / "gm.npz"), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    preset = tomllib.loads((out / "sensor.toml").read_text())["gyro"]
    header = re.search(r"terms ([^)]*)\)", printed).group(1).split(", ")
    five = {"Q": "quantization_deg", "N": "arw_deg_per_sqrt_h", "B": "bias_instability_deg_per_h"}
    five |= {"K": "rrw_deg_per_h_per_sqrt_h", "R": "rate_ramp_deg_per_h2"}
    expected = [t for t, key in five.items() if preset[key] != 0]
    expected += [f"S{j + 1}" for j in range(len(preset.get("sinusoids", [])))]
    expected += [f"GM{i + 1}" for i in range(len(preset.get("gauss_markov", [])))]
    assert sorted(header) == sorted(expected) and "GM1" in header
    assert len(expected) < 6  # some of Q, N, B, K, R are 0 in the file
    rows = {}
    for line in printed.splitlines():
        cells = line.split()
        if len(cells) >= 3 and cells[1] in five.values():
            rows[cells[1]] = float(cells[2])
    assert set(rows) == set(five.values())
    for key, value in rows.items():
        assert value == pytest.approx(preset[key], rel=1e-3, abs=0.0), key  # printed to 4 digits
