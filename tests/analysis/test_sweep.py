"""Sweeps: points, batches, the table and the isolation plot against the linear model."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid

from gimbal_sim.analysis.sweep import run_sweep, sweep_points
from gimbal_sim.cli import main
from gimbal_sim.scenario.loader import load_scenario
from gimbal_sim.signals import GYRO_COLUMNS
from gimbal_sim.validation import SpecError

LINEAR_SWAY = """
description = "pitch sway, friction-free and imbalance-free gimbal, ideal sensors"
duration = 2.0
[plant.parameters]
friction = 0.0
imbalance = [0.0, 0.0, 0.0]
[sensors]
preset = "ideal"
[filter]
type = "passthrough"
[controller]
type = "pi"
[[carrier]]
type = "sine"
channel = "pitch"
amplitude_deg = 2.0
frequency_hz = 1.0
"""


@pytest.fixture
def linear_sway(tmp_path):
    path = tmp_path / "linear-sway.toml"
    path.write_text(LINEAR_SWAY)
    return path


def test_a_small_sweep_writes_the_table_and_matches_the_linear_model(linear_sway, tmp_path):
    out = tmp_path / "sweep"
    points = sweep_points({"carrier.0.frequency_hz": [0.5, 1.0, 2.0]})
    result = run_sweep(linear_sway, points, settle=1.0, out=out, progress=False)
    with (out / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [float(r["carrier.0.frequency_hz"]) for r in rows] == [0.5, 1.0, 2.0]
    assert (out / "isolation.png").stat().st_size > 10_000
    at_1hz = next(r for r in result.rows if r["carrier.0.frequency_hz"] == 1.0)
    print(
        f"1 Hz: simulated {at_1hz['isolation_db.elevation']:.2f} dB, "
        f"linear {at_1hz['linear_isolation_db.elevation']:.2f} dB"
    )
    assert at_1hz["isolation_db.elevation"] == pytest.approx(
        at_1hz["linear_isolation_db.elevation"], abs=1.0
    )
    # the jitter columns against the same run as a plain loop (ideal sensors: no draws
    # that differ), recomputed with scipy's trapezoid and numpy's std per 10 ms window
    arrays = load_scenario(linear_sway).build().run(2.0, 1, np.random.default_rng(0)).arrays
    keep = arrays["time"][0] >= 1.0
    error = arrays["true_rate"][0, keep][:, GYRO_COLUMNS] - arrays["command"][0, keep]
    angle = cumulative_trapezoid(error, arrays["time"][0, keep], axis=0, initial=0.0)
    windows = angle[: angle.shape[0] // 10 * 10].reshape(-1, 10, 2)
    expected = {
        "los_error_rms_urad": np.std(angle, axis=0) * 1e6,
        "jitter_rms_urad": np.sqrt(np.mean(np.std(windows, axis=1) ** 2, axis=0)) * 1e6,
    }
    for metric, values in expected.items():  # elevation: the axis the pitch sway turns
        assert float(rows[1][f"{metric}.elevation"]) == pytest.approx(values[1], rel=0.01)


def test_points_differing_only_in_seed_share_a_batch_and_keep_their_own_rows(linear_sway):
    points = sweep_points({"seed": [0, 1], "plant.parameters.friction": [0.0, [0.01, 0.02]]})
    result = run_sweep(linear_sway, points, max_episode_steps=200, settle=0.05, progress=False)
    assert len(result.rows) == 4
    frictionless = [r for r in result.rows if r["plant.parameters.friction"] == 0.0]
    assert {r["seed"] for r in frictionless} == {0, 1}
    assert all(r["return"] > min(x["return"] for x in result.rows) for r in frictionless)


def test_random_points_come_from_the_seed():
    a = sweep_points(
        {"filter": ["passthrough", "lowpass"]},
        {"carrier.0.amplitude_deg": (1, 3)},
        samples=3,
        seed=7,
    )
    assert a == sweep_points(
        {"filter": ["passthrough", "lowpass"]},
        {"carrier.0.amplitude_deg": (1, 3)},
        samples=3,
        seed=7,
    )
    assert len(a) == 6 and all(1 <= p["carrier.0.amplitude_deg"] <= 3 for p in a)
    with pytest.raises(SpecError, match="low < high"):
        sweep_points(random={"carrier.0.amplitude_deg": (3, 1)}, samples=2)


def test_sweep_command_line_and_bad_keys(linear_sway, tmp_path, capsys):
    out = tmp_path / "cli"
    argv = [
        "sweep",
        str(linear_sway),
        "--grid",
        "carrier.0.frequency_hz=1,2",
        "--steps",
        "300",
        "--settle",
        "0.1",
        "--out",
        str(out),
        "--quiet",
    ]
    assert main(argv) == 0
    assert (out / "results.csv").is_file() and (out / "isolation.png").is_file()
    bad = [
        "sweep",
        str(linear_sway),
        "--grid",
        "carrier.5.frequency_hz=1",
        "--steps",
        "300",
        "--out",
        str(tmp_path / "bad"),
        "--quiet",
    ]
    assert main(bad) == 2
    assert "not an index" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_isolation_figure_draws_the_model_as_a_curve_and_only_turned_axes(linear_sway):
    """Pitch swept alone: one panel (elevation; azimuth has no isolation), the legend says
    what each line is, and the model is a continuous curve equal to |ω/ω_c| evaluated here
    with NumPy from the plant's constants and the PI gains."""
    import matplotlib.pyplot as plt
    import numpy as np

    from gimbal_sim.analysis.linear import AxisModel
    from gimbal_sim.analysis.sweep import CURVE_POINTS, Sweep, isolation_figure, linear_curve
    from gimbal_sim.plant.gimbal_plant import GimbalPlant
    from gimbal_sim.scenario.loader import load_scenario

    scenario = load_scenario(linear_sway)
    curve = linear_curve(scenario)
    rows = [
        {
            "seed": 0,
            "carrier.0.frequency_hz": f,
            "isolation_db.azimuth": None,
            "isolation_db.elevation": -50.0 + f,
        }
        for f in (0.5, 1.0, 2.0)
    ]
    fig = isolation_figure(
        Sweep(["seed", "carrier.0.frequency_hz"], rows),
        "carrier.0.frequency_hz",
        "linear",
        [curve] * 3,
    )
    try:
        (panel,) = [ax for ax in fig.axes if ax.get_title()]
        assert panel.get_title() == "elevation"
        labels = panel.get_legend_handles_labels()[1]
        assert labels == ["simulated (RMS ratio)", "linear model |ω/ω_c|"]
        points, line = panel.get_lines()
        assert len(points.get_xdata()) == 3 and len(line.get_xdata()) == CURVE_POINTS
        caption = " ".join(t.get_text() for t in fig.texts)
        assert "Coulomb" in caption and "No panel for azimuth" in caption
    finally:
        plt.close(fig)

    f = np.asarray(line.get_xdata())
    model = AxisModel.of_plant(GimbalPlant(scenario.model, scenario.parameters), "elevation")
    controller = scenario.active_controller
    s = 2j * np.pi * f
    ratio = (model.rotor * s**2 + model.damping * s + model.stiffness) / (
        model.inertia * s**2
        + (model.damping + controller.kp[1]) * s
        + model.stiffness
        + controller.ki[1]
    )
    np.testing.assert_allclose(line.get_ydata(), 20 * np.log10(np.abs(ratio)), atol=1e-9)
