"""Noise processes of the Allan terms, generated in blocks, each row from its own generators.

A process draws a block of samples shaped (rows, n, channels) at once for
``rows`` independent rows, carrying its state between blocks in a dict of
per-row arrays (first axis = row), so that single rows can be restarted.
:class:`~gimbal_sim.sensors.stream.NoiseStream` sums processes, hands samples out a
tick (or a record) at a time and refills its buffer in whole blocks of :data:`BLOCK`
samples.

Every row has one generator per process (:func:`row_generators`). A process
draws a row's start state (its ``start``) and then, block after block, its
innovations (its ``generate``) from that row's generator alone, and
generating k blocks at once gives the same bits as k one-block calls. So a
row's samples depend only on its seeds: not on the other rows, the number of
rows, how the samples are taken, nor on when the row was (re)started.

At sample period T, with w_k independent standard normal draws:

====================  ======================================  ===================
process               sample k                                Allan variance
====================  ======================================  ===================
:class:`WhiteNoise`   σ·w_k                                   σ²T/τ
:class:`RandomWalk`   ∑_{i≤k} s·w_i                           s²τ/(3T)
:class:`FlickerNoise` a sum of Gauss–Markov processes         (2 ln 2/π)·B² over
                      spread over the band (see the class)    the band
:class:`GaussMarkov`  φ·x_{k−1} + σ√(1 − φ²)·w_k,               :func:`gauss_markov_allan_variance`
                      φ = exp(−T/T_c)
:class:`Sinusoid`     Ω₀·sin(2πf₀kT + φ), φ drawn at start     :func:`sinusoid_allan_variance`
====================  ======================================  ===================
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import cache

import numpy as np
from scipy.optimize import nnls
from scipy.signal import lfilter

BLOCK = 1024
"""Samples generated per refill; every generation is a whole number of blocks."""

FLICKER_FLOOR = 2.0 * math.log(2.0) / math.pi
"""Allan variance of flicker noise per B² (so the floor is 0.664·B)."""

COMPONENTS_PER_DECADE = 3
"""Gauss–Markov components per decade of the flicker band (floor ripple < 1 %)."""

KNOTS_PER_CORRELATION_TIME = 64
"""A slow component is drawn at least this often per correlation time, then interpolated."""

State = dict[str, np.ndarray]
Shape = tuple[int, int, int]
Generators = Sequence[np.random.Generator]
"""One generator per row."""


def row_generators(rng: np.random.Generator, rows: int, processes: int) -> np.ndarray:
    """The generators of ``rows`` rows × ``processes`` processes, seeded from ``rng``.

    Row r's process p draws from ``default_rng(s[r, p])``, with
    s = ``rng.integers(0, 2**63, size=(rows, processes))``: one draw of
    ``rows·processes`` seeds, row after row, so one row started from ``rng``
    gets the seeds of a one-row stream made from it. Each generator is its
    own (no two rows share one); SeedSequence hashing makes the streams of
    distinct seeds independent.

    Returns
    -------
    ndarray of Generator, shape (rows, processes)
    """
    seeds = rng.integers(0, 2**63, size=(rows, processes))
    generators = np.empty((rows, processes), dtype=object)
    for index, seed in np.ndenumerate(seeds):
        generators[index] = np.random.default_rng(seed)
    return generators


def row_draws(
    rngs: Generators,
    shape: tuple[int, ...],
    draw: Callable[..., object] = np.random.Generator.standard_normal,
) -> np.ndarray:
    """Draws shaped (rows, *shape): row r filled by ``draw(rngs[r], out=...)`` in C order.

    ``draw`` is a :class:`numpy.random.Generator` method that fills ``out``
    (standard normal by default, ``Generator.random`` for uniforms). Drawing k
    blocks along the first axis of ``shape`` at once gives the same numbers as
    k successive one-block draws.
    """
    out = np.empty((len(rngs), *shape))
    for row, rng in zip(out, rngs, strict=True):
        draw(rng, out=row)
    return out


class WhiteNoise:
    """Independent normal samples of standard deviation ``std``."""

    def __init__(self, std: float) -> None:
        self.std = float(std)

    def start(self, rngs: Generators, channels: int) -> State:
        """The state of ``len(rngs)`` fresh rows, drawn from their generators: none here."""
        return {}

    def generate(self, state: State, shape: Shape, rngs: Generators) -> np.ndarray:
        """``shape`` = (rows, n, channels) samples, n a whole number of blocks."""
        return self.std * row_draws(rngs, shape[1:])


class RandomWalk:
    """A random walk of steps with standard deviation ``step``: x_k = ∑_{i≤k} s·w_i.

    The walk is zero just before a row's first sample.
    """

    def __init__(self, step: float) -> None:
        self.step = float(step)

    def start(self, rngs: Generators, channels: int) -> State:
        return {"level": np.zeros((len(rngs), channels))}

    def generate(self, state: State, shape: Shape, rngs: Generators) -> np.ndarray:
        increments = self.step * row_draws(rngs, shape[1:])
        # the carried level starts the running sum, so that the sums are the same
        # floating-point additions however many blocks are generated at once
        increments[:, 0] += state["level"]
        walk = np.cumsum(increments, axis=1)
        state["level"] = walk[:, -1].copy()
        return walk


def _ar1_sum_sq(m: np.ndarray, phi: float) -> np.ndarray:
    """Variance of the sum of m consecutive samples of a unit-variance AR(1) with coefficient φ."""
    return m * (1 + phi) / (1 - phi) - 2 * phi * (1 - phi**m) / (1 - phi) ** 2


def gauss_markov_avar(taus: np.ndarray, correlation_time: float, fs: float) -> np.ndarray:
    """Allan variance of a unit-variance first-order Gauss–Markov process sampled at ``fs``.

    For an AR(1) sequence x_k = φx_{k−1} + √(1−φ²)·w_k, φ = exp(−1/(T_c f)), the
    variance of a sum of m samples is S(m) = m(1+φ)/(1−φ) − 2φ(1−φᵐ)/(1−φ)², and
    σ²(mT) = (4S(m) − S(2m))/(2m²) (the second difference of the summed
    samples, written with S).
    """
    m = np.asarray(taus, dtype=float) * fs
    phi = math.exp(-1.0 / (correlation_time * fs))
    return (4 * _ar1_sum_sq(m, phi) - _ar1_sum_sq(2 * m, phi)) / (2 * m**2)


def gauss_markov_allan_variance(
    taus: np.ndarray, sigma: float, correlation_time: float, fs: float | None = None
) -> np.ndarray:
    """Allan variance of a first-order Gauss–Markov rate of std σ and correlation time T.

    Continuous averaging (``fs`` None):

    .. math::

        \\sigma^2(\\tau) = \\sigma^2 \\left(\\frac{T}{\\tau}\\right)^2
            \\left(\\frac{2\\tau}{T} - 3 + 4e^{-\\tau/T} - e^{-2\\tau/T}\\right);

    with ``fs`` the exact value for the process sampled at ``fs`` and averaged
    over m = τ·fs samples (:func:`gauss_markov_avar`), which tends to the
    continuous one for T·fs ≫ 1. Units: σ² in (rate unit)², τ and T in s.
    """
    if fs is not None:
        return sigma**2 * gauss_markov_avar(taus, correlation_time, fs)
    x = np.asarray(taus, dtype=float) / correlation_time
    # the bracket loses every digit to cancellation for τ ≪ T: use its series there
    series = 2 * x**3 / 3 - x**4 / 2 + 7 * x**5 / 30
    exact = 2 * x - 3 + 4 * np.exp(-x) - np.exp(-2 * x)
    bracket = np.where(x < 1e-3, series, exact)
    return sigma**2 * bracket / np.maximum(x, 1e-300) ** 2


def sinusoid_allan_variance(
    taus: np.ndarray, amplitude: float, frequency: float, fs: float | None = None
) -> np.ndarray:
    """Allan variance of a sinusoidal rate Ω₀·sin(2πf₀t + φ) of random phase φ.

    Continuous averaging (``fs`` None): Ω₀² sin⁴(πf₀τ)/(πf₀τ)². Sampled at ``fs``
    and averaged over m = τ·fs samples the mean of m samples carries the
    factor sin(πf₀m/fs)/(m sin(πf₀/fs)) instead of sin(πf₀τ)/(πf₀τ), so
    σ²(τ) = Ω₀² sin⁴(πf₀τ)/(m sin(πf₀/fs))², exact for any f₀ below Nyquist.
    """
    taus = np.asarray(taus, dtype=float)
    angle = math.pi * frequency * taus
    if fs is None:
        return amplitude**2 * np.sin(angle) ** 4 / angle**2
    return (
        amplitude**2 * np.sin(angle) ** 4 / (taus * fs * math.sin(math.pi * frequency / fs)) ** 2
    )


@cache
def flicker_components(tau_min: float, tau_max: float, fs: float) -> tuple[np.ndarray, ...]:
    """Correlation times (s) and variances (per B²) of the Gauss–Markov flicker model.

    The correlation times are spread geometrically from tau_min/3 to tau_max,
    :data:`COMPONENTS_PER_DECADE` a decade; the variances are the non-negative
    least-squares solution that makes the summed Allan variance equal to
    (2 ln 2/π) on 30 points a decade over [tau_min, tau_max] (relative error).
    """
    low, high = tau_min / 3.0, tau_max
    count = math.ceil(math.log10(high / low) * COMPONENTS_PER_DECADE) + 1
    times = np.geomspace(low, high, count)
    grid = np.geomspace(tau_min, tau_max, math.ceil(30 * math.log10(tau_max / tau_min)) + 2)
    design = np.stack([gauss_markov_avar(grid, t, fs) for t in times], axis=1) / FLICKER_FLOOR
    weights, _ = nnls(design, np.ones(grid.size))
    keep = weights > 0
    return times[keep], weights[keep]


class FlickerNoise:
    """Flicker (1/f) rate noise with a flat Allan floor 0.664·B over [tau_min, tau_max].

    A sum of first-order Gauss–Markov processes whose correlation times are
    spread over the band (:func:`flicker_components`); a sum of Lorentzian
    spectra spaced evenly in log frequency is 1/f between its corners. Outside
    the band the floor rolls off (to ~0.6 of its level a decade beyond either
    end). Each component starts from its stationary distribution.

    A slow component (correlation time T_c) is drawn at every L-th sample only,
    L the largest power of two with L ≤ T_c·f/64 (at most :data:`BLOCK`), and
    linearly interpolated; the interpolation is done level by level (halving L),
    so a block of n samples costs O(n) however many components there are.
    """

    def __init__(self, bias_instability: float, band: tuple[float, float], fs: float) -> None:
        self.fs = float(fs)
        times, weights = flicker_components(float(band[0]), float(band[1]), self.fs)
        self.correlation_times = times
        self.variances = weights * float(bias_instability) ** 2
        steps = np.floor(np.log2(np.maximum(times * fs / KNOTS_PER_CORRELATION_TIME, 1.0)))
        self.decimation = np.minimum(2 ** steps.astype(int), BLOCK)
        phi = np.exp(-self.decimation / (times * fs))
        self.phi = phi
        self.innovation = np.sqrt(self.variances * (1 - phi**2))
        knots = BLOCK // self.decimation
        self._offsets = np.concatenate([[0], np.cumsum(knots)])

    def start(self, rngs: Generators, channels: int) -> State:
        std = np.sqrt(self.variances)
        return {"value": std * row_draws(rngs, (channels, std.size))}

    def generate(self, state: State, shape: Shape, rngs: Generators) -> np.ndarray:
        rows, n, channels = shape
        value = state["value"]
        # one draw per block for all components, so many blocks at once = block by block
        draws = row_draws(rngs, (n // BLOCK, int(self._offsets[-1]), channels))
        level = int(self.decimation.max())
        knots = np.zeros((rows, n // level + 1, channels))
        while True:
            for i in np.flatnonzero(self.decimation == level):
                mine = draws[:, :, self._offsets[i] : self._offsets[i + 1]]
                innovations = self.innovation[i] * mine.reshape(rows, -1, channels)
                start = value[:, :, i]
                zi = self.phi[i] * start[:, None, :]
                path = lfilter([1.0], [1.0, -self.phi[i]], innovations, axis=1, zi=zi)[0]
                knots[:, 0] += start
                knots[:, 1:] += path
                value[:, :, i] = path[:, -1]
            if level == 1:
                return knots[:, :n]
            finer = np.empty((rows, 2 * (knots.shape[1] - 1) + 1, channels))
            finer[:, ::2] = knots
            finer[:, 1::2] = 0.5 * (knots[:, :-1] + knots[:, 1:])
            knots = finer
            level //= 2


class GaussMarkov:
    """First-order Gauss–Markov noise, std ``sigma`` (per channel) and correlation time T.

    The exact discretization of dx = −x/T dt + √(2σ²/T) dW at sample period
    Δ = 1/fs: x_k = φ x_{k−1} + σ√(1 − φ²) w_k with φ = exp(−Δ/T), started
    from the stationary distribution, so every sample has variance σ² and
    Cov(x_k, x_{k+j}) = σ² φ^|j| for any Δ/T (no Euler error).
    """

    def __init__(self, sigma, correlation_time: float, fs: float) -> None:
        self.sigma = np.asarray(sigma, dtype=float)
        self.phi = math.exp(-1.0 / (float(correlation_time) * float(fs)))
        self.innovation = self.sigma * math.sqrt(1.0 - self.phi**2)

    def start(self, rngs: Generators, channels: int) -> State:
        """A stationary start: x₀ ~ N(0, σ²)."""
        draws = row_draws(rngs, (channels,))
        return {"value": np.broadcast_to(self.sigma, (channels,)) * draws}

    def generate(self, state: State, shape: Shape, rngs: Generators) -> np.ndarray:
        steps = self.innovation * row_draws(rngs, shape[1:])
        zi = self.phi * state["value"][:, None, :]
        path = lfilter([1.0], [1.0, -self.phi], steps, axis=1, zi=zi)[0]
        state["value"] = path[:, -1].copy()
        return path


class Sinusoid:
    """A sinusoid of ``amplitude`` (per channel) and ``frequency`` (Hz) sampled at ``fs``.

    Each row and channel draws its phase uniformly on [0, 2π) at :meth:`start`
    (so the record is stationary); nothing is drawn afterwards.
    """

    def __init__(self, amplitude, frequency: float, fs: float) -> None:
        self.amplitude = np.asarray(amplitude, dtype=float)
        self.step = 2.0 * math.pi * float(frequency) / float(fs)

    def start(self, rngs: Generators, channels: int) -> State:
        return {"phase": 2.0 * math.pi * row_draws(rngs, (channels,), np.random.Generator.random)}

    def generate(self, state: State, shape: Shape, rngs: Generators) -> np.ndarray:
        rows, n, channels = shape
        # block b starts at φ_b = (φ_{b−1} + 2πf₀·BLOCK/fs) mod 2π: carrying a small phase
        # keeps long records precise, and k blocks at once equal k one-block calls
        starts = np.empty((rows, n // BLOCK, 1, channels))
        phase = state["phase"]
        for block in range(n // BLOCK):
            starts[:, block, 0] = phase
            phase = np.mod(phase + self.step * BLOCK, 2.0 * math.pi)
        state["phase"] = phase
        angle = starts + self.step * np.arange(BLOCK)[:, None]
        return self.amplitude * np.sin(angle.reshape(shape))
