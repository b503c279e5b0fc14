"""Standard base-motion environments reproduce their PSD tables and Grms."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, signal

from gimbal_sim.profiles import make_profile
from gimbal_sim.profiles.standards import (
    ISO_8608_CLASSES,
    AnalyticParameters,
    analytic_psd,
    environment_table,
)
from gimbal_sim.scenario.loader import load_scenario
from gimbal_sim.signals import CARRIER_CHANNELS
from gimbal_sim.validation import SpecError

G = 9.80665


def realize(channel, environment, duration, dt, batch=2, **kw):
    """The profile's acceleration (angle channels: angular rate) on ``channel``, (B, T)."""
    profile = make_profile(
        [{"type": "standard_vibration", "channel": channel, "environment": environment, **kw}],
        CARRIER_CHANNELS,
    )
    profile.reset(batch, np.random.default_rng(1))
    t = np.arange(0.0, duration, dt)
    i = CARRIER_CHANNELS.index(channel)
    derivative = 1 if channel in ("roll", "pitch", "yaw") else 2
    chunks = [  # in stretches: a tone table over the whole record would take GBs
        profile.evaluate(np.broadcast_to(part, (batch, part.size)))[derivative][..., i]
        for part in np.array_split(t, max(1, t.size // 2000))
    ]
    return np.concatenate(chunks, axis=1)


def rms(x):
    return np.sqrt(np.mean(x**2, axis=-1))


def power(function, low, high):
    """∫ function df over [low, high] (scipy quad)."""
    return integrate.quad(function, low, high, limit=400)[0]


def table(f, psd):
    """The log-log interpolation of a PSD table, as a function of frequency."""
    return lambda x: np.exp(np.interp(np.log(x), np.log(f), np.log(psd)))


def test_truck_reproduces_mil_std_810h_table_and_its_1_04_grms():
    f, psd = environment_table("truck")
    by_table = np.sqrt(power(table(f, psd), 10, 40) + power(table(f, psd), 40, 500))
    assert by_table / G == pytest.approx(1.04, rel=0.01)  # the standard's Grms
    accel = realize("z", "truck", 20.0, 1 / 1200, batch=1, tones=400)
    np.testing.assert_allclose(rms(accel) / G, 1.04, rtol=0.01)
    # the realized PSD over each table segment: the table's power there
    freq, realized = signal.periodogram(accel, fs=1200.0, window="boxcar")
    for low, high in ((10.0, 40.0), (40.0, 500.0)):
        band = (freq >= low) & (freq < high)
        measured = realized[:, band].sum(axis=1) * (freq[1] - freq[0])
        np.testing.assert_allclose(measured, power(table(f, psd), low, high), rtol=0.01)


def test_helicopter_sine_on_random_grms():
    accel = realize("z", "helicopter", 20.0, 1 / 1200)
    floor = 0.001 * (500 - 10)  # g², flat floor
    sines = (0.5**2 + 0.3**2 + 0.2**2 + 0.1**2) / 2  # g², peaks' mean squares
    np.testing.assert_allclose(rms(accel) / G, np.sqrt(floor + sines), rtol=0.01)
    freq, realized = signal.periodogram(accel[0], fs=1200.0, window="boxcar")
    line = np.argmin(np.abs(freq - 17.2))
    assert realized[line - 2 : line + 3].sum() * (freq[1] - freq[0]) == pytest.approx(
        (0.5 * G) ** 2 / 2, rel=0.05
    )


def test_pierson_moskowitz_gives_the_significant_wave_height_and_the_ship_rolls_as_its_psd():
    p = AnalyticParameters()
    # the wave spectrum itself: m0 = Hs²/16 (Hs = 4√m0), the definition of Hs
    hs, wp = p.significant_wave_height, 0.40 * np.sqrt(G / p.significant_wave_height)
    wave = lambda w: 5 / 16 * hs**2 * wp**4 * w**-5 * np.exp(-1.25 * (wp / w) ** 4)  # noqa: E731
    assert integrate.quad(wave, 0.05, 20)[0] == pytest.approx(hs**2 / 16, rel=0.01)
    f, _ = environment_table("ship")
    rate = realize("roll", "ship", 4000.0, 0.05, batch=1)
    expected = power(lambda x: analytic_psd("ship", x, p) * (2 * np.pi * x) ** 2, f[0], f[-1])
    np.testing.assert_allclose(rms(rate), np.sqrt(expected), rtol=0.01)


def test_road_on_iso_8608_class_c_with_a_lever_arm():
    p = AnalyticParameters()
    assert ISO_8608_CLASSES["A"] == pytest.approx(16e-6) and ISO_8608_CLASSES["C"] == 256e-6
    accel = realize("z", "road", 200.0, 1 / 200, batch=1)
    expected = power(lambda x: analytic_psd("road", x, p), 0.5, 50)
    np.testing.assert_allclose(rms(accel), np.sqrt(expected), rtol=0.01)
    # on pitch with a 2 m lever arm: angular acceleration a/r, so rate PSD S_a/(2πf r)²
    rate = realize("pitch", "road", 200.0, 1 / 200, batch=1, lever_arm=2.0)
    expected = power(lambda x: analytic_psd("road", x, p) / (2 * np.pi * x * 2.0) ** 2, 0.5, 50)
    np.testing.assert_allclose(rms(rate), np.sqrt(expected), rtol=0.01)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"environment": "tank"}, "environment = 'tank'"),
        ({"environment": "ship", "channel": "z"}, "angle spectrum"),
        ({"environment": "road", "road_class": "Z"}, "road_class = 'Z'"),
        ({"environment": "truck", "lever_arm": 0.0}, "lever_arm = 0.0"),
    ],
)
def test_bad_environment_tables_are_refused(kw, match):
    with pytest.raises(SpecError, match=match):
        make_profile([{"type": "standard_vibration", "channel": "pitch", **kw}], CARRIER_CHANNELS)


@pytest.mark.parametrize("name", ["truck", "helicopter", "ship", "road"])
def test_environment_scenarios_load_with_their_ids(name):
    import gymnasium

    import gimbal_sim  # noqa: F401

    assert load_scenario(name).carrier
    assert f"gimbal_sim/{name.capitalize()}-v0" in gymnasium.registry
