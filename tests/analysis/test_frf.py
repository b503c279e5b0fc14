"""Measured frequency responses against the linear model, margins, and refused input."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from gimbal_sim.analysis import linear
from gimbal_sim.analysis.frf import loop_margins, measure_frf
from gimbal_sim.analysis.frf_excitation import METHODS, FrfSpec
from gimbal_sim.cli import main
from gimbal_sim.plant.gimbal_plant import GimbalParameters
from gimbal_sim.scenario.loader import load_scenario
from gimbal_sim.validation import SpecError

pytest.importorskip("control")

LINEAR = GimbalParameters(friction=0.0, imbalance=(0.0, 0.0, 0.0))


@pytest.fixture(scope="module")
def ideal():
    """The shipped gains on ideal sensors, pass-through filter, friction and imbalance off."""
    base = load_scenario("static").with_stages(sensors="ideal", filter="passthrough")
    return dataclasses.replace(base, parameters=LINEAR)


def measure(scenario, **kw):
    kw = {"periods": 2, "settle": 0.3, **kw}
    return measure_frf(scenario, FrfSpec(**kw), np.random.default_rng(0))


def compare(result, low, high):
    keep = (result.frequency_hz >= low) & (result.frequency_hz <= high)
    ratio = result.response[keep] / result.linear[keep]
    return (
        np.abs(20 * np.log10(np.abs(ratio))).max(),
        np.abs(np.angle(ratio, deg=True)).max(),
        result.coherence[keep].min(),
    )


@pytest.fixture(scope="module")
def prbs_plant(ideal):
    return measure(ideal, injection="torque", method="prbs", max_frequency_hz=490.0)


def test_plant_frf_matches_the_axis_model_to_300_hz(prbs_plant):
    db, deg, coherence = compare(prbs_plant, 1.0, 300.0)
    print(f"plant vs AxisModel 1-300 Hz: {db:.4f} dB, {deg:.4f}°, coherence ≥ {coherence}")
    assert db < 0.5 and deg < 3.0 and coherence > 0.95


def test_measured_margins_match_the_linear_model(prbs_plant):
    margins = prbs_plant.margins
    for key, tolerance in (("crossover_hz", 1.0), ("phase_margin_deg", 3.0)):
        assert margins[key]["measured"] == pytest.approx(margins[key]["linear"], abs=tolerance)
    assert margins["gain_margin_db"]["measured"] == pytest.approx(
        margins["gain_margin_db"]["linear"], abs=1.0
    )
    # the shipped elevation loop: a crossover near its 25 Hz design, a healthy margin
    assert 20 < margins["crossover_hz"]["linear"] < 30
    assert margins["phase_margin_deg"]["linear"] > 45


@pytest.mark.parametrize("method", ["sine", "multisine", "chirp"])
def test_every_method_gives_the_same_plant_within_its_tolerance(ideal, method):
    result = measure(ideal, injection="torque", method=method, points=6, min_frequency_hz=4.0)
    db, deg, coherence = compare(result, 4.0, 300.0)
    tolerance = METHODS[method]
    assert db < tolerance and deg < 10 * tolerance and coherence > 0.95


def test_isolation_matches_linear_isolation_from_half_a_hertz_to_50(ideal):
    result = measure(
        ideal,
        injection="carrier.pitch",
        method="sine",
        min_frequency_hz=0.5,
        max_frequency_hz=50.0,
        points=6,
        amplitude=0.05,
    )
    db, _, coherence = compare(result, 0.5, 50.0)
    assert db < 1.0 and coherence > 0.95


@pytest.mark.parametrize("injection", ["command", "noise"])
def test_command_and_noise_responses_match_the_discrete_loop(ideal, injection):
    result = measure(ideal, injection=injection, method="prbs", max_frequency_hz=300.0)
    db, deg, _ = compare(result, 1.0, 300.0)
    assert db < 0.1 and deg < 1.0


def test_loop_margins_of_an_analytic_loop():
    """L = K e^{−sτ}/s: crossover ω = K, phase margin 90° − Kτ, gain margin at
    ωτ = π/2 of |L| = K/ω."""
    k, tau = 2 * np.pi * 20.0, 2e-3
    f = np.geomspace(1.0, 400.0, 3000)
    s = 2j * np.pi * f
    margins = loop_margins(f, k * np.exp(-s * tau) / s)
    assert margins["crossover_hz"] == pytest.approx(20.0, rel=1e-3)
    assert margins["phase_margin_deg"] == pytest.approx(90 - np.rad2deg(k * tau), abs=0.05)
    w180 = np.pi / (2 * tau)
    assert margins["gain_margin_db"] == pytest.approx(20 * np.log10(w180 / k), abs=0.02)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"injection": "motor"}, "injection = 'motor'"),
        ({"output": "angle"}, "output = 'angle'"),
        ({"injection": "command", "output": "controller"}, "output = 'controller'"),
        ({"min_frequency_hz": 0.0}, "min_frequency_hz = 0.0"),
        ({"min_frequency_hz": -1.0}, "min_frequency_hz = -1.0"),
        ({"method": "prbs", "injection": "carrier.pitch"}, "method = 'prbs'"),
    ],
)
def test_bad_spec_is_refused(kw, match):
    with pytest.raises(SpecError, match=match):
        FrfSpec(**kw)


def test_above_nyquist_and_saturating_amplitude_refused_before_any_run(ideal, monkeypatch):
    def no_run(*args, **kwargs):
        raise AssertionError("the loop ran")

    monkeypatch.setattr("gimbal_sim.loop.ClosedLoop.reset", no_run)
    with pytest.raises(SpecError, match="Nyquist"):
        measure(ideal, max_frequency_hz=500.0)
    with pytest.raises(SpecError, match=r"amplitude = 0\.9 .*limit"):
        measure(ideal, injection="torque", amplitude=0.9)
    with pytest.raises(SpecError, match=r"amplitude = 5\.0 .*limit"):
        measure(ideal, injection="command", amplitude=5.0)


def test_cli_writes_frf_json_bode_and_nyquist(tmp_path):
    out = tmp_path / "frf"
    status = main(
        [
            "frf",
            "static",
            "--sensors",
            "ideal",
            "--filter",
            "passthrough",
            "--set",
            "plant.parameters.friction=0",
            "--method",
            "prbs",
            "--fmin",
            "4",
            "--fmax",
            "200",
            "--periods",
            "2",
            "--settle",
            "0.1",
            "--out",
            str(out),
        ]
    )
    assert status == 0
    doc = json.loads((out / "frf.json").read_text())
    assert {"frequency_hz", "magnitude_db", "phase_deg", "coherence", "margins"} <= set(doc)
    assert set(doc["margins"]["phase_margin_deg"]) == {"measured", "linear"}
    assert (out / "bode.png").is_file() and (out / "nyquist.png").is_file()


def test_cli_unknown_set_key_fails_before_any_output(tmp_path, capsys):
    out = tmp_path / "frf"
    assert main(["frf", "static", "--set", "plant.parameters.nonsense=1", "--out", str(out)]) == 2
    assert "nonsense" in capsys.readouterr().err and not out.exists()


@pytest.mark.parametrize("physics_rate", [1000.0, 5000.0])
def test_margins_of_the_shipped_kalman_loop_on_mpu6050_sensors_match_the_model(physics_rate):
    """The gyro's and accelerometers' own low-pass (188/184 Hz) and the Kalman filter's
    steady-state row are in the linear L: measured and modelled margins agree, also where
    the sensors decimate five physics steps to each 1 kHz output (the field plant's rate;
    left out, the model gave an ideal gyro's margins there)."""
    scenario = dataclasses.replace(
        load_scenario("static"), parameters=LINEAR, physics_rate=physics_rate
    )
    result = measure(
        scenario, method="prbs", min_frequency_hz=4.0, max_frequency_hz=490.0, periods=3
    )
    margins = result.margins
    for key, tolerance in (
        ("crossover_hz", 1.0),
        ("phase_margin_deg", 3.0),
        ("gain_margin_db", 1.0),
    ):
        assert margins[key]["measured"] == pytest.approx(margins[key]["linear"], abs=tolerance)


def test_plant_frf_with_a_structural_mode_resolves_its_resonance():
    """A 150 Hz, ζ = 0.02 mode on elevation (3 kHz physics), torque → payload rate.

    The gyro sits on the load side, non-collocated with the motor: torque → load angle is
    Z/D (:mod:`gimbal_sim.analysis.linear`), which has the two-inertia resonance √(k_s J/(J_m J_l))
    and no anti-resonance (the encoder's motor-side (J_l s² + Z)/D has that dip, and frf
    has no motor-side output). So the measured rate must peak at
    :meth:`AxisModel.resonance_hz`'s resonance within max(2 %, one bin) and rise without a
    dip through its anti-resonance, the whole band matching the two-inertia model."""
    mode = dataclasses.replace(LINEAR, resonance_hz=150.0, resonance_damping=0.02)
    base = load_scenario("static").with_stages(sensors="ideal", filter="passthrough")
    scenario = dataclasses.replace(base, parameters=mode, physics_rate=3000.0)
    result = measure(scenario, injection="torque", method="prbs", max_frequency_hz=300.0)
    loop = scenario.build()
    anti, resonance = linear.AxisModel.of_plant(loop.plant, "elevation", loop.dt).resonance_hz()
    f = result.frequency_hz
    # |P|·f takes out the rigid body's 1/(J s): what is left is the mode's shape
    shape = np.abs(result.response) * f
    band = (f > 0.5 * resonance) & (f < 1.5 * resonance)
    peak = f[band][np.argmax(shape[band])]
    spacing = f[1] - f[0]
    assert abs(peak - resonance) <= max(0.02 * resonance, spacing)
    at_anti, below = (np.argmin(np.abs(f - x)) for x in (anti, 0.7 * anti))
    print(f"mode: peak {peak:.1f} Hz, resonance {resonance:.1f} Hz, anti-resonance {anti:.1f} Hz")
    assert shape[at_anti] > shape[below]
    db, deg, coherence = compare(result, 1.0, 300.0)
    assert db < 1.0 and deg < 5.0 and coherence > 0.95
