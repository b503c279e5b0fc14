"""Motion profiles: derivatives, analytic values, PSD shaping, determinism, CSV replay, bad input.

Every check is against something independent of the code: closed-form
waveforms, finite differences, scipy.signal.chirp / welch and the
log-log integral of the PSD table done here by numerical quadrature.
"""

from __future__ import annotations

import importlib
import inspect
import itertools
import math
import pkgutil

import numpy as np
import pytest
from scipy import integrate, signal
from scipy.interpolate import CubicSpline

from gimbal_sim import profiles, stages
from gimbal_sim.profiles import COMPONENT_TYPES, COMPONENTS, ComponentSpec, SineSpec, make_profile
from gimbal_sim.signals import AXES, CARRIER_CHANNELS, STANDARD_GRAVITY
from gimbal_sim.validation import SpecError

DEG = math.pi / 180.0


def _profile(components, channels=CARRIER_CHANNELS, batch=1, seed=0):
    profile = make_profile(components, channels)
    profile.reset(batch, np.random.default_rng(seed))
    return profile


def _five_point(f, t, h):
    """Fourth-order central difference of f at t (error ~ h⁴ f⁽⁵⁾/30)."""
    return (-f(t + 2 * h) + 8 * f(t + h) - 8 * f(t - h) + f(t - 2 * h)) / (12 * h)


# ----------------------------------------------------------- derivative consistency

DERIVATIVE_CASES = {
    "constant": ([{"type": "constant", "channel": "z", "offset": 0.3}], ()),
    "sine": (
        [
            {
                "type": "sine",
                "channel": "pitch",
                "amplitude_deg": 3,
                "frequency_hz": 7,
                "phase_deg": 40,
            }
        ],
        (),
    ),
    "multisine": (
        [
            {
                "type": "multisine",
                "channels": ["x", "y"],
                "amplitudes": [0.01, 0.002],
                "frequencies_hz": [0.7, 13.0],
                "phases": [0.1, 2.0],
            }
        ],
        (),
    ),
    "square": (
        [
            {
                "type": "square",
                "channel": "roll",
                "amplitude_deg": 1,
                "frequency_hz": 2,
                "rise_time": 0.05,
            }
        ],
        tuple(k * 0.25 + d for k in range(13) for d in (-0.025, 0.025)),
    ),
    "bumps_periodic": (
        [
            {
                "type": "bumps",
                "channel": "z",
                "amplitude": 0.02,
                "duration": 0.2,
                "period": 0.7,
                "start": 0.3,
            }
        ],
        tuple(0.3 + k * 0.7 + d for k in range(5) for d in (0.0, 0.2)),
    ),
    "bumps_times": (
        [
            {
                "type": "bumps",
                "channel": "yaw",
                "amplitude_deg": 5,
                "duration": 0.3,
                "times": [0.1, 0.5, 1.4],
            }
        ],
        (0.1, 0.4, 0.5, 0.8, 1.4, 1.7),
    ),
    "chirp_linear": (
        [
            {
                "type": "chirp",
                "channel": "pitch",
                "amplitude_deg": 1,
                "start_frequency_hz": 1,
                "end_frequency_hz": 30,
                "duration": 2,
                "phase_deg": 10,
            }
        ],
        (2.0,),
    ),
    "chirp_logarithmic": (
        [
            {
                "type": "chirp",
                "channel": "x",
                "amplitude": 0.001,
                "start_frequency_hz": 0.5,
                "end_frequency_hz": 40,
                "duration": 2,
                "method": "logarithmic",
            }
        ],
        (2.0,),
    ),
    "random_vibration_length": (
        [
            {
                "type": "random_vibration",
                "channels": ["x", "z"],
                "frequency_hz": [5, 30, 150],
                "psd_g2_per_hz": [1e-4, 1e-3, 1e-4],
                "tones": 64,
            }
        ],
        (),
    ),
    "random_vibration_angle": (
        [
            {
                "type": "random_vibration",
                "channel": "roll",
                "frequency_hz": [1, 100],
                "psd_rad2_per_s2_per_hz": [1e-5, 1e-6],
                "tones": 64,
                "amplitude_distribution": "rayleigh",
            }
        ],
        (),
    ),
}


@pytest.mark.parametrize("case", sorted(DERIVATIVE_CASES))
def test_velocity_and_acceleration_match_finite_differences(case):
    components, breakpoints = DERIVATIVE_CASES[case]
    profile = _profile(components)
    t = np.random.default_rng(1).uniform(0.0, 3.0, 400)
    if breakpoints:
        # the acceleration jumps there (by design); differences across a jump are meaningless
        t = t[np.min(np.abs(t[:, None] - np.array(breakpoints)), axis=1) > 1e-3]
    t = t[None, :]
    h = 1e-5
    pos, vel, acc = profile.evaluate(t)

    def position(x):
        return profile.evaluate(x)[0]

    def velocity(x):
        return profile.evaluate(x)[1]

    for function, numeric, analytic in (
        (pos, _five_point(position, t, h), vel),
        (vel, _five_point(velocity, t, h), acc),
    ):
        # truncation (~h⁴) relative to the derivative, plus rounding of f over h
        atol = 1e-6 * np.max(np.abs(analytic)) + 1e-14 * np.max(np.abs(function)) / h
        np.testing.assert_allclose(numeric, analytic, rtol=0, atol=atol)
    assert np.any(vel != 0) or case == "constant"


# ------------------------------------------------------------------ analytic values


def test_sine_values_in_degrees_and_phase():
    profile = _profile(
        [
            {
                "type": "sine",
                "channel": "pitch",
                "amplitude_deg": 2,
                "frequency_hz": 1.5,
                "phase_deg": 30,
            }
        ]
    )
    t = np.array([[0.0, 0.1, 1.0 / 6.0]])
    pos, vel, acc = profile.evaluate(t)
    a, w, phi = 2 * DEG, 2 * np.pi * 1.5, 30 * DEG
    pitch = CARRIER_CHANNELS.index("pitch")
    np.testing.assert_allclose(pos[0, :, pitch], a * np.sin(w * t[0] + phi), rtol=1e-14)
    np.testing.assert_allclose(vel[0, :, pitch], a * w * np.cos(w * t[0] + phi), rtol=1e-14)
    np.testing.assert_allclose(acc[0, :, pitch], -a * w**2 * np.sin(w * t[0] + phi), rtol=1e-13)
    assert pos[0, 0, pitch] == pytest.approx(1 * DEG, rel=1e-14)  # 2°·sin 30°
    others = [i for i in range(6) if i != pitch]
    assert not np.any(pos[..., others]) and not np.any(acc[..., others])


def test_multisine_constant_and_sum_on_one_channel():
    profile = _profile(
        [
            {
                "type": "multisine",
                "channel": "y",
                "amplitudes": [0.1, 0.02],
                "frequencies_hz": [1.0, 4.0],
                "phases_deg": [0, 90],
            },
            {"type": "constant", "channel": "y", "offset": -0.5},
            {"type": "sine", "channel": "y", "amplitude": 0.03, "frequency_hz": 2.0},
        ]
    )
    t = np.array([0.0, 0.125, 0.3])
    pos, vel, _ = profile.evaluate(t[None])
    expected = (
        0.1 * np.sin(2 * np.pi * t)
        + 0.02 * np.cos(8 * np.pi * t)
        - 0.5
        + 0.03 * np.sin(4 * np.pi * t)
    )
    np.testing.assert_allclose(pos[0, :, 1], expected, rtol=1e-14, atol=1e-16)
    expected_vel = (
        0.2 * np.pi * np.cos(2 * np.pi * t)
        - 0.16 * np.pi * np.sin(8 * np.pi * t)
        + 0.12 * np.pi * np.cos(4 * np.pi * t)
    )
    np.testing.assert_allclose(vel[0, :, 1], expected_vel, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("method", ["linear", "logarithmic"])
def test_chirp_matches_scipy_chirp_and_its_derivatives(method):
    f0, f1, duration, amp, phase = 0.5, 25.0, 4.0, 0.2, 0.3
    profile = _profile(
        [
            {
                "type": "chirp",
                "channel": "azimuth",
                "amplitude": amp,
                "start_frequency_hz": f0,
                "end_frequency_hz": f1,
                "duration": duration,
                "method": method,
                "phase": phase,
            }
        ],
        channels=AXES,
    )
    t = np.linspace(0.0, duration, 2001)
    pos, vel, acc = (x[0, :, 0] for x in profile.evaluate(t[None]))
    # scipy.signal.chirp is cos(θ(t) + φ_deg); sin x = cos(x − 90°)
    phase_deg = np.degrees(phase)
    sin_ref = signal.chirp(t, f0, duration, f1, method=method, phi=phase_deg - 90)
    cos_ref = signal.chirp(t, f0, duration, f1, method=method, phi=phase_deg)
    if method == "linear":
        freq = f0 + (f1 - f0) * t / duration
        dfreq = np.full_like(t, (f1 - f0) / duration)
    else:
        freq = f0 * (f1 / f0) ** (t / duration)
        dfreq = freq * np.log(f1 / f0) / duration
    np.testing.assert_allclose(pos, amp * sin_ref, atol=1e-9 * amp)
    np.testing.assert_allclose(
        vel, amp * 2 * np.pi * freq * cos_ref, atol=1e-9 * amp * 2 * np.pi * f1
    )
    expected_acc = amp * (2 * np.pi * dfreq * cos_ref - (2 * np.pi * freq) ** 2 * sin_ref)
    np.testing.assert_allclose(acc, expected_acc, atol=1e-9 * amp * (2 * np.pi * f1) ** 2)
    # after the sweep: frequency f1, phase continuous from θ(T)
    if method == "linear":
        theta_end = 2 * np.pi * (f0 + f1) / 2 * duration
    else:
        theta_end = 2 * np.pi * f0 * duration * (f1 / f0 - 1) / np.log(f1 / f0)
    delay = 0.013
    angle = theta_end + 2 * np.pi * f1 * delay + phase
    later = profile.evaluate(np.array([[duration + delay]]))
    w1 = 2 * np.pi * f1
    expected = [amp * np.sin(angle), amp * w1 * np.cos(angle), -amp * w1**2 * np.sin(angle)]
    np.testing.assert_allclose([x[0, 0, 0] for x in later], expected, rtol=1e-9, atol=1e-12)


def test_square_ideal_rate_command_and_smoothed_carrier_edges():
    ideal = _profile(
        [{"type": "square", "channel": "elevation", "amplitude_deg_per_s": 5, "frequency_hz": 1}],
        channels=AXES,
    )
    t = np.array([[0.0, 0.2, 0.49, 0.5, 0.9, 1.0, 1.3]])
    pos, vel, acc = ideal.evaluate(t)
    np.testing.assert_array_equal(pos[0, :, 1] / (5 * DEG), [1, 1, 1, -1, -1, 1, 1])
    assert not np.any(vel) and not np.any(acc) and not np.any(pos[..., 0])

    tau, amp = 0.04, 0.01
    smooth = _profile(
        [{"type": "square", "channel": "x", "amplitude": amp, "frequency_hz": 2, "rise_time": tau}]
    )
    # rising edge centred at t = 0.5 (period 0.5), falling at 0.25
    t = np.array([[0.5, 0.5 + tau / 4, 0.5 + tau / 2, 0.25, 0.1]])
    pos, vel, acc = (x[0, :, 0] for x in smooth.evaluate(t))
    np.testing.assert_allclose(pos, [0, amp * np.sin(np.pi / 4), amp, 0, amp], atol=1e-15)
    np.testing.assert_allclose(
        vel,
        [amp * np.pi / tau, amp * np.pi / tau * np.cos(np.pi / 4), 0, -amp * np.pi / tau, 0],
        rtol=1e-9,
        atol=1e-12,
    )
    assert acc[1] == pytest.approx(-amp * (np.pi / tau) ** 2 * np.sin(np.pi / 4), rel=1e-9)


def test_bumps_haversine_shape_and_timing():
    amp, width = 0.02, 0.2
    profile = _profile(
        [
            {
                "type": "bumps",
                "channel": "z",
                "amplitude": amp,
                "duration": width,
                "period": 1.0,
                "start": 0.5,
            }
        ]
    )
    t = np.array([[0.0, 0.5, 0.55, 0.6, 0.75, 1.6, 2.6]])
    pos, vel, acc = (x[0, :, 2] for x in profile.evaluate(t))
    k = 2 * np.pi / width
    np.testing.assert_allclose(pos, [0, 0, amp / 2, amp, 0, amp, amp], atol=1e-15)
    assert vel[2] == pytest.approx(amp / 2 * k, rel=1e-12)
    assert acc[1] == pytest.approx(amp / 2 * k**2, rel=1e-12)  # start of a bump
    assert acc[0] == 0 and acc[4] == 0  # before and after


# --------------------------------------------------------------- random vibration


def _table_integral(freq, psd, lo, hi):
    """∫ S df over [lo, hi] of the log-log interpolated table, by adaptive quadrature."""
    log_f, log_s = np.log(freq), np.log(psd)

    def s(f):
        return np.exp(np.interp(np.log(f), log_f, log_s)) if freq[0] <= f <= freq[-1] else 0.0

    points = [f for f in freq if lo < f < hi]
    return integrate.quad(s, lo, hi, points=points or None, limit=200, epsrel=1e-10)[0]


VIBRATION_TABLE = ([5.0, 20.0, 80.0, 200.0], [1e-4, 1e-3, 1e-3, 1e-4])


def _realised_psd(profile, derivative, channel, batch, fs, n):
    t = np.arange(n) / fs
    chunks = [
        profile.evaluate(np.broadcast_to(t[i : i + 1024], (batch, t[i : i + 1024].size)))[
            derivative
        ]
        for i in range(0, n, 1024)
    ]
    series = np.concatenate(chunks, axis=1)[..., channel]
    freq, psd = signal.welch(series, fs=fs, nperseg=4096, axis=-1)
    return freq, psd.mean(axis=0), series


@pytest.mark.parametrize(
    ("channel", "key", "derivative", "to_si", "channels"),
    [
        ("z", "psd_g2_per_hz", 2, STANDARD_GRAVITY**2, CARRIER_CHANNELS),
        ("pitch", "psd_deg2_per_s2_per_hz", 1, DEG**2, CARRIER_CHANNELS),
        ("elevation", "psd_rad2_per_s2_per_hz", 0, 1.0, AXES),
    ],
    ids=["length-acceleration", "angle-rate", "rate-command"],
)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_vibration_psd_matches_table(channel, key, derivative, to_si, channels, seed):
    """Welch PSD of the realised q (acceleration, rate or commanded rate) vs the table.

    Tolerance: each of 8 log bands (5–200 Hz, ~25 tones each) within 10 %, total
    variance within 1 %, under 0.1 % of the power outside the table. Worst seen
    on seeds 0–9: band 4.3 %, total 0.12 %, outside 4e-6.
    """
    freq_table, psd_table = VIBRATION_TABLE
    profile = _profile(
        [
            {
                "type": "random_vibration",
                "channel": channel,
                "frequency_hz": freq_table,
                key: psd_table,
                "tones": 200,
            }
        ],
        channels=channels,
        seed=seed,
    )
    index = channels.index(channel)
    fs, n = 1000.0, 2**16
    freq, psd, series = _realised_psd(profile, derivative, index, 1, fs, n)
    psd /= to_si
    df = freq[1] - freq[0]
    edges = np.geomspace(5.0, 200.0, 9)
    for lo, hi in itertools.pairwise(edges):
        band = (freq >= lo) & (freq < hi)
        expected = _table_integral(freq_table, psd_table, lo, hi)
        assert psd[band].sum() * df == pytest.approx(expected, rel=0.10), (lo, hi)
    total = _table_integral(freq_table, psd_table, 5.0, 200.0)
    assert np.var(series) / to_si == pytest.approx(total, rel=0.01)
    outside = (freq < 4.0) | (freq > 250.0)
    assert psd[outside].sum() * df < 0.001 * total


def test_rayleigh_amplitudes_give_the_table_on_average():
    """Rayleigh amplitudes: each realisation's band power scatters (χ² with 2 dof per
    tone); the mean over 32 realisations is within 15 % per band (worst on seeds 0–9: 8.7 %)."""
    freq_table, psd_table = VIBRATION_TABLE
    profile = _profile(
        [
            {
                "type": "random_vibration",
                "channel": "x",
                "frequency_hz": freq_table,
                "psd_g2_per_hz": psd_table,
                "amplitude_distribution": "rayleigh",
            }
        ],
        batch=32,
    )
    freq, psd, _ = _realised_psd(profile, 2, 0, 32, 1000.0, 2**13)
    psd /= STANDARD_GRAVITY**2
    df = freq[1] - freq[0]
    edges = np.geomspace(5.0, 200.0, 5)
    for lo, hi in itertools.pairwise(edges):
        band = (freq >= lo) & (freq < hi)
        expected = _table_integral(freq_table, psd_table, lo, hi)
        assert psd[band].sum() * df == pytest.approx(expected, rel=0.15), (lo, hi)


VIBRATION = [
    {
        "type": "random_vibration",
        "channels": ["x", "y"],
        "frequency_hz": [2, 50],
        "psd_g2_per_hz": [1e-3, 1e-3],
        "tones": 50,
        "amplitude_distribution": "rayleigh",
    },
    {
        "type": "random_vibration",
        "channel": "yaw",
        "frequency_hz": [1, 10],
        "psd_rad2_per_s2_per_hz": [1e-4, 1e-5],
        "tones": 30,
    },
]


def test_random_vibration_seed_determinism():
    t = np.tile(np.linspace(0, 2, 50), (4, 1))
    first = _profile(VIBRATION, batch=4, seed=7).evaluate(t)
    again = _profile(VIBRATION, batch=4, seed=7).evaluate(t)
    other = _profile(VIBRATION, batch=4, seed=8).evaluate(t)
    for a, b, c in zip(first, again, other, strict=True):
        np.testing.assert_array_equal(a, b)
        assert np.all(np.any(a[..., [0, 1, 5]] != c[..., [0, 1, 5]], axis=1))
    # batch elements and channels are independent realisations
    pos = first[0][:, 1:, [0, 1, 5]]
    assert np.all(pos[0] != pos[1]) and np.all(pos[0, :, 0] != pos[0, :, 1])


def test_partial_reset_changes_only_the_reset_elements():
    profile = _profile(VIBRATION, batch=5, seed=3)
    t = np.tile(np.linspace(0.1, 1, 20), (5, 1))
    before = profile.evaluate(t)
    profile.reset(5, np.random.default_rng(99), indices=np.array([1, 3]))
    after = profile.evaluate(t)
    for b, a in zip(before, after, strict=True):
        np.testing.assert_array_equal(a[[0, 2, 4]], b[[0, 2, 4]])
        assert np.all(np.any(a[[1, 3]][..., [0, 1, 5]] != b[[1, 3]][..., [0, 1, 5]], axis=1))
    with pytest.raises(SpecError, match="indices"):
        profile.reset(5, np.random.default_rng(0), indices=np.array([5]))
    with pytest.raises(SpecError, match="batch = 6"):
        profile.reset(6, np.random.default_rng(0), indices=np.array([0]))


def test_partial_reset_of_one_gimbal_gives_the_single_gimbal_realisation():
    """Per-gimbal random streams: restarting gimbal i of B alone with a generator gives
    it, bit for bit, the realisation a one-gimbal profile gets from the same generator."""
    components = [
        *VIBRATION,
        {"type": "sine", "channel": "z", "amplitude": 0.1, "frequency_hz": 3},
    ]
    t = np.linspace(0.0, 2.0, 50)
    single = _profile(components, seed=11)
    assert isinstance(single, stages.Profile)
    expected = single.evaluate(t[None])
    batch = 4
    profile = _profile(components, batch=batch, seed=3)
    for i in range(batch):
        profile.reset(batch, np.random.default_rng(11), indices=np.array([i]))
        for got, want in zip(profile.evaluate(np.tile(t, (batch, 1))), expected, strict=True):
            np.testing.assert_array_equal(got[i], want[0])


def test_every_component_spec_is_registered():
    """A spec class missing from the registry would be unreachable from a TOML table."""
    defined = {
        cls
        for info in pkgutil.iter_modules(profiles.__path__, "gimbal_sim.profiles.")
        for cls in vars(importlib.import_module(info.name)).values()
        if isinstance(cls, type) and issubclass(cls, ComponentSpec) and not inspect.isabstract(cls)
    }
    assert defined == set(COMPONENTS)
    assert COMPONENT_TYPES == {cls.type: cls for cls in COMPONENTS}
    assert {cls.__name__ for cls in COMPONENTS} <= set(profiles.__all__)  # and exported


# ---------------------------------------------------------------------- CSV replay


def _write(path, text):
    path.write_text(text)
    return str(path)


def test_csv_replay_reproduces_samples_and_spline_derivatives(tmp_path):
    rng = np.random.default_rng(5)
    time = 10.0 + np.cumsum(rng.uniform(0.005, 0.02, 40))  # recorded clock, not from 0
    roll_deg = rng.normal(0, 2, 40)
    x_mm = rng.normal(0, 5, 40)
    pitch = rng.normal(0, 0.01, 40)
    lines = ["time_s,roll_deg,x (mm),pitch"] + [
        f"{a},{b},{c},{d}" for a, b, c, d in zip(time, roll_deg, x_mm, pitch, strict=True)
    ]
    path = _write(tmp_path / "motion.csv", "\n".join(lines) + "\n")
    profile = _profile([{"type": "csv", "path": path}])
    t = time - time[0]
    pos, vel, acc = profile.evaluate(t[None])
    roll, x, p = (CARRIER_CHANNELS.index(c) for c in ("roll", "x", "pitch"))
    np.testing.assert_array_equal(pos[0, :, roll], roll_deg * (np.pi / 180))
    np.testing.assert_array_equal(pos[0, :, x], x_mm * 1e-3)
    np.testing.assert_array_equal(pos[0, :, p], pitch)
    assert not np.any(pos[0, :, [1, 2, 5]])
    # between samples: scipy's not-a-knot spline and its derivatives
    spline = CubicSpline(t, np.radians(roll_deg))
    mid = (t[:-1] + t[1:]) / 2
    pos, vel, acc = (q[0, :, roll] for q in profile.evaluate(mid[None]))
    np.testing.assert_allclose(pos, spline(mid), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(vel, spline(mid, 1), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(acc, spline(mid, 2), rtol=1e-10, atol=1e-10)
    # outside the recording the end samples are held, at rest
    pos, vel, acc = profile.evaluate(np.array([[t[-1] + 1.0]]))
    assert pos[0, 0, roll] == np.radians(roll_deg[-1]) and vel[0, 0, roll] == 0 == acc[0, 0, roll]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("time,roll,speed\n0,1,2\n1,2,3\n", "column 'speed' is not recognised"),
        ("time,x_deg\n0,1\n1,2\n", "column 'x_deg' is not recognised"),
        ("time,azimuth\n0,1\n1,2\n", "column 'azimuth' is not recognised"),
        ("roll,time\n0,1\n1,2\n", "first column, and only it, must be the time"),
        ("time,roll,roll_deg\n0,1,2\n1,2,3\n", r"repeat \['roll'\]"),
        ("time,roll\n0,1\n0.5,2\n0.4,3\n", r"not strictly increasing: line 4 \(time 0.4 s\)"),
        ("time,roll\n0,1\n1,nan\n2,\n3,4\n4,x\n", r"3 row\(s\) with missing.*line\(s\) 3, 4, 6"),
        ("time,roll\n0,1,5\n1,2\n", "line 2 has 3 fields"),
        ("time,roll\n0,1\n", "at least 2"),
        ("", "empty"),
    ],
)
def test_csv_replay_refuses_bad_files(tmp_path, text, message):
    path = _write(tmp_path / "bad.csv", text)
    with pytest.raises(SpecError, match=message):
        make_profile([{"type": "csv", "path": path}], CARRIER_CHANNELS)


def test_csv_replay_missing_file_and_channel_outside_profile(tmp_path):
    with pytest.raises(SpecError, match="cannot be read"):
        make_profile([{"type": "csv", "path": str(tmp_path / "nope.csv")}], CARRIER_CHANNELS)
    path = _write(tmp_path / "m.csv", "time,yaw_deg\n0,1\n1,2\n")
    with pytest.raises(SpecError, match=r"\['yaw'\] not in this profile"):
        make_profile([{"type": "csv", "path": "m.csv"}], ("roll", "pitch"), base_dir=tmp_path)
    assert make_profile([{"type": "csv", "path": "m.csv"}], CARRIER_CHANNELS, tmp_path)
    assert path


# ------------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    ("component", "message"),
    [
        (
            {"type": "sinus", "channel": "x"},
            r"type = 'sinus' is not recognised; allowed: .*'sine'",
        ),
        ({"channel": "x"}, r"type = None is not recognised"),
        (
            {"type": "sine", "channel": "heave", "amplitude": 1, "frequency_hz": 1},
            r"channel = 'heave' is not recognised; allowed: 'x'",
        ),
        (
            {"type": "sine", "channel": 5, "amplitude": 1, "frequency_hz": 1},
            r"channels = 5 is not a channel name or a list of them",
        ),
        (
            {"type": "sine", "channel": "x", "amplitude": 1, "frequency_hz": -1},
            r"frequency_hz = -1.0 is not positive",
        ),
        (
            {"type": "sine", "channel": "x", "amplitude": -1, "frequency_hz": 1},
            r"amplitude = -1.0 is negative",
        ),
        (
            {"type": "sine", "channel": "pitch", "amplitude_deg": -2, "frequency_hz": 1},
            r"amplitude = -0.0349.* is negative.*amplitude_deg = -2",
        ),
        (
            {"type": "sine", "channel": "x", "amplitude_deg": 1, "frequency_hz": 1},
            r"amplitude_deg = 1 does not fit length channels; allowed: amplitude$",
        ),
        (
            {"type": "sine", "channel": "x", "amplitude": "big", "frequency_hz": 1},
            r"amplitude = 'big' is not a number",
        ),
        (
            {"type": "sine", "channel": "x", "amplitude": float("nan"), "frequency_hz": 1},
            r"amplitude = nan is not finite",
        ),
        (
            {"type": "sine", "channel": "x", "amplitude": 1, "frequency_hz": 1, "freq": 2},
            r"unknown key\(s\) freq for SineSpec",
        ),
        (
            {"type": "sine", "channels": ["x", "pitch"], "amplitude": 1, "frequency_hz": 1},
            r"mixes channel kinds",
        ),
        (
            {"type": "bumps", "channel": "x", "amplitude": 1, "duration": -0.1, "period": 1},
            r"duration = -0.1 is not positive",
        ),
        (
            {"type": "bumps", "channel": "x", "amplitude": 1, "duration": 0.5, "period": 0.2},
            r"period = 0.2 is shorter than duration",
        ),
        (
            {"type": "bumps", "channel": "x", "amplitude": 1, "duration": 0.5, "times": [0, 0.3]},
            r"times\[1\] = 0.3 starts less than duration",
        ),
        (
            {
                "type": "chirp",
                "channel": "x",
                "amplitude": 1,
                "start_frequency_hz": 0,
                "end_frequency_hz": 5,
                "duration": 1,
                "method": "logarithmic",
            },
            r"start_frequency_hz = 0.0 is not allowed; allowed: > 0 for a logarithmic",
        ),
        (
            {
                "type": "chirp",
                "channel": "x",
                "amplitude": 1,
                "start_frequency_hz": 1,
                "end_frequency_hz": 5,
                "duration": 1,
                "method": "cubic",
            },
            r"method = 'cubic' is not recognised; allowed: 'linear', 'logarithmic'",
        ),
        (
            {"type": "square", "channel": "roll", "amplitude": 1, "frequency_hz": 1},
            r"rise_time = 0 .* on angle channel",
        ),
        (
            {
                "type": "square",
                "channel": "roll",
                "amplitude": 1,
                "frequency_hz": 1,
                "rise_time": 0.6,
            },
            r"rise_time = 0.6 is outside the allowed range \[0, 0.5\]",
        ),
        (
            {"type": "random_vibration", "channel": "z", "frequency_hz": [5, 50], "psd": [1, 1]},
            r"psd = \[1, 1\] does not fit length channels; allowed: psd_g2_per_hz",
        ),
        (
            {
                "type": "random_vibration",
                "channel": "z",
                "frequency_hz": [50, 5],
                "psd_g2_per_hz": [1, 1],
            },
            r"frequency_hz = \(50.0, 5.0\) must be positive and strictly",
        ),
        (
            {
                "type": "random_vibration",
                "channel": "z",
                "frequency_hz": [5, 50],
                "psd_g2_per_hz": [1, 0],
            },
            r"psd = .* has a value ≤ 0",
        ),
        (
            {
                "type": "random_vibration",
                "channel": "z",
                "frequency_hz": [5, 50],
                "psd_g2_per_hz": [1, 1],
                "tones": 0,
            },
            r"tones = 0 is outside the allowed range",
        ),
        (
            {
                "type": "random_vibration",
                "channel": "z",
                "frequency_hz": [5, 50],
                "psd_g2_per_hz": [1, 1],
                "amplitude_distribution": "normal",
            },
            r"amplitude_distribution = 'normal' is not recognised; allowed: 'fixed', 'rayleigh'",
        ),
        (
            {"type": "multisine", "channel": "z", "amplitudes": [1, 2], "frequencies_hz": [1]},
            r"amplitudes has 2 and frequencies_hz 1 entries",
        ),
    ],
)
def test_bad_component_is_refused_with_key_and_value(component, message):
    with pytest.raises(SpecError, match=message):
        make_profile([component], CARRIER_CHANNELS)


def test_bad_profile_use_is_refused():
    with pytest.raises(SpecError, match=r"\['pitch'\] not in this profile; allowed: azimuth"):
        make_profile([SineSpec(channels="pitch", amplitude=1, frequency_hz=1)], AXES)
    with pytest.raises(SpecError, match="names a channel twice"):
        make_profile([], ("x", "x"))
    profile = make_profile([{"type": "constant", "channel": "x", "offset": 1}], CARRIER_CHANNELS)
    with pytest.raises(RuntimeError, match="before reset"):
        profile.evaluate(np.zeros(1))
    profile.reset(2, np.random.default_rng(0))
    with pytest.raises(SpecError, match=r"time has shape \(3,\); expected \(2,\)"):
        profile.evaluate(np.zeros(3))
    with pytest.raises(SpecError, match="time holds a non-finite value"):
        profile.evaluate(np.array([0.0, np.inf]))
