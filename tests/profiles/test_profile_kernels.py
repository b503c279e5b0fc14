"""The profiles' kernels (gimbal_sim.profiles.kernels): the waveforms against scipy.signal's,
one compiled signature for every mix of components, a batch equal to its rows alone bit
for bit, and a kernel state that stays live through partial resets."""

from __future__ import annotations

import math

import numpy as np
from scipy import signal

from gimbal_sim.profiles import make_profile
from gimbal_sim.profiles.kernels import profile_row, profile_rows
from gimbal_sim.signals import AXES, CARRIER_CHANNELS

MIXED = [
    {"type": "sine", "channel": "pitch", "amplitude_deg": 2, "frequency_hz": 1.5},
    {"type": "constant", "channels": ["roll", "yaw"], "offset_deg": 1},
    {
        "type": "square",
        "channel": "roll",
        "amplitude_deg": 1,
        "frequency_hz": 2,
        "rise_time": 0.05,
    },
    {"type": "bumps", "channel": "z", "amplitude": 0.01, "duration": 0.2, "times": [0.1, 0.6]},
    {
        "type": "chirp",
        "channel": "yaw",
        "amplitude_deg": 1,
        "start_frequency_hz": 1,
        "end_frequency_hz": 10,
        "duration": 1,
        "method": "logarithmic",
    },
    {
        "type": "random_vibration",
        "channels": ["x", "y"],
        "frequency_hz": [5, 50],
        "psd_g2_per_hz": [1e-5, 1e-5],
        "tones": 20,
    },
    {"type": "standard_vibration", "channel": "pitch", "environment": "helicopter", "tones": 10},
]


def _profile(components, channels=CARRIER_CHANNELS, batch=1, seed=0):
    profile = make_profile(components, channels)
    profile.reset(batch, np.random.default_rng(seed))
    return profile


def test_chirp_position_equals_scipy_chirp():
    """p = A sin θ(t) = A cos(θ(t) − 90°), scipy.signal.chirp's cos form, in both sweeps."""
    t = np.linspace(0.0, 2.0, 2001)
    for method in ("linear", "logarithmic"):
        spec = {
            "type": "chirp",
            "channel": "elevation",
            "amplitude": 0.3,
            "start_frequency_hz": 0.5,
            "end_frequency_hz": 20.0,
            "duration": 2.0,
            "method": method,
        }
        position = _profile([spec], AXES).evaluate(t[None])[0][0, :, 1]
        expected = 0.3 * signal.chirp(t, 0.5, 2.0, 20.0, method=method, phi=-90.0)
        np.testing.assert_allclose(position, expected, atol=1e-12)


def test_ideal_square_equals_scipy_square_off_the_edges():
    t = np.linspace(0.0, 3.0, 3001)
    spec = {"type": "square", "channel": "azimuth", "amplitude": 0.2, "frequency_hz": 1.3}
    position = _profile([spec], AXES).evaluate(t[None])[0][0, :, 0]
    phase = 2 * np.pi * 1.3 * t
    away = np.abs(np.sin(phase)) > 1e-9
    np.testing.assert_array_equal(position[away], 0.2 * signal.square(phase[away]))


def test_every_mix_of_components_is_one_compiled_signature():
    """The tagged table has one numba type: profiles of different mixes, widths and batch
    sizes share one compiled profile_rows (no specialisation per mix). Counted from the
    first evaluation on, since other tests in this process may have compiled it already."""
    signatures = None
    for components, channels, batch in (
        (MIXED, CARRIER_CHANNELS, 3),
        (MIXED[:1], CARRIER_CHANNELS, 1),
        ([], AXES, 2),
        ([{"type": "constant", "channel": "azimuth", "offset": 0.1}], AXES, 1),
    ):
        _profile(components, channels, batch).evaluate(np.zeros((batch, 4)))
        if signatures is None:
            signatures = len(profile_rows.signatures)
    assert len(profile_rows.signatures) == signatures


def test_a_batch_equals_its_rows_alone_bit_for_bit():
    """Each gimbal of a batch, given its own realisation in a profile of one, evaluates to
    the same bits: the row kernel reads nothing of other rows."""
    batch = 4
    together = _profile(MIXED, batch=batch, seed=3)
    t = np.random.default_rng(4).uniform(0.0, 2.0, (batch, 50))
    expected = together.evaluate(t)
    for b in range(batch):
        alone = _profile(MIXED, batch=1, seed=99)
        alone.kernel_state().weights[0] = together.kernel_state().weights[b]
        for got, want in zip(alone.evaluate(t[b : b + 1]), expected, strict=True):
            np.testing.assert_array_equal(got[0], want[b])


def test_the_kernel_state_is_live_through_partial_resets():
    """A state fetched once sees a partial reset's new realisation; profile_row on it
    equals the stage's own evaluate, bit for bit (the fast path's call and the stage's)."""
    profile = _profile(MIXED, batch=3, seed=5)
    state = profile.kernel_state()
    before = state.weights.copy()
    profile.reset(3, np.random.default_rng(6), np.array([1]))
    assert not np.array_equal(state.weights[1], before[1])
    np.testing.assert_array_equal(state.weights[[0, 2]], before[[0, 2]])
    t = np.array([0.37, 1.1, 2.5])
    position, velocity, acceleration = profile.evaluate(t)
    rows = [np.empty((3, len(CARRIER_CHANNELS))) for _ in range(3)]
    for b in range(3):
        profile_row(state, b, t[b], *rows)
        for got, want in zip(rows, (position, velocity, acceleration), strict=True):
            np.testing.assert_array_equal(got[b], want[b])
    assert math.isfinite(position.sum())
